"""Tip landmarks moved to the surface extremes (lmnet.extremes), elbows placed along the arm and
the crotch between the legs (lmnet.limbs), alone and inside LandmarkModel."""
import numpy as np
import pytest
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from data_schema.landmarks import LANDMARK_INDEX
from lmnet import LandmarkModel
from lmnet.extremes import EXTREME_LANDMARKS, edge_graph, extreme_direction, refine_extremes
from lmnet.limbs import ELBOW_FROM_TIP, KNEE_FROM_HEEL, place_crotch, place_elbows, place_knees, surface_scale
from lmnet_bodies import demo_body, faust_body

TIPS = [LANDMARK_INDEX[n] for n in EXTREME_LANDMARKS]
OTHERS = [i for i in range(14) if i not in TIPS]
ELBOWS = [LANDMARK_INDEX["r_elbow"], LANDMARK_INDEX["l_elbow"]]
HANDS = [LANDMARK_INDEX["r_hand"], LANDMARK_INDEX["l_hand"]]
KNEES = [LANDMARK_INDEX["r_knee"], LANDMARK_INDEX["l_knee"]]
HEELS = [LANDMARK_INDEX["r_heel"], LANDMARK_INDEX["l_heel"]]
#: How far (m, geodesically) the elbows are slid up the arm.
SLIDE = 0.08
SHOULDERS = [LANDMARK_INDEX["r_shoulder"], LANDMARK_INDEX["l_shoulder"]]
#: How far (m, geodesically) each tip is moved back from its true place before refining.
SHIFT = (0.035, 0.045)


def _pulled_back(vertices, graph, truth):
    """The truth snapped to vertices, each tip moved 3.5-4.5 cm (geodesic) back from its extreme."""
    _, vid = cKDTree(vertices).query(truth)
    pts = vertices[vid]
    dist = dijkstra(graph, directed=False, indices=vid[TIPS], limit=SHIFT[1] + 0.01)
    moved = vid.copy()
    for row, i in enumerate(TIPS):
        ring = np.flatnonzero((dist[row] > SHIFT[0]) & (dist[row] < SHIFT[1]))
        moved[i] = ring[np.argmin(vertices[ring] @ extreme_direction(EXTREME_LANDMARKS[row], pts))]
    return vertices[moved], moved


@pytest.mark.parametrize("body", ["synthetic demo body", "FAUST tr_reg_047"])
def test_tips_return_to_the_surface_extremes(body, shared_data):
    scan, truth = demo_body() if body.startswith("synthetic") else faust_body()
    graph = edge_graph(scan.vertices, scan.faces)
    start, start_ids = _pulled_back(scan.vertices, graph, truth)
    pts, ids = refine_extremes(scan.vertices, graph, start, start_ids)
    assert np.array_equal(scan.vertices[ids], pts)               # still vertices of the scan
    assert np.array_equal(pts[OTHERS], start[OTHERS])             # only the tips move
    before = np.linalg.norm(start - truth, axis=1)[TIPS]
    after = np.linalg.norm(pts - truth, axis=1)[TIPS]
    assert np.all(before > 0.03)                                  # the perturbation is real
    assert np.all(after < before - 0.02), (before, after)
    # Hands (middle-finger tips) come back within 6 mm; every tip within 16 mm (the heel's back
    # is a flat stretch, the head's top a dome; the demo body's landmarks are 5 mm off its vertices).
    hands = [EXTREME_LANDMARKS.index(n) for n in ("r_hand", "l_hand")]
    assert np.all(after[hands] < 0.006), after
    assert np.all(after < 0.016), after


def test_neighbourhood_is_geodesic(shared_data):
    """A separate blob just beyond the fingertip is near in space but not on the hand: the
    refined hand stays on the finger (a Euclidean ball would jump onto the blob)."""
    import trimesh

    scan, truth = faust_body()
    hand = LANDMARK_INDEX["r_hand"]
    _, vid = cKDTree(scan.vertices).query(truth)
    tip = scan.vertices[vid[hand]]
    d = extreme_direction("r_hand", scan.vertices[vid])
    blob = trimesh.creation.icosphere(subdivisions=2, radius=0.01)
    bv = np.asarray(blob.vertices) + tip + d * 0.02              # 1 cm beyond the fingertip's surface
    v = np.concatenate([scan.vertices, bv])
    f = np.concatenate([scan.faces, np.asarray(blob.faces) + len(scan.vertices)])
    # (arrays, not a Scan: loading would drop the blob as debris)
    # it does lie beyond the fingertip along the forearm, so a Euclidean ball would take it
    reach = scan.vertices[np.linalg.norm(scan.vertices - tip, axis=1) < 0.2]
    assert (bv @ d).max() > (reach @ d).max() + 0.005
    graph = edge_graph(v, f)
    start, start_ids = _pulled_back(v, graph, truth)
    assert np.linalg.norm(v[start_ids[hand]] - bv, axis=1).min() < 0.2   # the blob is within reach
    pts, ids = refine_extremes(v, graph, start, start_ids)
    assert ids[hand] < len(scan.vertices)
    assert np.linalg.norm(pts[hand] - tip) < 0.006


@pytest.mark.parametrize("body, limb, keep", [("synthetic demo body", "arm", 0.75), ("FAUST tr_reg_047", "arm", 0.75),
                                              ("synthetic demo body", "leg", 0.9)])
def test_joints_slid_along_the_limb_come_back(body, limb, keep, shared_data):
    """Elbows (knees) slid 8 cm up the limb, away from the fingertip (heel), come back down it: the
    placement averages the given distance from the tip with the expected one, so it takes back
    about half of such a shift, less the body's own deviation from the constant. The knee's
    constant holds less well (the demo body's legs are 10% off it, FAUST tr_reg_047's 14-20%: no
    knee case there), so only a tenth of the shift is asked back for the knees."""
    joints, tips, constant, place = ((ELBOWS, HANDS, ELBOW_FROM_TIP, place_elbows) if limb == "arm"
                                     else (KNEES, HEELS, KNEE_FROM_HEEL, place_knees))
    scan, truth = demo_body() if body.startswith("synthetic") else faust_body()
    graph = edge_graph(scan.vertices, scan.faces)
    scale = surface_scale(scan.vertices, scan.faces)
    _, vid = cKDTree(scan.vertices).query(truth)
    dist = dijkstra(graph, directed=False, indices=vid[tips])
    # the constant holds on this body to within 12% (it is what makes the placement work)
    own = dist[[0, 1], vid[joints]]
    assert np.all(np.abs(own / scale - constant) < 0.12 * constant), own / scale
    moved = vid.copy()
    for row, e in enumerate(joints):
        ring = np.flatnonzero(np.abs(dist[row] - (own[row] + SLIDE)) < 0.005)
        moved[e] = ring[np.argmin(np.linalg.norm(scan.vertices[ring] - truth[e], axis=1))]
    start = scan.vertices[moved]
    pts, ids = place(scan.vertices, graph, scale, start, moved)
    assert np.array_equal(pts[[i for i in range(14) if i not in joints]],
                          start[[i for i in range(14) if i not in joints]])
    assert np.array_equal(scan.vertices[ids], pts)
    for row, e in enumerate(joints):
        got = dist[row, ids[e]]
        target = 0.5 * (constant * scale + dist[row, moved[e]])
        assert abs(got - target) < 0.005                       # on the ring at the averaged distance
        # along the limb (distance from the tip) the error shrinks (by at least a quarter for the elbows)
        assert abs(got - own[row]) < keep * abs(dist[row, moved[e]] - own[row]), (got, own[row])


def test_crotch_goes_to_the_saddle_between_the_legs():
    """From anywhere within 7 cm of the true crotch (in front, behind, beside), the crotch goes to
    one point, the front of the saddle between the legs: within 25 mm of the demo body's truth (its
    generator's rule, the front end of the perineum); only the crotch moves."""
    from lmnet.orientation import body_frame

    scan, truth = demo_body()
    v = scan.vertices
    graph = edge_graph(v, scan.faces)
    _, vid = cKDTree(v).query(truth)
    c = LANDMARK_INDEX["crotch"]
    dist = dijkstra(graph, directed=False, indices=[vid[c]], limit=0.08)[0]
    frame = body_frame(truth)
    ring = np.flatnonzero((dist > 0.03) & (dist < 0.07))
    starts = [ring[np.argmax(v[ring] @ frame[2])], ring[np.argmin(v[ring] @ frame[2])],
              ring[np.argmax(v[ring] @ frame[0])]]
    got = set()
    for k in starts:
        start = vid.copy()
        start[c] = k
        assert np.linalg.norm(v[k] - truth[c]) > 0.03
        pts, ids = place_crotch(v, graph, v[start], start)
        assert np.array_equal(np.delete(ids, c), np.delete(start, c))
        assert np.linalg.norm(pts[c] - truth[c]) < 0.025
        got.add(int(ids[c]))
    assert len(got) == 1


def test_model_refines_tips_on_held_out_faust(trained, faust, feature_cache):
    """On held-out FAUST bodies: the tips get better, the elbows, the crotch and the shoulders no
    worse, the ranking stays."""
    plain = LandmarkModel(graph=trained.graph, features=trained.features, n_candidates=trained.n_candidates,
                          extremes=False)
    for k in ("mean_", "loc_", "desc_", "edge_", "orient_", "orient_cond_", "ref_cloud_"):
        setattr(plain, k, getattr(trained, k))
    plain._prepare()
    tip_before, tip_after, elbow_before, elbow_after, crotch_before, crotch_after = [], [], [], [], [], []
    shoulder_before, shoulder_after = [], []
    for name in ("tr_reg_040", "tr_reg_043", "tr_reg_046"):
        item = faust[name]
        scan = item.load_scan()
        ft = trained.item_features(item, feature_cache)
        a = plain.predict_features(ft, mesh=(scan.vertices, scan.faces))
        b = trained.predict_features(ft, mesh=(scan.vertices, scan.faces))
        assert [o.score for o in a] == [o.score for o in b]
        assert [tuple(o.flip) for o in a] == [tuple(o.flip) for o in b]
        for y in b:
            assert np.array_equal(scan.vertices[y.vertex_ids], y.points)
        # without the mesh, predict_features cannot refine: the network's tips
        c = trained.predict_features(ft)
        assert np.array_equal(c[0].points, a[0].points)
        tip_before.append(np.linalg.norm(a[0].points - item.landmarks_m, axis=1)[TIPS])
        tip_after.append(np.linalg.norm(b[0].points - item.landmarks_m, axis=1)[TIPS])
        elbow_before.append(np.linalg.norm(a[0].points - item.landmarks_m, axis=1)[ELBOWS])
        elbow_after.append(np.linalg.norm(b[0].points - item.landmarks_m, axis=1)[ELBOWS])
        crotch_before.append(np.linalg.norm(a[0].points - item.landmarks_m, axis=1)[LANDMARK_INDEX["crotch"]])
        crotch_after.append(np.linalg.norm(b[0].points - item.landmarks_m, axis=1)[LANDMARK_INDEX["crotch"]])
        shoulder_before.append(np.linalg.norm(a[0].points - item.landmarks_m, axis=1)[SHOULDERS])
        shoulder_after.append(np.linalg.norm(b[0].points - item.landmarks_m, axis=1)[SHOULDERS])
    assert np.mean(elbow_after) < np.mean(elbow_before) + 0.005, (elbow_before, elbow_after)
    assert np.mean(crotch_after) < np.mean(crotch_before) + 0.005, (crotch_before, crotch_after)
    assert np.mean(shoulder_after) < np.mean(shoulder_before) + 0.005, (shoulder_before, shoulder_after)
    tip_before, tip_after = np.array(tip_before), np.array(tip_after)
    assert tip_after.mean() < tip_before.mean() - 0.005, (tip_before.mean(0), tip_after.mean(0))
    assert tip_after.mean() < 0.02, tip_after.mean(0)


def test_refinement_flags_survive_save_and_load(trained, tmp_path):
    off = LandmarkModel(graph=trained.graph, features=trained.features, n_candidates=trained.n_candidates,
                        extremes=False, elbows=False, knees=False, crotch=False, shoulders=False, bent_elbows=False,
                        hanging_elbows=False,
                        desc_min=None,
                        covariance="fixed")
    for k in ("mean_", "loc_", "desc_", "edge_", "orient_", "orient_cond_", "ref_cloud_"):
        setattr(off, k, getattr(trained, k))
    off._prepare()
    loaded = LandmarkModel.load(off.save(tmp_path / "off.lmnet.npz"))
    assert not (loaded.extremes or loaded.elbows or loaded.knees or loaded.crotch or loaded.shoulders
                or loaded.bent_elbows or loaded.hanging_elbows)
    assert loaded.covariance == "fixed" and loaded.desc_min is None
    loaded = LandmarkModel.load(trained.save(tmp_path / "on.lmnet.npz"))
    assert loaded.extremes and loaded.elbows and loaded.knees and loaded.crotch and loaded.shoulders
    assert loaded.bent_elbows and loaded.hanging_elbows and loaded.desc_min == trained.desc_min
    assert loaded.covariance == trained.covariance
