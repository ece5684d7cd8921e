"""Partial scans through the whole pipeline: FAUST bodies with a hand or the feet cut off. The missing
landmarks are reported as missing (not invented), the fit follows the scan where it has data, and the
report and the viewer show where it had none. A body seen from one side only gets its landmarks on the
body completed behind it."""
from __future__ import annotations

import numpy as np
import pytest

from data_schema.landmarks import LANDMARK_INDEX

SCAN = "tr_reg_001"
HAND_CUT_M = 0.12        # every vertex this close to the right hand's landmark goes: the hand off at the wrist
ANKLE_ABOVE_HEEL_M = 0.08


def _cut(scan, gone):
    from data_schema.scan import scan_from_arrays

    keep = ~np.any(gone[scan.faces], axis=1)
    return scan_from_arrays(scan.vertices, scan.faces[keep], units="m")


@pytest.fixture(scope="module")
def faust_body(shared_data):
    from data_schema.landmark_io import read_vertex_id_table
    from data_schema.scan import load_scan

    ids, _ = read_vertex_id_table(shared_data / "faust_dev/landmarks.json")
    scan = load_scan(shared_data / f"faust_dev/remeshed_10k/{SCAN}.ply")
    return scan, scan.vertices[ids]


@pytest.fixture(scope="module")
def hand_cut(faust_body, default_template):
    from bodycorr.pipeline import correspond

    scan, truth = faust_body
    gone = np.linalg.norm(scan.vertices - truth[LANDMARK_INDEX["r_hand"]], axis=1) < HAND_CUT_M
    partial = _cut(scan, gone)
    return partial, correspond(partial, default_template), correspond(scan, default_template)


def test_a_missing_hand_is_reported_and_flagged(hand_cut):
    partial, res, whole = hand_cut
    report = res.report()
    assert report["landmarks_missing"] == ["r_hand"]
    assert whole.report()["landmarks_missing"] == [] and not any("partial" in f for f in whole.flags)
    assert any(f.startswith("partial scan:") and "r_hand" in f for f in res.flags), res.flags
    no_data = report["no_data"]
    assert 0.005 < no_data["fraction"] < 0.1, no_data["fraction"]
    # the body parts the cut took (a part with a vertex or two just past the rule's 5 mm from the rim,
    # under 1% of it, is not one: here one vertex of the left forearm's part, 5.5 mm from the rim)
    parts = {name for name, share in no_data["regions"].items() if share >= 0.01}
    assert "r_forearm" in parts and parts <= {"r_forearm", "r_upper_arm"}, no_data
    # the report rounds the share to 4 digits
    assert len(no_data["vertices"]) / len(res.fitted_vertices) == pytest.approx(no_data["fraction"], abs=5e-5)
    assert whole.report()["no_data"]["fraction"] == 0.0


def test_the_fit_follows_the_scan_where_it_has_data(hand_cut, default_template):
    """Away from the cut the partial scan's fit is the whole scan's, to within a few millimetres."""
    partial, res, whole = hand_cut
    rest = np.ones(len(default_template.vertices), bool)
    rest[res.report()["no_data"]["vertices"]] = False
    bone = np.argmax(default_template.weights, axis=1)
    from data_schema.skeleton import BONE_NAMES

    far = rest & ~np.isin(bone, [BONE_NAMES.index("r_forearm"), BONE_NAMES.index("r_upper_arm")])
    d = np.linalg.norm(res.fitted_vertices[far] - whole.fitted_vertices[far], axis=1)
    # (median 4.8 mm before the shoulder step; 5.0 mm with it: the whole arm's shoulder moves along the arm,
    # the cut arm's keeps the network's place, and the posture fits part by that much everywhere)
    assert np.median(d) < 0.006 and d.mean() < 0.01, (np.median(d), d.mean())


def test_a_hand_cut_at_the_wrist_is_left_to_the_skeleton(hand_cut, default_template):
    """The template's hand past the stump has no data (the fits neither pull it nor let the scan pull it)
    and its landmark target goes on along the forearm past the stump, to the forearm's length, not on
    the stump where the model put it; the forearm before the stump keeps its data."""
    from data_schema.skeleton import BONE_NAMES

    _, res, _ = hand_cut
    h, e = (default_template.landmark_ids[LANDMARK_INDEX[n]] for n in ("r_hand", "r_elbow"))
    without = res.best.without_data
    assert without[h] and not without[e] and res.best.target_factor[LANDMARK_INDEX["r_hand"]] == 1.0
    hand, elbow = (res.best.targets[LANDMARK_INDEX[n]] for n in ("r_hand", "r_elbow"))
    on_stump = res.best.predicted[LANDMARK_INDEX["r_hand"]]
    assert np.linalg.norm(hand - elbow) > np.linalg.norm(on_stump - elbow) + 0.03
    forearm = np.argmax(default_template.weights, axis=1) == BONE_NAMES.index("r_forearm")
    assert 0.1 < without.sum() / forearm.sum() < 0.6 and not without[~forearm].any()
    assert np.array_equal(res.best.targets[LANDMARK_INDEX["r_elbow"]], res.best.predicted[LANDMARK_INDEX["r_elbow"]])


def test_the_viewer_shows_the_regions_without_data(hand_cut, tmp_path):
    from bodycorr.viewer.payload import build_scene
    from bodycorr.viewer.reader import read_result

    _, res, _ = hand_cut
    res.save(tmp_path / "out")
    scene = build_scene(read_result(tmp_path / "out"))
    import base64

    shown = np.frombuffer(base64.b64decode(scene["no_data"]), np.uint8)
    assert shown.sum() == len(res.report()["no_data"]["vertices"]) > 0
    assert any(r[0] == "no_data.regions" and "r_" in r[1] for r in scene["figures"])


def _feet_cut(scan, truth):
    """The scan without its feet (vertices less than ANKLE_ABOVE_HEEL_M above a true heel, within 25 cm of
    it) and the body's up direction (crotch -> mid-shoulders)."""
    at = {n: truth[i] for n, i in LANDMARK_INDEX.items()}
    up = 0.5 * (at["r_shoulder"] + at["l_shoulder"]) - at["crotch"]
    up /= np.linalg.norm(up)
    gone = np.zeros(len(scan.vertices), bool)
    for heel in ("r_heel", "l_heel"):
        h = truth[LANDMARK_INDEX[heel]]
        gone |= ((scan.vertices - h) @ up < ANKLE_ABOVE_HEEL_M) & (np.linalg.norm(scan.vertices - h, axis=1) < 0.25)
    return _cut(scan, gone), up


def test_feet_cut_at_the_ankles_lose_their_heels_and_toes(faust_body):
    """The landmark model still puts heels and toes on a body without feet (on the cut); they are
    reported missing, the rest are not."""
    from bodycorr.model_assets import default_model
    from bodycorr.partial import missing_landmarks

    scan, truth = faust_body
    partial, _ = _feet_cut(scan, truth)
    best = list(default_model().predict(partial))[0]
    missing = missing_landmarks(partial.vertices, partial.faces, best.points)
    assert set(missing) == {"r_heel", "r_toe", "l_heel", "l_toe"}, missing
    whole = list(default_model().predict(scan))[0]
    assert missing_landmarks(scan.vertices, scan.faces, whole.points) == ()


def test_a_missing_tip_loses_its_extra_weight():
    """A tip at a rim marks where the scan of the part ends, not the precise tip: it weighs as an
    ordinary landmark, or nothing when the fit follows only the data (trim_rims)."""
    from bodycorr.pipeline import tip_weights

    r, lh = LANDMARK_INDEX["r_hand"], LANDMARK_INDEX["l_hand"]
    w = tip_weights(3.0, 0.1, ("r_hand",))
    assert w[r] == 0.1 and w[lh] == 3.0 and w[LANDMARK_INDEX["head"]] == 0.1
    assert tip_weights(3.0, 0.1, ("r_hand",), trim=True)[r] == 0.0


def test_legs_cut_at_the_ankles_get_knees_and_heels_by_the_template(faust_body, default_template):
    """FAUST tr_reg_001 with the feet cut 8 cm above the heels, its heels put on the stumps' ends (as the
    landmark model does), the knees 7 cm up the thighs (as the model does), the other landmarks true:
    the knee targets come back to within 4 cm of the true knees, the heel targets from the stumps to
    within 5 cm of the true heels, the toes are left out, the rest stays."""
    from bodycorr.partial import cut_leg_targets, missing_landmarks, rims

    scan, truth = faust_body
    partial, up = _feet_cut(scan, truth)
    loops = rims(partial.vertices, partial.faces)
    on_cut = np.unique(np.concatenate([ids for ids, perimeter in loops if perimeter > 0.15]))
    points = truth.copy()
    for knee in ("r_knee", "l_knee"):
        points[LANDMARK_INDEX[knee]] += 0.07 * up
    for name in ("r_heel", "l_heel", "r_toe", "l_toe"):   # on the stump's end, as predicted
        i = LANDMARK_INDEX[name]
        points[i] = partial.vertices[on_cut[np.argmin(np.linalg.norm(partial.vertices[on_cut] - truth[i], axis=1))]]
    missing = missing_landmarks(partial.vertices, partial.faces, points, loops)
    assert set(missing) == {"r_heel", "r_toe", "l_heel", "l_toe"}, missing
    targets, factor, without = cut_leg_targets(points, missing, partial.vertices, loops, default_template)
    for heel, toe, knee in (("r_heel", "r_toe", "r_knee"), ("l_heel", "l_toe", "l_knee")):
        h, k = LANDMARK_INDEX[heel], LANDMARK_INDEX[knee]
        before, after = (np.linalg.norm(p[h] - truth[h]) for p in (points, targets))
        assert after < 0.05 and after < 0.6 * before, (heel, before, after)
        assert np.linalg.norm(targets[k] - truth[k]) < 0.04, knee
        assert factor[LANDMARK_INDEX[toe]] == 0.0
        t = LANDMARK_INDEX[toe]   # the toe, left out of the fit, goes where the template's foot puts it
        assert np.linalg.norm(targets[t] - truth[t]) < 0.6 * np.linalg.norm(points[t] - truth[t]), toe
    kept = [i for n, i in LANDMARK_INDEX.items()
            if n not in ("r_heel", "l_heel", "r_knee", "l_knee", "r_toe", "l_toe")]
    assert np.array_equal(targets[kept], points[kept]) and factor[kept[:8]].min() == 1.0
    # the template's feet past the stumps have no data, the knees and the shins above the cuts do
    from data_schema.skeleton import BONE_NAMES

    bone = np.argmax(default_template.weights, axis=1)
    ids = default_template.landmark_ids
    for side in ("r_", "l_"):
        foot = bone == BONE_NAMES.index(side + "foot")
        assert without[ids[LANDMARK_INDEX[side + "heel"]]] and not without[ids[LANDMARK_INDEX[side + "knee"]]]
        assert without[foot].mean() > 0.9 and not without[bone == BONE_NAMES.index(side + "thigh")].any()
    whole, ones, nothing = cut_leg_targets(truth, (), scan.vertices, rims(scan.vertices, scan.faces), default_template)
    assert np.array_equal(whole, truth) and ones.min() == 1.0 and not nothing.any()


def test_a_front_view_gets_its_landmarks_from_the_completed_body(faust_body):
    from bodycorr.model_assets import load_model
    from bodycorr.partial import landmark_options, scan_rims
    from data_schema.landmarks import front_direction
    from data_schema.single_view import seen_from

    scan, truth = faust_body
    seen = seen_from(scan.vertices, scan.faces, scan.vertices.mean(axis=0) + 2.5 * front_direction(truth))
    view = _cut(scan, ~seen)
    assert "single_view" in view.meta and scan_rims(view) == []   # its silhouette is no cut
    model = load_model(None)
    best = landmark_options(model, view)[0]
    # every vertex id is one of the scan's (the made-up side's moved to the nearest seen vertex)
    assert np.all((best.vertex_ids >= 0) & (best.vertex_ids < view.n_vertices))
    alone = list(model.predict(view))[0]    # on the visible side alone (before the completion)
    err, err_alone = (np.linalg.norm(o.points - truth, axis=1) for o in (best, alone))
    assert err.mean() < 0.5 * err_alone.mean(), (err.mean(), err_alone.mean())
    assert err[LANDMARK_INDEX["head"]] < 0.03 and err[LANDMARK_INDEX["crotch"]] < 0.08, err


def test_a_front_view_gives_no_data_behind_it_and_leaves_its_hidden_landmarks_out(faust_body, shared_data):
    import trimesh

    from bodycorr.partial import SINGLE_VIEW_JOINTS, scan_missing_landmarks
    from data_schema.landmarks import front_direction
    from data_schema.scan import vertex_normals
    from data_schema.single_view import seen_from
    from fitting.energies import NORMAL_GATE_DEGREES
    from fitting.shape import data_terms
    from fitting.surface import SurfaceQuery

    scan, truth = faust_body
    view = _cut(scan, ~seen_from(scan.vertices, scan.faces, scan.vertices.mean(axis=0) + 2.5 * front_direction(truth)))
    camera = view.meta["single_view"]["camera"]
    assert camera @ front_direction(truth) > 0.9
    # the subject's registration: a body in the template's topology lying on the scan, front and back
    reg = trimesh.load(shared_data / f"faust_dev/registrations/{SCAN}.ply", process=False)
    cur, faces = np.asarray(reg.vertices, float), np.asarray(reg.faces, np.int64)
    normals = vertex_normals(cur, faces)
    query = SurfaceQuery(view.vertices, view.faces, view.normals)
    gate = np.cos(np.radians(NORMAL_GATE_DEGREES))
    weights = {}
    for facing in (None, camera):
        terms, _ = data_terms(cur, normals, faces, query, view.vertices, view.normals, "surface", 1.0, 1.0,
                              gate, trim=True, facing=facing)
        weights[facing is None] = terms[0][2]
    back = normals @ camera < 0
    # without: some of the back (2% here, on a body lying on the scan) pulled onto the front
    assert weights[True][back].sum() >= 0.01 * back.sum()
    assert weights[False][back].sum() == 0 and weights[False][~back].sum() == weights[True][~back].sum()
    # the joints behind which the landmarks sit are left out; a landmark placed behind the seen
    # surface (the head top 5 cm behind it) is missing; the tips of hands and toes are seen
    assert set(scan_missing_landmarks(view, truth)) == set(SINGLE_VIEW_JOINTS)
    behind = truth.copy()
    behind[LANDMARK_INDEX["head"]] -= 0.05 * camera
    assert set(scan_missing_landmarks(view, behind)) == set(SINGLE_VIEW_JOINTS) | {"head"}


FOREARM_RADIUS_M = 0.06   # the right forearm cut: past the elbow, this close to the elbow-to-hand axis
ARM_SCAN = "tr_reg_000"   # the arms held away from the body: the cut takes the forearm and nothing else
ELBOW_AROUND_M = 0.05     # the scan's surface this close to the true elbow


def _forearm_cut(scan, truth):
    """The scan without its right forearm and hand (the vertices past 10% of the way from the elbow to
    the hand, within FOREARM_RADIUS_M of that axis, the surface joining them to the hand's landmark)."""
    from data_schema.mesh import mesh_components

    e, h = truth[LANDMARK_INDEX["r_elbow"]], truth[LANDMARK_INDEX["r_hand"]]
    axis = h - e
    t = (scan.vertices - e) @ axis / (axis @ axis)
    near = (t > 0.1) & (np.linalg.norm(scan.vertices - (e + np.clip(t, 0, 1)[:, None] * axis), axis=1)
                        < FOREARM_RADIUS_M)
    _, label = mesh_components(scan.faces[near[scan.faces].all(axis=1)], len(scan.vertices))
    hand = np.argmin(np.linalg.norm(scan.vertices - h, axis=1))
    return _cut(scan, near & (label == label[hand]))


@pytest.fixture(scope="module")
def arm_body(shared_data):
    from data_schema.landmark_io import read_vertex_id_table
    from data_schema.scan import load_scan

    ids, _ = read_vertex_id_table(shared_data / "faust_dev/landmarks.json")
    scan = load_scan(shared_data / f"faust_dev/remeshed_10k/{ARM_SCAN}.ply")
    return scan, scan.vertices[ids]


def test_an_arm_cut_below_the_elbow_gets_its_elbow_by_the_other_arm(arm_body, default_template):
    """FAUST tr_reg_000 without its right forearm, its hand put on the stump's end and its elbow 8 cm up
    the upper arm (as the landmark model does), the other landmarks true: the hand is missing and left
    out of the fit, the elbow target comes back to within 3 cm of the true elbow, the rest stays."""
    from bodycorr.partial import cut_arm_targets, missing_landmarks, rims

    scan, truth = arm_body
    partial = _forearm_cut(scan, truth)
    loops = rims(partial.vertices, partial.faces)
    on_cut = np.unique(np.concatenate([ids for ids, perimeter in loops if perimeter > 0.15]))
    points = truth.copy()
    s, e, h = (LANDMARK_INDEX[n] for n in ("r_shoulder", "r_elbow", "r_hand"))
    points[e] -= 0.08 * (truth[e] - truth[s]) / np.linalg.norm(truth[e] - truth[s])
    points[h] = partial.vertices[on_cut[np.argmin(np.linalg.norm(partial.vertices[on_cut] - truth[e], axis=1))]]
    missing = missing_landmarks(partial.vertices, partial.faces, points, loops)
    assert missing == ("r_hand",), missing
    targets, factor, without = cut_arm_targets(points, missing, partial.vertices, loops, default_template)
    assert np.linalg.norm(targets[e] - truth[e]) < 0.03 < np.linalg.norm(points[e] - truth[e])
    assert factor[h] == 0.0 and np.delete(factor, h).min() == 1.0
    assert np.array_equal(np.delete(targets, e, axis=0), np.delete(points, e, axis=0))
    # the template's forearm past the stump has no data: the hand and most of the forearm, not the elbow
    from data_schema.skeleton import BONE_NAMES

    forearm = np.argmax(default_template.weights, axis=1) == BONE_NAMES.index("r_forearm")
    rest = default_template.vertices
    ids = default_template.landmark_ids
    assert without[ids[h]] and not without[ids[e]] and not without[~forearm].any()
    assert 0.6 < without.sum() / forearm.sum() < 1.0, without.sum() / forearm.sum()
    assert np.linalg.norm(rest[without] - rest[ids[e]], axis=1).min() > 0.02
    whole, ones, nothing = cut_arm_targets(truth, (), scan.vertices, rims(scan.vertices, scan.faces), default_template)
    assert np.array_equal(whole, truth) and ones.min() == 1.0 and not nothing.any()


def test_an_arm_cut_below_the_elbow_keeps_its_length(arm_body, default_template):
    """The whole pipeline on tr_reg_000 without its right forearm: the fitted right upper arm (shoulder
    to elbow landmark) is as long as the true one, 0.33 m, and near the whole scan's fit (the fit used to
    fold the forearm back onto it: 0.22 m), and the scan's surface around the elbow is covered by the
    template's elbow (on the rest template, within a few cm of its elbow landmark, as on the whole scan's
    fit), not by its forearm folded back."""
    from bodycorr.pipeline import correspond

    scan, truth = arm_body
    partial = _forearm_cut(scan, truth)
    res, whole = correspond(partial, default_template), correspond(scan, default_template)
    s, e = (default_template.landmark_ids[LANDMARK_INDEX[n]] for n in ("r_shoulder", "r_elbow"))
    arm = [np.linalg.norm(r.fitted_vertices[e] - r.fitted_vertices[s]) for r in (res, whole)]
    true_arm = np.linalg.norm(truth[LANDMARK_INDEX["r_elbow"]] - truth[LANDMARK_INDEX["r_shoulder"]])
    assert abs(arm[0] - true_arm) < 0.03 and abs(arm[0] - arm[1]) < 0.05, (arm, true_arm)
    # the scan around its elbow is covered by the template's elbow, not by its forearm or hand
    from scipy.spatial import cKDTree

    around = np.linalg.norm(partial.vertices - truth[LANDMARK_INDEX["r_elbow"]], axis=1) < ELBOW_AROUND_M
    rest = default_template.vertices
    reach = [np.median(np.linalg.norm(rest[cKDTree(r.fitted_vertices).query(partial.vertices[around])[1]]
                                      - rest[e], axis=1)) for r in (res, whole)]
    assert reach[0] < 0.06 and reach[0] < reach[1] + 0.02, reach
