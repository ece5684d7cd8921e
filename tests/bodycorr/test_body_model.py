"""Issue 18, ``bodycorr model``: Procrustes + PCA on hand-made bodies, the quality measures, the command.

Hand-made bodies: an ellipsoid's points stretched along its axes by known amounts (so a body is
linear in its generating parameters) and moved by random rigid motions. Fitted bodies: three
synthetic subjects (``bodycorr synth``'s shape sampler) skinned into postures with known
parameters, written as result folders the way ``bodycorr fit`` writes them.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from bodycorr.body_model import (align_bodies, generalisation, learn_model, parameters_explained,
                                 posture_leakage, project, specificity, subject_direction_leakage)
from data_schema.body_model import load_body_model
from fitting import skeleton as sk

from test_fuzz_cli import run_cli
from test_measure import POSTURES, posture_params, write_skinned_result


def _ellipsoid(n=300, seed=0):
    rng = np.random.default_rng(seed)
    p = rng.normal(size=(n, 3))
    return p / np.linalg.norm(p, axis=1, keepdims=True)


def _hand_made(n_bodies=30, seed=1, size=False):
    """Bodies: the unit sphere stretched to (a, b, 0.5) (a, b the generating parameters), optionally
    uniformly scaled by a random size, each rotated and moved at random."""
    rng = np.random.default_rng(seed)
    base = _ellipsoid()
    ab = np.c_[rng.uniform(0.8, 1.2, n_bodies), rng.uniform(1.5, 2.0, n_bodies)]
    s = rng.uniform(0.7, 1.3, n_bodies) if size else np.ones(n_bodies)
    bodies, shapes = [], []
    for (a, b), f in zip(ab, s):
        shape = f * base * np.array([a, b, 0.5])
        r = Rotation.random(random_state=rng).as_matrix()
        shapes.append(shape)
        bodies.append(shape @ r + rng.normal(size=3))
    return np.array(bodies), np.array(shapes), ab, s


def test_procrustes_and_pca_recover_the_generating_directions():
    bodies, shapes, ab, _ = _hand_made()
    aligned, mean = align_bodies(bodies)
    # alignment undoes the rigid motions: the moved bodies align as the unmoved shapes do (up to one
    # common motion), and far closer together than they came
    from lmnet.alignment import procrustes
    unmoved, _ = align_bodies(shapes)
    r, t = procrustes(unmoved.reshape(-1, 3), aligned.reshape(-1, 3))
    assert np.abs(unmoved @ r + t - aligned).max() < 1e-5
    before = np.linalg.norm(bodies - bodies.mean(0), axis=2).mean()
    assert np.linalg.norm(aligned - mean, axis=2).mean() < 0.3 < 1.0 < before
    model = learn_model(aligned, np.zeros((0, 3), np.int64), variance=0.999)
    assert model.n_components == 2                                   # two parameters, two modes
    # (not exactly 1: the best rotation between two differently stretched random point sets is not
    # exactly the identity, so aligned bodies are very slightly non-linear in the parameters)
    assert model.explained_variance_ratio.sum() > 0.9999
    # the modes span exactly the two generating directions (x stretch, y stretch of the sphere)
    base = _ellipsoid()
    dirs = np.stack([(base * [1, 0, 0]) @ r, (base * [0, 1, 0]) @ r]).reshape(2, -1)
    q, _ = np.linalg.qr(dirs.T)
    comps = model.components.reshape(2, -1)
    assert np.allclose(np.linalg.norm(comps @ q, axis=1), 1.0, atol=0.01)   # a random direction: ~0.05
    # the coefficients are the parameters up to a linear map; the second parameter varies more (b's range)
    r2 = parameters_explained(model.training_coefficients, ab, [1, 2])
    assert r2[1].min() > 0.999 and r2[0, 1] > 0.8 > 0.2 > r2[0, 0]
    # a new body of the same family projects with no residual; one stretched in z does not
    new, _, _, _ = _hand_made(1, seed=9)
    assert project(model, new[0]).residual_m < 1e-3
    odd = new[0] + 0.1 * (new[0] - new[0].mean(0)) * [0, 0, 1]
    assert project(model, odd).residual_m > 0.01


def test_procrustes_with_scale_removes_size():
    bodies, _, ab, s = _hand_made(size=True)
    rigid = learn_model(align_bodies(bodies)[0], np.zeros((0, 3), np.int64), n_components=3)
    similar = learn_model(align_bodies(bodies, scale=True)[0], np.zeros((0, 3), np.int64), n_components=3)
    # without scale, size is read off the coefficients; with scale, it is gone
    assert parameters_explained(rigid.training_coefficients, s[:, None], [3])[0, 0] > 0.99
    assert parameters_explained(similar.training_coefficients, s[:, None], [3])[0, 0] < 0.2


def test_generalisation_and_specificity_of_a_two_parameter_family():
    bodies, _, _, _ = _hand_made(24)
    groups = np.arange(24) // 4
    g = generalisation(bodies, groups, [0, 1, 2, 5])
    e = g["mean_m"]
    assert e[0] > e[1] > 20 * e[2] and e[2] < 2e-3 and e[3] < 2e-3  # two modes reconstruct any member
    aligned, _ = align_bodies(bodies)
    model = learn_model(aligned, np.zeros((0, 3), np.int64), n_components=2)
    spec = specificity(model, aligned, [1, 2], np.random.default_rng(0), n_samples=50)
    spread = np.mean(np.linalg.norm(aligned - aligned.mean(0), axis=2))
    assert all(0 < x < spread for x in spec["mean_m"])


def test_posture_leakage_compares_within_and_between_subject_spread():
    rng = np.random.default_rng(2)
    subjects = rng.normal(size=(8, 3)) * [3.0, 2.0, 0.01]        # mode 3 does not tell subjects apart
    groups = np.repeat(np.arange(8), 6)
    coef = subjects[groups] + rng.normal(size=(48, 3)) * [0.3, 0.2, 1.0]
    leak = posture_leakage(coef, groups, 3)
    # mode 3: the subjects' means differ only by the noise of 6 postures (sd 1 / sqrt(6)): ratio ~ sqrt(6)
    assert 0.05 < leak["ratio"][0] < 0.2 and 0.05 < leak["ratio"][1] < 0.2 and leak["ratio"][2] > 1.5
    assert leak["within_sd"][0] == pytest.approx(0.3, rel=0.25)
    with pytest.raises(ValueError):
        posture_leakage(coef, np.zeros(48), 3)


def test_subject_direction_leakage_measures_along_the_subjects_means():
    # 4 subjects differ along two stretches of an ellipsoid (x by 4 cm, y by 2 cm sd); each of their 6
    # postures adds 1 mm of noise along x and y and 5 mm along z, which no subject differs in
    base = _ellipsoid(200, seed=4)
    rng = np.random.default_rng(5)
    subjects = rng.normal(size=(4, 2)) * [0.04, 0.02]
    bodies, groups = [], []
    for s, (ax, ay) in enumerate(subjects):
        for _ in range(6):
            nx, ny, nz = rng.normal(size=3) * [0.001, 0.001, 0.005]
            bodies.append(base * [1 + ax + nx, 1 + ay + ny, 1 + nz])
            groups.append(s)
    aligned, _ = align_bodies(np.array(bodies))
    leak = subject_direction_leakage(aligned, groups)
    # 4 subjects' means span 3 directions: x, y and a third made of the postures' noise
    assert len(leak["ratio"]) == 3
    assert leak["singular_values"][3] < 1e-9 * leak["singular_values"][0]
    # along x and y the 1 mm noise is small against the subjects' 4 cm / 2 cm; the third direction is noise
    assert leak["ratio"][0] < 0.05 and leak["ratio"][1] < 0.2 and leak["ratio"][2] > 1.0
    with pytest.raises(ValueError):
        subject_direction_leakage(aligned, np.zeros(len(aligned)))


# -- fitted bodies, through the command line ---------------------------------------------------

SUBJECTS = 3


def write_body_result(out: Path, template, rest_vertices, rest_joints, params, *, name=None, flagged=False) -> Path:
    """A result folder (as ``bodycorr fit`` writes it) holding a shaped rest body skinned with ``params``."""
    return write_skinned_result(out, template, params, name=name, rest=(rest_vertices, rest_joints), flagged=flagged)


@pytest.fixture(scope="module")
def subjects(default_template):
    from bodycorr.synth.shape import ShapeModel

    model = ShapeModel(template=default_template)
    rng = np.random.default_rng(3)
    return [model.body(model.sample(rng)[0]) for _ in range(SUBJECTS)]


@pytest.fixture(scope="module")
def fits(tmp_path_factory, default_template, subjects):
    """Each subject in the two postures of test_measure: six result folders."""
    root = tmp_path_factory.mktemp("model_fits")
    out = {}
    for s, (v, j) in enumerate(subjects):
        for p, turns in POSTURES.items():
            x = posture_params(turns, root_deg=20.0 * (s + 1))
            x[sk.SCALE_INDEX] = 1.0
            out[f"s{s}_{p}"] = write_body_result(root / f"s{s}_{p}", default_template, v, j, x)
    return out


@pytest.fixture(scope="module")
def models(fits, tmp_path_factory):
    root = tmp_path_factory.mktemp("models")
    paths = {}
    for posture in ("rest", "posed"):
        paths[posture] = root / f"{posture}.npz"
        extra = ["--posed"] if posture == "posed" else []
        code, out, err = run_cli(["model", "build", *fits.values(), "--out", paths[posture], "--components", "4",
                                  *extra])
        assert code == 0, err
        assert "4 modes" in out and f"6 {posture}-posture bodies" in out and "0 results left out" in out
    return paths


def test_build_learns_a_posture_free_model(models, fits, subjects):
    rest, posed = load_body_model(models["rest"]), load_body_model(models["posed"])
    assert rest.meta["posture"] == "rest" and posed.meta["posture"] == "posed" and rest.n_components == 4
    assert [t["id"] for t in rest.meta["training"]] == list(fits) and rest.meta["left_out"] == []
    assert rest.meta["alignment"] == {"method": "generalised-procrustes", "scale": False, "reflection": False}
    groups = np.repeat(np.arange(SUBJECTS), len(POSTURES))
    leak_rest = posture_leakage(rest.training_coefficients, groups, 2)
    leak_posed = posture_leakage(posed.training_coefficients, groups, 2)
    # rest-posed, the two postures of a subject nearly coincide; posed, the postures are the modes
    assert leak_rest["ratio_all"] < 0.25 < 1.0 < leak_posed["ratio_all"]
    # the rest model's mean is a person standing in the template's frame, of the subjects' mean stature
    stature = np.mean([np.ptp(v[:, 1]) for v, _ in subjects])
    assert abs(np.ptp(rest.mean[:, 1]) - stature) < 0.03


def test_project_prints_coefficients_and_residual(models, fits, tmp_path):
    code, out, err = run_cli(["model", "project", fits["s1_walk"], models["rest"]])
    assert code == 0, err
    doc = json.loads(out)
    assert len(doc["coefficients"]) == 4 and 0 <= doc["residual_m"] < 0.003   # a training body: explained
    rest = load_body_model(models["rest"])
    assert np.allclose(doc["coefficients"], rest.training_coefficients[2], atol=0.05)
    assert run_cli(["model", "project", fits["s1_walk"], models["rest"], "--out", tmp_path / "p.json"])[0] == 0
    assert json.loads((tmp_path / "p.json").read_text())["coefficients"] == doc["coefficients"]
    code, _, err = run_cli(["model", "project", fits["s1_walk"], models["rest"], "--out", tmp_path / "p.json"])
    assert code == 2 and "--overwrite" in err


def test_show_draws_and_sample_writes_bodies(models, tmp_path, default_template):
    import trimesh
    from PIL import Image

    png = tmp_path / "modes.png"
    code, out, err = run_cli(["model", "show", models["rest"], "--out", png, "--modes", "2"])
    assert code == 0, err and json.loads(out)["n_components"] == 4
    with Image.open(png) as im:
        assert im.size[0] > 5 * im.size[1] / 2          # mean + 2 modes x 2: five panels side by side
        grey = np.asarray(im.convert("L"))
    assert (grey < 200).mean() > 0.05                   # bodies drawn, not a blank page
    assert run_cli(["model", "show", models["rest"], "--out", png])[0] == 2
    assert run_cli(["model", "show", models["rest"], "--out", png, "--overwrite", "-q"])[0] == 0
    code, _, err = run_cli(["model", "sample", models["rest"], "--n", "3", "--out", tmp_path / "s", "--seed", "4"])
    assert code == 0, err
    plys = sorted((tmp_path / "s").glob("*.ply"))
    assert len(plys) == 3
    m = trimesh.load(plys[0], process=False)
    assert m.vertices.shape == default_template.vertices.shape and 1.4 < np.ptp(m.vertices[:, 1]) < 2.1
    coef = json.loads((tmp_path / "s" / "coefficients.json").read_text())["samples"]
    assert len(coef) == 3 and all(len(c) == 4 for c in coef.values())


def _one_line_error(argv, *words):
    code, out, err = run_cli(argv)
    assert code == 2, err
    assert len(err.strip().splitlines()) == 1 and "Traceback" not in err, err
    for w in words:
        assert w in err, err
    return err


def test_bad_input_gets_one_line_and_exit_2(fits, tmp_path, default_template, subjects):
    out = ["--out", tmp_path / "m.npz"]
    empty = tmp_path / "empty"
    empty.mkdir()
    _one_line_error(["model", "build", *out], "RESULT")                        # no results at all
    _one_line_error(["model", "build", empty, *out], "not a bodycorr result")
    _one_line_error(["model", "build", fits["s0_walk"], *out], "at least 2")     # one result
    # flagged results are left out, named, unless asked for
    v, j = subjects[0]
    bad = write_body_result(tmp_path / "bad", default_template, v, j, posture_params(POSTURES["walk"]), flagged=True)
    _one_line_error(["model", "build", fits["s0_walk"], bad, *out], "at least 2", "--include-flagged")
    code, text, err = run_cli(["model", "build", fits["s0_walk"], fits["s1_walk"], bad, "--posed", *out])
    assert code == 0 and "2 posed-posture bodies; 1 results left out" in text and "flagged" in err
    assert load_body_model(tmp_path / "m.npz").meta["left_out"][0]["id"] == "bad"
    code, text, _ = run_cli(["model", "build", fits["s0_walk"], fits["s1_walk"], bad, "--posed", "--include-flagged",
                             *out, "--overwrite"])
    assert code == 0 and "3 posed-posture bodies" in text
    assert [t["flagged"] for t in load_body_model(tmp_path / "m.npz").meta["training"]] == [False, False, True]
    # fits of another template
    from data_schema.template import save_template
    from fitting import remesh_template

    small = remesh_template(default_template, 0.03)
    path = save_template(small, tmp_path / "small.template.npz")
    x = posture_params(POSTURES["walk"])
    other = write_body_result(tmp_path / "other", small, small.vertices, small.joints, x, name=str(path))
    _one_line_error(["model", "build", fits["s0_walk"], fits["s1_walk"], other, "--posed", *out, "--overwrite"],
                    "different templates")
    # options and files
    _one_line_error(["model", "build", *fits.values(), *out, "--components", "0"], "--components")
    _one_line_error(["model", "build", *fits.values(), *out, "--variance", "1.5"], "--variance")
    (tmp_path / "mine.npz").write_bytes(b"not ours")
    _one_line_error(["model", "build", *fits.values(), "--out", tmp_path / "mine.npz", "--overwrite"],
                    "not a file bodycorr wrote")
    _one_line_error(["model", "show", tmp_path / "mine.npz"], "not a bodycorr body model")
    _one_line_error(["model", "sample", tmp_path / "absent.npz", "--n", "2", "--out", tmp_path / "s2"], "not found")
    _one_line_error(["model", "project", fits["s0_walk"], tmp_path / "m.npz", "--components", "9"], "--components")
    _one_line_error(["model", "project", other, tmp_path / "m.npz"], "template")
