"""The whole pipeline on the bundled demo scan (a generated body with a known dense map to the template),
the option choice and its flags, and the correspond / demo / transfer commands."""
from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
import trimesh

from bodycorr.cli import main
from bodycorr.pipeline import OptionOutcome, PipelineOptions, assess, check_human, prune, prune_refined
from data_schema import load_scan, read_landmarks, scan_from_arrays
from data_schema.errors import NotHumanError
from data_schema.landmarks import MIRROR_PERMUTATION

from test_fuzz_cli import run_cli


@pytest.fixture(scope="module")
def demo_result(tmp_path_factory):
    """`bodycorr correspond` on the demo scan, all 8 options (run once for the module)."""
    from bodycorr.assets import demo_scan_paths

    out = tmp_path_factory.mktemp("demo") / "result"
    scan_path, truth = demo_scan_paths()
    code = main(["correspond", str(scan_path), "--out", str(out), "-q"])
    return out, scan_path, truth, code


def test_correspond_on_the_demo_scan_is_right(demo_result, default_template):
    from bodycorr.evaluation import ErrorSummary, map_correspondence_error, read_result

    out, scan_path, truth, code = demo_result
    for name in ("fitted.ply", "posture.ply", "correspondence.npz", "report.json", "landmarks.json", "fit.png"):
        assert (out / name).is_file(), name
    report = json.loads((out / "report.json").read_text())
    assert code == 0 and report["flagged"] is False, report["flags"]
    assert report["shape_distance_mm"] < 8.0          # vertex to vertex: no longer won by snapping
    q = report["quality"]
    assert q["surface_distance_fit_to_scan_m"] < 0.002 and q["surface_distance_scan_to_fit_m"] < 0.002, q
    assert q["collapsed_faces"] <= 0.005 and q["snapped_vertices"] <= 0.05 and q["flipped_faces"] <= 0.02, q
    # the landmarks read off the fit are written beside the predicted ones
    doc = json.loads((out / "landmarks.json").read_text())
    assert set(doc["from_fit"]) == set(doc["landmarks"])
    assert len(report["options"]) == 8
    assert any(o["pruned"] for o in report["options"]), "no hopeless option was pruned"
    # The chosen landmarks are the right ones, not their mirror image.
    gt, _, _ = read_landmarks(str(scan_path).replace(".ply", ".landmarks.json"))
    _, fitted, chosen, options = read_result(out)
    direct = np.linalg.norm(chosen - gt, axis=1).mean()
    mirrored = np.linalg.norm(chosen - gt[MIRROR_PERMUTATION], axis=1).mean()
    assert direct < 0.06 and direct < mirrored
    # Dense correspondence against the known map.
    scan = load_scan(scan_path)
    z = np.load(truth)
    e = map_correspondence_error(fitted, default_template.faces, scan.vertices, z["face"][scan.source_ids],
                                 z["bary"][scan.source_ids])
    s = ErrorSummary.of(e)
    assert s.mean_cm < 3.0 and s.under_10cm > 0.95


def test_transfer_through_the_demo_result(demo_result, tmp_path):
    out, *_ = demo_result
    fp = tmp_path / "fp.json"
    fp.write_text(json.dumps({"vertex_ids": {"a": 0, "b": 100}}))
    assert main(["transfer", str(out), "--colors", "checker", "--feature-points", str(fp), "-q"]) == 0
    m = trimesh.load(out / "transfer_colors.ply", process=False)
    assert np.ptp(np.asarray(m.visual.vertex_colors)[:, :3], axis=0).max() > 100
    pts = json.loads((out / "feature_points.json").read_text())["points"]
    assert set(pts) == {"a", "b"}


def test_non_human_shapes_are_refused(tmp_path, capsys):
    sphere = trimesh.creation.icosphere(subdivisions=4, radius=0.8)
    with pytest.raises(NotHumanError, match="convex hull"):
        check_human(scan_from_arrays(sphere.vertices, sphere.faces))
    box = trimesh.creation.box([0.5, 1.7, 0.3])
    path = tmp_path / "box.ply"
    box.export(path)
    assert main(["correspond", str(path), "--out", str(tmp_path / "o"), "-q"]) == 2
    err = capsys.readouterr().err
    assert "box.ply" in err and "not a person" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def _outcome(index, facing_sign, screen, final=None, pruned=False):
    lm = np.zeros((14, 3))
    lm[0] = (0, 1, 0)                       # head up
    lm[2] = (-0.2 * facing_sign, 0.6, 0)    # r_shoulder
    lm[5] = (0.2 * facing_sign, 0.6, 0)     # l_shoulder
    return OptionOutcome(index=index, flip=(1, 1, 1), landmark_score=0.0, predicted=lm, landmarks=lm,
                         posture=None, screen_distance=screen, shape_distance=final if final else screen,
                         refined=final is not None, pruned=pruned)


def test_assess_flags_an_ambiguous_mirror_and_a_bad_fit():
    opts = PipelineOptions()
    clear = [_outcome(0, 1, 0.004, 0.003), _outcome(1, -1, 0.009)]
    conf, flags = assess(clear, 0, opts)
    assert flags == [] and conf > 0.9
    close = [_outcome(0, 1, 0.004, 0.003), _outcome(1, -1, 0.0041)]
    conf, flags = assess(close, 0, opts)
    assert any("ambiguous orientation" in f for f in flags) and conf < 0.2
    bad = [_outcome(0, 1, 0.03, 0.025), _outcome(1, -1, 0.06)]
    conf, flags = assess(bad, 0, opts)
    assert any("large shape distance" in f for f in flags) and conf <= 0.1


def test_crossed_legs_are_detected_on_a_skeleton(default_template):
    """Knee (and below) labels on the wrong sides cross the legs; the rest skeleton does not."""
    from bodycorr.pipeline import crossed_limbs
    from data_schema.skeleton import JOINT_INDEX as J

    j = np.array(default_template.joints)
    assert crossed_limbs(j) == []
    x = j.copy()
    for a in ("knee", "ankle", "toe"):
        x[[J["r_" + a], J["l_" + a]]] = x[[J["l_" + a], J["r_" + a]]]
    assert crossed_limbs(x) == [("r_knee", "l_knee"), ("r_heel", "l_heel"), ("r_toe", "l_toe")]
    y = j.copy()
    y[[J["r_elbow"], J["l_elbow"]]] = y[[J["l_elbow"], J["r_elbow"]]]
    assert crossed_limbs(y) == [("r_elbow", "l_elbow")]


def test_the_demo_result_opens_in_the_viewer(demo_result):
    """`bodycorr view` on the real correspond output: one offline HTML page that draws in Chromium."""
    import os

    from bodycorr.viewer.browser import find_chromium, load_page

    out, *_ = demo_result
    assert main(["view", str(out), "-q"]) == 0
    page = out / "view.html"
    html = page.read_text()
    assert "http://" not in html.split("<script", 1)[0] and "src=\"http" not in html
    exe = find_chromium()
    if exe is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is not installed in CI: .ci/run must apt-get install it")
        pytest.skip("chromium not installed (apt-get install -y --no-install-recommends chromium)")
    run = load_page(page, chromium=exe)
    assert run.title == "bodycorr-viewer-ok" and run.errors == "", (run.errors, run.console[-5:])
    assert float(run.status["data-nonblank"]) > 0.05


def test_stages_posture_shape_for_survivors_dense_for_the_best(default_template):
    """Every surviving option gets the posture-and-shape stage (here: however far the runner-up's full
    posture fit lies behind, refit_ratio=10); only the one closest to the scan after it gets the dense
    fit, and the result is a faithful map (no collapsed faces, nothing snapped)."""
    from bodycorr.assets import demo_scan_paths
    from bodycorr.pipeline import correspond

    scan_path, _ = demo_scan_paths()
    scan = load_scan(scan_path)
    opts = PipelineOptions(max_options=3, max_shape_fits=2, min_shape_fits=2, dense_fits=1, refit_ratio=10.0,
                           posture={"nn_rounds": 3})
    res = correspond(scan, default_template, options=opts)
    staged = [o for o in res.options if o.posture_shape is not None]
    dense = [o for o in res.options if o.shape is not None]
    assert len(staged) == 2 and len(dense) == 1
    assert res.chosen == dense[0].index == min(staged, key=lambda o: o.screen_distance).index
    # the dense stage improves on its start, surface to surface
    assert res.best.surface_distance < 0.5 * res.best.screen_distance
    q = res.best.quality
    assert q["collapsed_faces"] <= 0.005 and q["snapped_vertices"] <= 0.05 and q["flipped_faces"] <= 0.05, q
    assert q["surface_distance_fit_to_scan_m"] < 0.002 and q["surface_distance_scan_to_fit_m"] < 0.002, q
    report = res.report()
    assert report["quality"] == q and len(report["posture_shape"]["coefficients"]) > 0


def test_measure_the_demo_result_against_its_known_rest_body(demo_result, default_template):
    """Issue 17 end to end: the demo scan (a synthetic body in a walking step, remeshed, noisy) through
    ``correspond`` and ``measure``, against the same measurements of the body it was made from, in
    the rest posture (the synthetic population's subject 0 of seed 0)."""
    from bodycorr.measurements import definitions
    from bodycorr.measurements.rest import RestBody
    from bodycorr.measurements.take import take_all
    from bodycorr.synth.population import _context, subject_shape

    out, _, _, _ = demo_result
    code, text, err = run_cli(["measure", out])
    assert code == 0, err
    got = json.loads(text)["measurements"]
    ctx = _context()
    v, j = ctx.model.body(subject_shape(ctx, 0, 0)[0])
    t = default_template
    truth = {n: x.value for n, x in take_all(definitions(), RestBody(v, t.faces, j, t.landmark_ids, t.weights)).items()}
    errors = {n: abs(got[n] - truth[n]) for n in truth}
    girths = [n for n in truth if n.endswith("circumference") or "_circumference_" in n]
    assert abs(got["stature"] - truth["stature"]) < 0.02, errors
    assert np.median([errors[n] for n in girths]) < 0.01, errors


def test_python_api_takes_a_trimesh_and_saves_what_correspond_writes(demo_result, tmp_path):
    """`bodycorr.correspond` on a trimesh mesh in millimetres: the same body as the CLI's result, a
    folder written by `.save()` that the readers accept, the fit as a trimesh; a bad object is refused."""
    import trimesh

    import bodycorr
    from data_schema.errors import InputError
    from data_schema.result_folder import read_report

    out, scan_path, _, _ = demo_result
    mesh = trimesh.load(str(scan_path), process=False)
    mesh = trimesh.Trimesh(mesh.vertices * 1000.0, mesh.faces, process=False)
    res = bodycorr.correspond(mesh, options=PipelineOptions(max_options=2), units="mm")
    fitted = res.to_trimesh()
    assert isinstance(fitted, trimesh.Trimesh) and len(fitted.faces) == len(res.template.faces)
    cli_fit = trimesh.load(str(out / "fitted.ply"), process=False)
    # the CLI's fit is in the scan's units (m); the API works in meters: the same body within 5 mm
    assert np.abs(np.sort(fitted.vertices[:, 1]) - np.sort(cli_fit.vertices[:, 1])).mean() < 0.005
    report = res.save(tmp_path / "api")
    assert read_report(tmp_path / "api")["chosen_option"] == report["chosen_option"]
    assert (tmp_path / "api" / "fitted.ply").is_file() and not (tmp_path / "api" / "fit.png").exists()
    with pytest.raises(InputError):
        bodycorr.correspond(object())


def test_prune_and_prune_refined_keep_the_options_that_can_win():
    opts = PipelineOptions()
    outs = [replace(_outcome(i, 1, 0.01), posture_distance=d)
            for i, d in enumerate([0.0150, 0.0140, 0.0300, 0.0183])]
    pruned = prune(outs, opts)
    # the two best by posture distance survive (the third-best, 18.3 mm, is within 1.3 x 14 + 3 mm
    # but beyond max_shape_fits)
    assert [o.pruned for o in pruned] == [False, False, True, True]
    survivors = [o.index for o in pruned if not o.pruned]
    # after the full posture fit: the runner-up within refit_ratio of the best is kept ...
    close = prune_refined(pruned, survivors, opts)
    assert [o.pruned for o in close] == [False, False, True, True]
    # ... one farther away is not posture-and-shape fitted
    far = [replace(o, posture_distance=0.0160) if o.index == 0 else o for o in pruned]
    far = prune_refined(far, survivors, opts)
    assert far[0].pruned and not far[1].pruned and "full posture fit" in far[0].note


def test_options_far_below_the_best_landmark_score_are_not_fitted(default_template):
    """The ranking prunes an option whose landmark score lies more than ``score_margin`` below the best
    one's before any posture fit; the others are screened, and prune() leaves the unfitted one out."""
    from types import SimpleNamespace

    from bodycorr.assets import demo_scan_paths
    from bodycorr.model_assets import default_model
    from bodycorr.pipeline import screen_postures

    scan = load_scan(demo_scan_paths()[0])
    predicted = list(default_model().predict(scan))[:3]
    scores = [100.0, 100.0 - 0.5 * 400.0, 100.0 - 1.5 * 400.0]
    options = [SimpleNamespace(points=o.points, flip=o.flip, score=s) for o, s in zip(predicted, scores)]
    outs = screen_postures(options, default_template, scan, PipelineOptions(score_margin=400.0))
    assert [o.posture is None for o in outs] == [False, False, True]
    assert outs[2].pruned and "not fitted" in outs[2].note and np.isinf(outs[2].posture_distance)
    kept = prune(outs, PipelineOptions(score_margin=400.0, min_shape_fits=3, max_shape_fits=3))
    assert [o.pruned for o in kept] == [False, False, True] and kept[2].note == outs[2].note
    # without a margin every option is fitted
    every = screen_postures(options, default_template, scan, PipelineOptions(score_margin=None))
    assert all(o.posture is not None for o in every)


def test_the_fit_is_given_the_networks_elbows_and_the_landmarks_command_the_hinges(shared_data):
    """FAUST tr_reg_041 (both arms bent): the landmark model puts its elbows on the hinges, the fit
    is given the options of the same model without that step (the template's elbow vertex is skinned
    to the forearm, so a hinge elbow would turn the fitted forearm), and the model passed in is left
    as it was."""
    from bodycorr.model_assets import default_model
    from bodycorr.pipeline import fitting_model, predict_options
    from data_schema.database import shared_database
    from data_schema.landmarks import LANDMARK_INDEX

    model = default_model()
    assert model.bent_elbows
    item = shared_database("faust_dev/remeshed_10k")["tr_reg_041"]
    scan = item.load_scan()
    _, fitted = predict_options(scan, model, PipelineOptions())
    assert model.bent_elbows and not fitting_model(model).bent_elbows
    assert model.hanging_elbows and not fitting_model(model).hanging_elbows
    hinged = model.predict(scan)
    elbows = [LANDMARK_INDEX["r_elbow"], LANDMARK_INDEX["l_elbow"]]
    plain = fitting_model(model).predict(scan)
    assert np.array_equal(fitted[0].points, plain[0].points)
    moved = np.linalg.norm(hinged[0].points[elbows] - fitted[0].points[elbows], axis=1)
    assert np.all(moved > 0.01), moved
    others = [i for i in range(14) if i not in elbows]
    assert np.array_equal(hinged[0].points[others], fitted[0].points[others])
    truth = item.landmarks_m[elbows]     # and the hinges are the truer elbows on this body
    assert np.all(np.linalg.norm(hinged[0].points[elbows] - truth, axis=1)
                  < np.linalg.norm(fitted[0].points[elbows] - truth, axis=1))


def test_the_elbows_and_knees_are_read_off_the_fit_at_their_lateral_points(tmp_path, shared_data):
    """FAUST tr_reg_000, landmark-free: ``from_fit`` reads the elbows and knees at the template's
    surface points lateral of its joints (``fitting.rig.reading_points``), FAUST's definition of them,
    and they are nearer FAUST's landmarks than the template's own landmark vertices (its elbow in
    front of the lateral point, its knee above the joint) by 1.5 cm on average; the rest are those
    vertices."""
    from bodycorr.assets import default_template
    from bodycorr.evaluation import surface_points
    from data_schema.database import shared_database
    from data_schema.landmarks import LANDMARK_INDEX, LANDMARK_NAMES
    from fitting.rig import reading_points

    item = shared_database("faust_dev/remeshed_10k")["tr_reg_000"]
    out = tmp_path / "r"
    assert main(["correspond", str(item.mesh), "--out", str(out), "-q", "--no-picture"]) == 0
    template = default_template()
    fitted = np.asarray(trimesh.load(out / "fitted.ply", process=False).vertices)
    doc = json.loads((out / "landmarks.json").read_text())
    from_fit = np.array([doc["from_fit"][n] for n in LANDMARK_NAMES])
    on, weights = reading_points(template.vertices, template.faces, template.joints, template.landmark_ids)
    read = surface_points(fitted, template.faces, on, weights)
    assert np.allclose(from_fit, read, atol=1e-6)
    joints = [LANDMARK_INDEX[n] for n in ("r_elbow", "l_elbow", "r_knee", "l_knee")]
    others = [i for i in range(14) if i not in joints]
    assert np.allclose(from_fit[others], fitted[template.landmark_ids[others]], atol=1e-6)
    truth = item.landmarks_m[joints]
    lateral = np.linalg.norm(from_fit[joints] - truth, axis=1).mean()
    own = np.linalg.norm(fitted[template.landmark_ids[joints]] - truth, axis=1).mean()
    assert lateral < own - 0.015, (lateral, own)


def test_the_shoulders_pull_on_the_fit_at_half_the_weight(shared_data, default_template):
    """FAUST tr_reg_007 and tr_reg_027 (pose 7, the arms raised and bent), landmark-free: with the
    shoulders' landmark weight at ``SHOULDER_WEIGHT`` in the posture stages the two fits' inter-subject
    correspondence error is at least 2 mm less than with the shoulders pulling as every other landmark
    (1.97 against 1.57 cm in the evaluation of all 50 scans), and the shoulders' factor is what the
    posture fit was given. (Before the elbows' hinge term the pair that gained most was pose 2's
    tr_reg_012 / 032, 1.73 -> 1.23 cm; with the hinge it is 1.22 cm at either weight.)"""
    from bodycorr.evaluation import ground_truth_vertices, pair_correspondence_error
    from bodycorr.pipeline import SHOULDER_WEIGHT, correspond
    from data_schema.database import shared_database
    from data_schema.landmarks import LANDMARK_INDEX

    db = shared_database("faust_dev/remeshed_10k")
    names = ("tr_reg_007", "tr_reg_027")
    scans = [load_scan(db[n].mesh) for n in names]
    truth = [ground_truth_vertices(db[n].mesh, 6890, 1.0) for n in names]
    error = {}
    for weight in (1.0, SHOULDER_WEIGHT):
        results = [correspond(s, options=PipelineOptions(shoulder_weight=weight)) for s in scans]
        factor = results[0].best.target_factor
        assert factor[LANDMARK_INDEX["r_shoulder"]] == factor[LANDMARK_INDEX["l_shoulder"]] == weight
        assert np.all(np.delete(factor, [LANDMARK_INDEX["r_shoulder"], LANDMARK_INDEX["l_shoulder"]]) == 1.0)
        fits = [r.best.shape.vertices for r in results]
        error[weight] = pair_correspondence_error(fits[0], fits[1], default_template.faces, *truth).mean()
    assert error[SHOULDER_WEIGHT] < error[1.0] - 0.002, error


def test_the_mouth_stays_behind_the_lips(shared_data, default_template):
    """FAUST tr_reg_012: the template's mouth cavity (``Template.interior``) gets no data term in the
    dense fit, so it stays inside the face; given one, the closest scan surface to the cavity is the
    cheeks' and the fit folds the mouth out over them (on 45 of FAUST's 50 scans over 50 template
    vertices lay a centimetre off the scan)."""
    from bodycorr.pipeline import correspond
    from data_schema.database import shared_database

    scan = load_scan(shared_database("faust_dev/remeshed_10k")["tr_reg_012"].mesh)
    mesh = trimesh.Trimesh(scan.vertices, scan.faces, process=False)
    inside = default_template.interior

    def outside_mm(template):
        fitted = correspond(scan, template=template).best.shape.vertices[inside]
        point, _, tri = trimesh.proximity.closest_point(mesh, fitted)
        return 1000 * np.einsum("ij,ij->i", fitted - point, mesh.face_normals[tri])

    kept = outside_mm(default_template)
    folded = outside_mm(replace(default_template, interior=None))
    assert (kept > 5).sum() <= 2 and kept.max() < 8, np.sort(kept)[-5:]
    assert (folded > 5).sum() > 20, np.sort(folded)[-5:]
