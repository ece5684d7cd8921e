"""Issue 17, ``bodycorr measure``: measurements in the rest posture.

Bodies: the default template skinned into postures with known parameters (written as result
folders exactly like ``bodycorr fit`` writes them, in centimetres), and synthetic prisms whose cut
perimeters are known by hand.
"""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from bodycorr.cli import main
from data_schema.errors import SchemaError
from data_schema.skeleton import BONE_NAMES
from fitting import skeleton as sk

from test_fuzz_cli import run_cli

REQUIRED = ("stature", "head_circumference", "neck_circumference", "chest_circumference", "waist_circumference",
            "hip_circumference", "thigh_circumference_left", "thigh_circumference_right", "calf_circumference_left",
            "calf_circumference_right", "upper_arm_circumference_left", "upper_arm_circumference_right",
            "shoulder_breadth", "arm_length_left", "arm_length_right", "inseam", "crotch_height")
SCALE = 1.08
#: Postures: bones turned by (axis, degrees); the hip bones (rigid in a body) stay as they are.
POSTURES = {
    "walk": {"l_thigh": ((1, 0, 0), -35), "l_shin": ((1, 0, 0), 40), "r_thigh": ((1, 0, 0), 20),
             "r_upper_arm": ((0, 0, 1), 40), "l_forearm": ((1, 0, 0), -60), "upper_back": ((0, 1, 0), 15)},
    "reach": {"l_upper_arm": ((0, 0, 1), 70), "r_upper_arm": ((1, 0, 0), -80), "head": ((1, 0, 0), 20),
              "lower_back": ((1, 0, 0), 12), "r_shin": ((1, 0, 0), 25)},
}


def posture_params(turns: dict, root_deg: float = 30.0) -> np.ndarray:
    x = sk.identity_params()
    for name, (axis, deg) in {**turns, "lower_back": turns.get("lower_back", ((0, 1, 0), root_deg))}.items():
        a = np.radians(deg)
        axis = np.asarray(axis, float) / np.linalg.norm(axis)
        x[sk.QUAT_INDEX[BONE_NAMES.index(name)]] = np.r_[np.cos(a / 2), np.sin(a / 2) * axis]
    x[sk.SCALE_INDEX] = SCALE
    x[sk.TRANSLATION_SLICE] = [0.5, 0.9, -0.3]
    return x


def write_skinned_result(out: Path, template, params: np.ndarray, kind: str = "fit", name: str | None = None, *,
                         rest: tuple[np.ndarray, np.ndarray] | None = None, flagged: bool = False) -> Path:
    """A result folder holding the template (or the rest body ``rest = (vertices, joints)`` in its
    topology) skinned with ``params``, in centimetres; the report's ``params`` are a few degrees off (as a
    posture fit's are, before the later stages), no shape-space coefficients; ``flagged`` marks it so."""
    from data_schema.result import Correspondence, write_result
    from data_schema.result_folder import writing

    rest_vertices, rest_joints = rest if rest is not None else (template.vertices, template.joints)
    posed = sk.skin(rest_vertices, template.weights, sk.forward_kinematics(params, rest_joints))
    n = len(posed)
    face_of = np.zeros(n, np.int64)
    face_of[template.faces[:, 0]] = np.arange(len(template.faces))
    corr = Correspondence(
        fitted_vertices=posed * 100, template_faces=template.faces, template_to_scan_point=posed * 100,
        template_to_scan_face=face_of, template_to_scan_distance=np.zeros(n), scan_to_template_face=face_of,
        scan_to_template_bary=np.tile([1.0, 0.0, 0.0], (n, 1)), scan_to_template_distance=np.zeros(n),
        scan_source_ids=np.arange(n), units="cm", meta={"template": template.name})
    start = np.array(params)
    start[sk.QUAT_INDEX[1:]] += np.random.default_rng(7).normal(scale=0.03, size=(sk.N_BONES - 1, 4))
    report = {"template": name or template.name, "params": start, "posture_shape": None}
    if flagged:
        report.update(flagged=True, flags=["large surface distance"])
    with writing(out, kind) as tmp:
        write_result(tmp, corr, report)
    return out


@pytest.fixture(scope="module")
def results(tmp_path_factory, default_template):
    root = tmp_path_factory.mktemp("measure")
    return {name: write_skinned_result(root / name, default_template, posture_params(turns))
            for name, turns in POSTURES.items()}


@pytest.fixture(scope="module")
def rest_truth(default_template):
    """The measurements of the template's own rest body at the posed bodies' scale."""
    from bodycorr.measurements import definitions
    from bodycorr.measurements.rest import RestBody
    from bodycorr.measurements.take import take_all

    t = default_template
    c = t.joints[sk.ROOT_JOINT]
    body = RestBody(c + SCALE * (t.vertices - c), t.faces, c + SCALE * (t.joints - c), t.landmark_ids, t.weights)
    return {n: x.value for n, x in take_all(definitions(), body).items()}


# --------------------------------------------------------------------------------------------------
# Exact on known shapes

def prism(ring2d: np.ndarray, height: float = 1.0, rotation: np.ndarray | None = None):
    """A closed prism over a star-shaped polygon (k, 2) around the origin, along +z, then rotated."""
    k = len(ring2d)
    bottom = np.c_[ring2d, np.zeros(k)]
    top = np.c_[ring2d, np.full(k, height)]
    v = np.vstack([bottom, top, [[0, 0, 0], [0, 0, height]]])
    i = np.arange(k)
    j = (i + 1) % k
    faces = np.vstack([np.c_[i, j, k + j], np.c_[i, k + j, k + i],
                       np.c_[np.full(k, 2 * k), j, i], np.c_[np.full(k, 2 * k + 1), k + i, k + j]])
    R = np.eye(3) if rotation is None else rotation
    return v @ R.T, faces, R


def test_tape_is_exact_on_prisms_of_known_perimeter():
    from bodycorr.measurements.tape import circumference
    from fitting.skeleton import quat_to_matrix

    R = quat_to_matrix(np.array([0.9, 0.2, -0.3, 0.25]))
    # A 64-gon of radius 0.15 m: the cut is the polygon itself, perimeter 2 k r sin(pi / k).
    k, r = 64, 0.15
    a = 2 * np.pi * np.arange(k) / k
    v, f, _ = prism(r * np.c_[np.cos(a), np.sin(a)], rotation=R)
    t = circumference(v, f, R @ [0, 0, 0.4], R @ [0, 0, 1])
    assert t.encloses_anchor and t.length == pytest.approx(2 * k * r * np.sin(np.pi / k), abs=1e-9)
    # A 7-pointed star (outer radius 0.2, inner 0.08): the tape spans the hollows, so it measures the
    # regular 7-gon of the tips, 14 * 0.2 * sin(pi / 7), not the star's own (longer) outline.
    n = 7
    b = np.pi * np.arange(2 * n) / n
    radii = np.where(np.arange(2 * n) % 2 == 0, 0.2, 0.08)
    v, f, _ = prism(radii[:, None] * np.c_[np.cos(b), np.sin(b)], rotation=R)
    t = circumference(v, f, R @ [0.01, 0.0, 0.7], R @ [0, 0, 1])
    assert t.length == pytest.approx(2 * n * 0.2 * np.sin(np.pi / n), abs=1e-9)
    outline = np.sum(np.linalg.norm(np.diff(np.vstack([v[:2 * n], v[:1]]), axis=0), axis=1))
    assert outline > t.length + 0.3


def test_tape_takes_the_loop_around_its_anchor():
    """Two legs (64-gons of radius 0.06 and 0.09 m, 0.3 m apart): each anchor gets its own leg."""
    import trimesh

    from bodycorr.measurements.tape import circumference

    k = 64
    a = 2 * np.pi * np.arange(k) / k
    legs = []
    for r, x in ((0.06, -0.15), (0.09, 0.15)):
        v, f, _ = prism(r * np.c_[np.cos(a), np.sin(a)])
        legs.append(trimesh.Trimesh(v + [x, 0, 0], f, process=False))
    body = trimesh.util.concatenate(legs)
    for r, x in ((0.06, -0.15), (0.09, 0.15)):
        t = circumference(body.vertices, body.faces, [x + 0.01, 0.02, 0.5], [0, 0, 1])
        assert t.loops == 2 and t.encloses_anchor
        assert t.length == pytest.approx(2 * k * r * np.sin(np.pi / k), abs=1e-9)
    # An anchor between the legs is enclosed only by both together: the tape goes round both.
    t = circumference(body.vertices, body.faces, [0.0, 0.0, 0.5], [0, 0, 1])
    assert t.encloses_anchor and t.length > 2 * 0.3
    # A plane that misses the body measures nothing.
    assert circumference(body.vertices, body.faces, [0, 0, 5.0], [0, 0, 1]) is None


def test_a_posed_template_body_measures_as_its_rest_body(results, rest_truth):
    """The template skinned into two postures (limbs, back and head turned; the body scaled, turned
    and moved; written in cm): every measurement within 2 mm of the rest body's."""
    from bodycorr.measurements import measure

    for name, folder in results.items():
        doc = measure(folder)
        for key in REQUIRED:
            assert rest_truth[key] is not None and doc["measurements"][key] is not None, (name, key)
            assert abs(doc["measurements"][key] - rest_truth[key]) < 0.002, (name, key, doc["measurements"][key],
                                                                             rest_truth[key])
    # Plausible for the template (a 1.67 m MakeHuman body, here scaled by 1.08).
    assert rest_truth["stature"] == pytest.approx(SCALE * 1.666, abs=0.01)
    assert 0.6 < rest_truth["waist_circumference"] < rest_truth["hip_circumference"] < 1.2
    assert 0.25 < rest_truth["calf_circumference_left"] < rest_truth["thigh_circumference_left"] < 0.7


# --------------------------------------------------------------------------------------------------
# The format, the API, the command

def test_document_format_and_api(results, tmp_path):
    import bodycorr
    from data_schema.measurements import read_measurements

    doc = bodycorr.measure(results["walk"])
    assert (doc["format"], doc["version"], doc["units"], doc["posture"]) == ("bodycorr-measurements", 1, "m", "rest")
    assert set(REQUIRED) <= set(doc["measurements"])
    assert doc["rest_pose"]["skeleton_rms_m"] < 1e-3
    out = tmp_path / "walk.json"
    assert main(["measure", str(results["walk"]), "--out", str(out), "-q"]) == 0
    back = read_measurements(out)
    assert back["measurements"] == pytest.approx(doc["measurements"], abs=1e-5)
    assert out.stat().st_mode & 0o777 == 0o666 & ~_umask()


def test_measure_an_in_memory_pipeline_result(default_template, rest_truth):
    """``bodycorr.measure`` of a ``PipelineResult``: its exact rest body and skeleton are used."""
    from types import SimpleNamespace

    import bodycorr

    t = default_template
    x = posture_params(POSTURES["reach"])
    posed = sk.skin(t.vertices, t.weights, sk.forward_kinematics(x, t.joints))
    best = SimpleNamespace(shape=SimpleNamespace(vertices=posed),
                           posture_shape=SimpleNamespace(params=x, rest_vertices=t.vertices, rest_joints=t.joints))
    result = SimpleNamespace(best=best, template=t, scan=SimpleNamespace(path="scan.ply"))
    m = bodycorr.measure(result)["measurements"]
    for key in REQUIRED:
        assert abs(m[key] - rest_truth[key]) < 0.002, key


def _umask() -> int:
    import os
    m = os.umask(0o022)
    os.umask(m)
    return m


def test_definitions_file_adds_changes_and_drops(results, tmp_path, rest_truth):
    from bodycorr.measurements import default_definitions_path, measure

    user = {"format": "bodycorr-measurement-definitions", "version": 1, "measurements": {
        "knee_circumference_left": {"kind": "circumference", "at": {"joint": "l_knee"}, "normal": [0, 1, 0],
                                    "bones": ["l_thigh", "l_shin"]},
        "waist_circumference": {"kind": "circumference", "at": {"between": [{"joint": "spine"}, {"joint": "neck"}],
                                                                "t": 0.45}, "normal": [0, 1, 0]},
        "hand_span": {"kind": "distance", "points": [{"landmark": "l_hand"}, {"landmark": "r_hand"}]},
        "calf_on_fit": {**json.loads(default_definitions_path().read_text())["measurements"]["calf_circumference_left"],
                        "on": "fit"},
        "inseam": None}}
    path = tmp_path / "mine.json"
    path.write_text(json.dumps(user))
    doc = measure(results["walk"], definitions_file=path)
    m = doc["measurements"]
    assert "inseam" not in m and 0.25 < m["knee_circumference_left"] < 0.5
    assert m["waist_circumference"] > rest_truth["waist_circumference"] + 0.02  # changed: higher, not the narrowest
    assert m["hand_span"] > 0.8 and m["stature"] == pytest.approx(rest_truth["stature"], abs=0.002)
    # The calf's loop measured on the posed body itself (a knee bent by 40 degrees above it).
    assert m["calf_on_fit"] == pytest.approx(rest_truth["calf_circumference_left"], abs=0.005)
    code, out, err = run_cli(["measure", results["walk"], "--definitions", path, "-q"])
    assert code == 0 and json.loads(out)["measurements"]["hand_span"] == pytest.approx(m["hand_span"], abs=1e-5)


@pytest.mark.parametrize("doc, words", [
    ("{not json", "not valid JSON"),
    ('{"format": "bodycorr-measurement-definitions", "version": 2, "measurements": {}}', "version"),
    ('{"format": "bodycorr-measurement-definitions", "version": 1, "measurements": '
     '{"x": {"kind": "circumference", "at": {"joint": "l_elbo"}, "normal": [0, 1, 0]}}}', "unknown joint"),
    ('{"format": "bodycorr-measurement-definitions", "version": 1, "measurements": '
     '{"x": {"kind": "circumference", "at": {"joint": "neck"}}}}', "normal"),
    ('{"format": "bodycorr-measurement-definitions", "version": 1, "measurements": '
     '{"x": {"kind": "path", "points": [{"landmark": "head"}], "bones": ["tail"]}}}', "measurements/x"),
    ('{"format": "bodycorr-measurement-definitions", "version": 1, "measurements": '
     '{"x": {"kind": "circumference", "at": {"joint": "neck"}, "normal": [0, 0, 0]}}}', "zero vector"),
])
def test_bad_definitions_are_one_line_errors(results, tmp_path, doc, words):
    from data_schema.measurements import read_definitions

    path = tmp_path / "bad.json"
    path.write_text(doc)
    code, out, err = run_cli(["measure", results["walk"], "--definitions", path])
    lines = [x for x in err.splitlines() if x.strip()]
    assert code == 2 and len(lines) == 1 and "Traceback" not in err and out == "", err
    assert words in err, err
    if doc.startswith("{\""):
        with pytest.raises(SchemaError):
            read_definitions(path)


def test_the_shipped_definitions_are_valid_and_name_only_joints_and_landmarks():
    """So they hold for any template (a remeshed one from ``bodycorr template`` included)."""
    from bodycorr.measurements import default_definitions_path
    from data_schema.measurements import read_definitions

    defs = read_definitions(default_definitions_path())
    assert set(REQUIRED) <= set(defs)
    assert '"vertex"' not in default_definitions_path().read_text()


def test_the_neck_tape_is_tilted_under_the_jaw(default_template):
    """The shipped neck girth is taken on a plane tilted forward (the tape lower at the front, under the
    jaw, than at the nape), of a neck's size."""
    from bodycorr.measurements import definitions
    from bodycorr.measurements.rest import RestBody
    from bodycorr.measurements.take import take

    t = default_template
    c = t.joints[sk.ROOT_JOINT]
    body = RestBody(c + SCALE * (t.vertices - c), t.faces, c + SCALE * (t.joints - c), t.landmark_ids, t.weights)
    neck = take("neck_circumference", definitions()["neck_circumference"], body)
    hull = neck.polyline
    front, back = hull[np.argmax(hull[:, 2])], hull[np.argmin(hull[:, 2])]
    assert front[1] < back[1] - 0.5 * (front[2] - back[2])           # tilted at least 26 degrees
    assert 0.30 * SCALE < neck.value < 0.45 * SCALE


def test_a_remeshed_template_gets_the_same_measurements(default_template, rest_truth):
    """Definitions carried to a template built by ``bodycorr template --edge-length``: its rest body
    measures like the default one (a coarser mesh: within 1.5 cm)."""
    from bodycorr.measurements import definitions
    from bodycorr.measurements.rest import RestBody
    from bodycorr.measurements.take import take_all
    from fitting import remesh_template

    t = remesh_template(default_template, 0.02)
    c = t.joints[sk.ROOT_JOINT]
    body = RestBody(c + SCALE * (t.vertices - c), t.faces, c + SCALE * (t.joints - c), t.landmark_ids, t.weights)
    got = {n: x.value for n, x in take_all(definitions(), body).items()}
    for key in REQUIRED:
        assert got[key] is not None and abs(got[key] - rest_truth[key]) < 0.015, (key, got[key], rest_truth[key])


def test_batch_folder_gives_one_table(results, tmp_path, rest_truth):
    import shutil

    from data_schema.atomic import write_json
    from data_schema.result_folder import write_marker

    batch = tmp_path / "batch"
    batch.mkdir()
    write_marker(batch, "batch")
    for name, folder in results.items():
        shutil.copytree(folder, batch / name)
    scans = [{"id": n, "out": n, "status": "done"} for n in results]
    scans += [{"id": "broken", "out": "broken", "status": "failed", "reason": "NotHumanError: a blob"},
              {"id": "escape", "out": "../walk", "status": "done"}]
    write_json(batch / "manifest.json", {"format": "bodycorr-batch-manifest", "version": 1, "scans": scans})
    table = tmp_path / "table.csv"
    assert main(["measure", str(batch), "--out", str(table), "-q"]) == 0
    rows = list(csv.DictReader(table.open()))
    assert [r["scan"] for r in rows] == [*results, "broken", "escape"]
    for r in rows[:2]:
        assert r["status"] == "done"
        for key in REQUIRED:
            assert abs(float(r[key]) - rest_truth[key]) < 0.002
    assert rows[2]["status"] == "failed" and rows[2]["stature"] == "" and "blob" in rows[2]["note"]
    assert rows[3]["status"] == "error" and "out of the batch folder" in rows[3]["note"]
    # Written again only with --overwrite; a CSV that is not bodycorr's is never replaced.
    code, _, err = run_cli(["measure", batch, "--out", table])
    assert code == 2 and "--overwrite" in err
    assert main(["measure", str(batch), "--out", str(table), "--overwrite", "-q"]) == 0
    theirs = tmp_path / "theirs.csv"
    theirs.write_text("name,value\nme,1\n")
    code, _, err = run_cli(["measure", batch, "--out", theirs, "--overwrite"])
    assert code == 2 and theirs.read_text() == "name,value\nme,1\n"
    code, _, err = run_cli(["measure", batch, "--png", tmp_path / "x.png"])
    assert code == 2 and "one result" in err


def test_bad_input_is_refused_in_one_line(results, tmp_path):
    import shutil

    plain = tmp_path / "plain"
    plain.mkdir()
    (plain / "report.json").write_text("{}")
    notes = tmp_path / "notes.txt"
    notes.write_text("mine")
    # Results damaged after they were written: a cut-off correspondence.npz, a report of another shape.
    cut = shutil.copytree(results["walk"], tmp_path / "cut")
    data = (cut / "correspondence.npz").read_bytes()
    (cut / "correspondence.npz").write_bytes(data[: len(data) // 3])
    odd = shutil.copytree(results["walk"], tmp_path / "odd")
    (odd / "report.json").write_text(json.dumps({"format": "bodycorr-fit-report", "version": 1, "units": "parsec"}))
    cases = [
        [plain],                                        # a folder that is not a result
        [cut],
        [odd],
        [tmp_path / "nothing"],                         # no folder
        [notes],                                        # a file
        [results["walk"], "--out", notes],              # would replace a file bodycorr did not write
        [results["walk"], "--out", tmp_path],           # a folder as --out
        [results["walk"], "--png", notes, "--overwrite"],
        [results["walk"], "--template", notes],         # not a template
    ]
    for argv in cases:
        code, out, err = run_cli(["measure", *argv])
        lines = [x for x in err.splitlines() if x.strip()]
        assert code == 2 and len(lines) == 1 and "Traceback" not in err, (argv, err)
    assert notes.read_text() == "mine"
    assert sorted(p.name for p in results["walk"].iterdir()) == sorted(
        [".bodycorr-result", "correspondence.npz", "report.json"])   # nothing written into the result


def test_the_template_of_a_result(default_template, tmp_path, rest_truth):
    """``fit`` names its template by path: the default one is found on any machine; another one
    must be given with --template (and must match the fit)."""
    from bodycorr.assets import default_template_path

    x = posture_params(POSTURES["walk"])
    moved = write_skinned_result(tmp_path / "moved", default_template, x, name="/elsewhere/default.template.npz")
    code, out, err = run_cli(["measure", moved, "-q"])
    assert code == 0 and abs(json.loads(out)["measurements"]["stature"] - rest_truth["stature"]) < 0.002
    other = write_skinned_result(tmp_path / "other", default_template, x, name="my-template")
    code, _, err = run_cli(["measure", other])
    assert code == 2 and "--template" in err
    assert run_cli(["measure", other, "--template", default_template_path(), "-q"])[0] == 0
    from fitting import remesh_template
    from data_schema.template import save_template
    small = save_template(remesh_template(default_template, 0.03), tmp_path / "small.template.npz")
    code, _, err = run_cli(["measure", other, "--template", small])
    assert code == 2 and "vertices" in err and len(err.strip().splitlines()) == 1


def test_picture_shows_the_measurements(results, tmp_path):
    from PIL import Image

    png = tmp_path / "walk.png"
    assert main(["measure", str(results["walk"]), "--png", str(png), "-q"]) == 0
    with Image.open(png) as im:
        a = np.asarray(im.convert("RGB")).astype(int)
    red = (a[..., 0] > 180) & (a[..., 1] < 80) & (a[..., 2] < 80)
    blue = (a[..., 2] > 180) & (a[..., 0] < 80)
    assert red.sum() > 500 and blue.sum() > 500   # tapes and lengths drawn
    code, _, err = run_cli(["measure", results["walk"], "--png", png])
    assert code == 2
    assert main(["measure", str(results["walk"]), "--png", str(png), "--overwrite", "-q"]) == 0
