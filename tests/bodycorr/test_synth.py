"""Synthetic population: shape rule, heights, joints, postures, self-intersection, degradation, database."""
from __future__ import annotations

import hashlib
import importlib.util
import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from data_schema import skeleton as sk
from data_schema.database import open_database


@pytest.fixture(scope="module")
def model():
    from bodycorr.synth.shape import default_shape_model
    return default_shape_model()


# --------------------------------------------------------------------------------------------
# shape

def test_variable_weights_follow_makehuman_parts(model):
    from bodycorr.synth.shape import variable_weights

    age = model.macro["age"]["parts"]
    assert variable_weights(age, 0.5) == pytest.approx({"young": 1.0, "old": 0.0}) or \
        variable_weights(age, 0.5) == pytest.approx({"child": 0.0, "young": 1.0})
    assert variable_weights(age, 0.75) == pytest.approx({"young": 0.5, "old": 0.5})
    assert variable_weights(age, 0.34375) == pytest.approx({"child": 0.5, "young": 0.5})
    assert variable_weights(model.macro["gender"]["parts"], 0.3) == pytest.approx({"female": 0.7, "male": 0.3})
    # height and proportions have a neutral (empty) middle
    assert variable_weights(model.macro["height"]["parts"], 0.25) == pytest.approx({"minheight": 0.5})
    assert variable_weights(model.macro["height"]["parts"], 0.9) == pytest.approx({"maxheight": 0.8})
    assert variable_weights(model.macro["muscle"]["parts"], 0.2) == pytest.approx(
        {"minmuscle": 0.6, "averagemuscle": 0.4})


def test_target_weights_are_products_over_corners(model):
    from bodycorr.synth.shape import ShapeParams

    p = ShapeParams(gender=0.3, age=0.7, muscle=0.8, weight=0.1, height=0.7, proportions=0.2,
                    race=(0.2, 0.3, 0.5))
    w = model.target_weights(p)
    fam = np.array(model.families)
    # race x gender x age and gender x age x muscle x weight corners are partitions of unity
    assert w[fam == "racegenderage"].sum() == pytest.approx(1.0)
    assert w[fam == "genderagemuscleweight"].sum() == pytest.approx(1.0)
    # height 0.7 -> maxheight 0.4 spread over the 4-D corners; proportions 0.2 -> uncommon 0.6
    assert w[fam == "genderagemuscleweightheight"].sum() == pytest.approx(0.4)
    assert w[fam == "genderagemuscleweightproportions"].sum() == pytest.approx(0.6)
    k = model.targets.index("genderagemuscleweight:male-old-maxmuscle-minweight")
    assert w[k] == pytest.approx(0.3 * 0.4 * 0.6 * 0.8)


@pytest.mark.skipif(importlib.util.find_spec("anny") is None,
                    reason="the anny wheel (MakeHuman source assets) is not installed; only needed to check the asset")
def test_asset_reproduces_a_makehuman_target(model):
    """One pure corner: the shaped body is the base mesh plus that MakeHuman target file."""
    from bodycorr.synth.shape import ShapeParams
    from data_schema.makehuman import DECIMETER, mpfb2_root, read_target

    root = mpfb2_root() / "targets" / "macrodetails"
    p = ShapeParams(gender=1.0, age=1.0, muscle=0.5, weight=0.5, height=0.5, proportions=0.5, race=(0, 0, 1))
    v, _ = model.body(p)
    expect = np.array(model.template.vertices)
    for name in ("caucasian-male-old.target.gz", "universal-male-old-averagemuscle-averageweight.target.gz"):
        idx, d = read_target(root / name)
        expect[idx[idx < len(expect)]] += DECIMETER * d[idx < len(expect)]
    assert np.abs(v - expect).max() < 2e-4   # the asset's quantisation is below 0.1 mm


def test_sampled_heights_and_joints(model):
    """Standing heights in 1.45-2.05 m, spread; the skeleton's joints follow the shape (inside the body)."""
    import trimesh

    rng = np.random.default_rng(5)
    samples = [model.sample(rng) for _ in range(40)]
    h = np.array([s[1] for s in samples])
    assert h.min() >= 1.45 and h.max() <= 2.05
    assert h.std() > 0.05
    # the whole adult range is reached, not only its middle
    more = np.array([model.sample(rng)[1] for _ in range(160)] + list(h))
    assert more.min() < 1.52 and more.max() > 1.98, (more.min(), more.max())
    g = np.array([s[0].gender for s in samples])
    assert h[g > 0.7].mean() > h[g < 0.3].mean() + 0.05       # men taller on average
    tpl = model.template
    for params, height in (samples[int(np.argmin(h))], samples[int(np.argmax(h))]):
        v, j = model.body(params)
        assert np.ptp(v[:, 1]) == pytest.approx(height)
        mesh = trimesh.Trimesh(v, tpl.faces, process=False)
        inner = [n for n in sk.JOINT_NAMES]
        inside = mesh.contains(j[[sk.JOINT_INDEX[n] for n in inner]])
        assert inside.all(), [n for n, ok in zip(inner, inside) if not ok]
        # the hip joints scale with the body (MakeHuman's joint cubes move with the targets)
        hip = sk.JOINT_INDEX["l_hip"]
        ratio = (j[hip, 1] - v[:, 1].min()) / (tpl.joints[hip, 1] - tpl.vertices[:, 1].min())
        assert ratio == pytest.approx(height / tpl.height, rel=0.06)


# --------------------------------------------------------------------------------------------
# postures

def test_posture_library_and_mirror(default_template):
    from bodycorr.synth import posing, postures as pl

    assert len(pl.POSTURES) >= 35
    for name in ("a_pose", "t_pose", "arms_up", "arms_crossed", "hands_on_hips", "hands_on_head", "bend_forward",
                 "bend_sideways", "twist", "squat", "kneeling", "one_leg_raised", "reach_forward", "walk_step",
                 "run_step", "sitting"):
        assert name in pl.POSTURES
    t = default_template
    mirror = sk.mirror_joint_permutation()
    for name in ("walk_step", "bend_sideways", "reach_up", "twist"):
        a = posing.pose_body(t.vertices, t.joints, t.weights, pl.POSTURES[name])
        b = posing.pose_body(t.vertices, t.joints, t.weights, pl.POSTURES[name].mirrored())
        assert np.all(np.isfinite(a.vertices)) and a.vertices[:, 1].min() == pytest.approx(0.0)
        # the mirrored posture is the mirror image (the template and its rig are symmetric)
        assert np.abs(b.joints - (a.joints * [-1, 1, 1])[mirror]).max() < 1e-3
    # T-pose: arms horizontal
    tp = posing.pose_body(t.vertices, t.joints, t.weights, pl.POSTURES["t_pose"]).joints
    arm = tp[sk.JOINT_INDEX["l_hand"]] - tp[sk.JOINT_INDEX["l_shoulder"]]
    assert abs(arm[1]) / np.linalg.norm(arm) < 0.15


def test_joint_limits_applied(default_template):
    from bodycorr.synth import postures as pl

    wild = replace(pl.POSTURES["a_pose"], lower_back=(170.0, 80.0, 0.0), l_arm=((40.0, 0.0), (220.0, 180.0)))
    _, used = pl.local_rotations(wild, default_template.joints)
    assert used["lower_back"][0] == pl.ANGLE_LIMITS["lower_back"][0][1]
    assert used["lower_back"][1] == pl.ANGLE_LIMITS["lower_back"][1][1]
    assert used["l_arm"]["hinge"] <= pl.HINGE_LIMITS[1]


def test_self_intersection_detected_and_repaired(default_template):
    from bodycorr.synth import posing, postures as pl

    t = default_template
    part = t.dominant_bone
    rest = posing.penetration(t.vertices, t.faces, part)
    ok = posing.pose_body(t.vertices, t.joints, t.weights, pl.POSTURES["a_pose"])
    assert posing.intersection_report(ok.vertices, rest, t.faces, part)["ok"]
    # forearms driven straight through the chest
    bad = replace(pl.POSTURES["a_pose"], l_arm=((10.0, 60.0), (90.0, 180.0)), r_arm=((10.0, 60.0), (90.0, 180.0)))
    body = posing.pose_body(t.vertices, t.joints, t.weights, bad)
    rep = posing.intersection_report(body.vertices, rest, t.faces, part)
    assert not rep["ok"] and rep["max_depth_m"] > 0.01
    fixed, used, info = posing.pose_without_intersection(t.vertices, t.joints, t, bad, np.random.default_rng(0),
                                                         attempts=1, perturbation=0.0, rest_depth=rest)
    assert info["ok"] and info["repair_blend"] > 0


# --------------------------------------------------------------------------------------------
# geometry

def test_mesh_projector_matches_brute_force(default_template):
    from bodycorr.synth.geometry import MeshProjector, closest_on_triangles

    t = default_template
    rng = np.random.default_rng(2)
    pts = t.vertices[rng.integers(0, len(t.vertices), 150)] + rng.normal(0, 0.01, (150, 3))
    got = MeshProjector(t.vertices, t.faces).project(pts)
    tri = t.vertices[t.faces]
    for i in range(0, 150, 10):
        p = np.broadcast_to(pts[i], (len(tri), 3))
        bw = closest_on_triangles(p, tri[:, 0], tri[:, 1], tri[:, 2])
        q = np.einsum("fj,fjd->fd", bw, tri)
        assert got.distance[i] == pytest.approx(np.linalg.norm(q - pts[i], axis=1).min(), abs=1e-9)


# --------------------------------------------------------------------------------------------
# the database

def _digest(folder: Path) -> dict:
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def synth_db(tmp_path_factory):
    from bodycorr.synth import synthesize

    out = tmp_path_factory.mktemp("synth") / "db"
    synthesize(5, out, seed=3, variation="both", workers=1, progress=False)
    return out


def test_database_loads_with_ground_truth(synth_db, model, default_template):
    from fitting.skeleton import forward_kinematics, skin

    from bodycorr.synth.geometry import MeshProjector
    from bodycorr.synth.shape import ShapeParams

    db = open_database(synth_db)
    assert len(db) == 5
    counts = []
    for item in db:
        scan = item.load_scan()
        m = item.meta
        counts.append(m["n_vertices"])
        assert 7000 <= m["n_vertices"] <= 66000
        assert {"subject", "pose", "shape", "height_m", "degradations", "template_map"} <= set(m)
        assert 1.45 <= m["height_m"] <= 2.05
        # landmarks lie on the degraded surface (projected there; float32 file rounding only)
        d = MeshProjector(scan.vertices, scan.faces).project(item.landmarks_m).distance
        assert d.max() < 1e-4, (item.id, d.max())
        # topology of its own
        assert len(scan.vertices) != len(default_template.vertices)
        # the dense map: barycentric points on the posed template are where the scan vertices are
        z = np.load(synth_db / m["template_map"])
        face, bary = z["face"], z["bary"]
        assert len(face) == m["n_vertices"] and bary.shape == (len(face), 3)
        sh = dict(m["shape"])
        sh["race"] = tuple(sh["race"][r] for r in ("african", "asian", "caucasian"))
        params = ShapeParams(**{k: v for k, v in sh.items() if k != "age_years"})
        v_rest, j_rest = model.body(params)
        posed = skin(v_rest, default_template.weights, forward_kinematics(np.array(m["skeleton_params"]), j_rest))
        src = scan.source_ids
        ok = face[src] >= 0
        mapped = np.einsum("nj,njd->nd", bary[src][ok], posed[default_template.faces[face[src][ok]]])
        err = np.linalg.norm(mapped - scan.vertices[ok], axis=1)
        tol = 0.012 if m["degradations"]["remesh"]["method"] == "poisson" else 0.006
        assert np.median(err) < tol / 3 and np.percentile(err, 99) < tol, (item.id, np.percentile(err, [50, 99]))
    assert len(set(counts)) == len(counts)


def test_same_seed_same_bytes(synth_db, tmp_path):
    from bodycorr.synth import synthesize

    again = tmp_path / "again"
    synthesize(5, again, seed=3, variation="both", workers=2, progress=False)
    assert _digest(again) == _digest(synth_db)
    other = tmp_path / "other"
    synthesize(1, other, seed=4, variation="both", workers=1, progress=False)
    assert _digest(other)["meshes/synth_0000.ply"] != _digest(synth_db)["meshes/synth_0000.ply"]


def test_variation_plans():
    from bodycorr.synth import plan
    from bodycorr.synth.population import STANDARD_POSTURES

    s = plan(30, 0, "shape")
    assert len({x.subject for x in s}) == 30 and {x.posture for x in s} <= set(STANDARD_POSTURES)
    p = plan(50, 0, "posture")
    assert len({x.subject for x in p}) == 7 and len({x.posture for x in p}) >= 35
    b = plan(200, 0, "both")
    assert len({x.subject for x in b}) == 43 and len({x.posture for x in b}) >= 35
    assert plan(20, 1, "both") == plan(20, 1, "both")


def test_cli_rejects_bad_arguments(tmp_path):
    r = subprocess.run([sys.executable, "-m", "bodycorr", "synth", "--n", "0", "--out", str(tmp_path / "x")],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "--n" in r.stderr


def test_makehuman_reader(tmp_path):
    from data_schema.errors import CorruptFileError
    from data_schema.makehuman import read_obj, read_target

    t = tmp_path / "a.target"
    t.write_text("# comment\n3 0.1 -0.2 0.3\n7 1 2 3\n")
    idx, d = read_target(t)
    assert idx.tolist() == [3, 7] and d[0].tolist() == [0.1, -0.2, 0.3]
    (tmp_path / "bad.target").write_text("3 x y\n")
    with pytest.raises(CorruptFileError):
        read_target(tmp_path / "bad.target")
    o = tmp_path / "q.obj"
    o.write_text("v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\ng body\nf 1/1 2/2 3/3 4/4\n")
    m = read_obj(o)
    assert m.faces.tolist() == [[0, 1, 2], [0, 2, 3]] and m.groups["body"].tolist() == [0]


def test_demo_scan_asset():
    """The bundled demo scan: its own connectivity, landmarks on its surface, a dense map per vertex."""
    from bodycorr.synth.geometry import MeshProjector
    from data_schema import load_scan, read_landmarks

    root = Path(__file__).resolve().parents[2] / "bodycorr" / "assets"
    scan = load_scan(root / "demo_scan.ply")
    assert 8000 < len(scan.vertices) < 12000 and (root / "demo_scan.ply").stat().st_size < 1_000_000
    pts, units, _ = read_landmarks(root / "demo_scan.landmarks.json")
    assert units == "m" and MeshProjector(scan.vertices, scan.faces).project(pts).distance.max() < 1e-4
    z = np.load(root / "demo_scan.map.npz")
    assert len(z["face"]) == len(scan.vertices) and (z["face"] >= 0).all()
    assert json.loads(json.dumps(z["bary"].sum(axis=1).round(4).tolist()))[0] == pytest.approx(1.0)
