"""Shoulders placed along and around the arm (lmnet.limbs.place_shoulders, ring_point), bent
elbows on their hinges (hinge_point, place_bent_elbows) and hanging arms' elbows turned to the
lateral epicondyle (hanging_point, place_hanging_elbows), on generated tubes, the shipped synthetic
demo body and real FAUST bodies."""
import numpy as np
import pytest
import trimesh
from scipy.sparse.csgraph import dijkstra
from scipy.spatial import cKDTree

from data_schema.landmarks import LANDMARK_INDEX
from lmnet.extremes import edge_graph
from lmnet.limbs import (ARMS, ELBOW_BACK_DEG, SHOULDER_FROM_TIP, SHOULDERS, hanging_point, hinge_point,
                         place_bent_elbows, place_hanging_elbows, place_shoulders, ring_point)
from lmnet.orientation import body_frame
from lmnet_bodies import demo_body, faust_body

SHOULDER_IDS = [LANDMARK_INDEX[j] for j, _ in SHOULDERS]
HAND_IDS = [LANDMARK_INDEX[t] for _, t in SHOULDERS]
ELBOW_IDS = [LANDMARK_INDEX[j] for j, _ in ARMS]
#: How far (degrees) the shoulders are turned around the arm's root, front or back, before placing.
TURN_DEG = 90.0


def test_ring_point_on_a_cylinder():
    """On a generated cylinder along z: the vertex in the reference direction from the axis, the
    half-way direction with weight 0.5, and no answer for a reference along the axis."""
    cyl = trimesh.creation.cylinder(radius=0.05, height=0.3, sections=72)
    v = np.asarray(cyl.vertices)
    band = np.flatnonzero(np.abs(v[:, 2] - v[:, 2].max()) < 1e-9)     # one rim: a ring of 72
    angle = np.degrees(np.arctan2(v[band, 1], v[band, 0]))
    # the reference need not lie in the ring's plane: only its projection counts
    got = ring_point(v, band, np.array([0.0, 1.0, 0.7]))
    assert abs(np.degrees(np.arctan2(v[got, 1], v[got, 0])) - 90.0) < 3.0
    start = v[band[np.argmin(np.abs(angle - 0.0))]]                    # at 0 degrees
    got = ring_point(v, band, np.array([0.0, 1.0, 0.0]), start=start, weight=0.5)
    assert abs(np.degrees(np.arctan2(v[got, 1], v[got, 0])) - 45.0) < 3.0
    assert ring_point(v, band, np.array([0.0, 0.1, 1.0]), min_cross=0.3) is None
    assert ring_point(v, band[:3], np.array([1.0, 0.0, 0.0])) is None


@pytest.mark.parametrize("body", ["synthetic demo body", "FAUST tr_reg_047"])
def test_shoulders_turned_around_the_arm_come_back(body, shared_data):
    """Shoulders turned a quarter turn around the arm's root (to its front, then to its back) come
    back towards the truth on average, none gets worse, and each stays on the ring at the averaged
    distance from the fingertip; only the shoulders move. (The top of the arm's loop is not exactly
    the acromion on every body, the demo body's is 60 degrees off, so the gain is asked on average.)"""
    scan, truth = demo_body() if body.startswith("synthetic") else faust_body()
    v = scan.vertices
    graph = edge_graph(v, scan.faces)
    _, vid = cKDTree(v).query(truth)
    dist = dijkstra(graph, directed=False, indices=vid[HAND_IDS])
    head = vid[LANDMARK_INDEX["head"]]
    own = dist[[0, 1], vid[SHOULDER_IDS]]
    # the ratio holds on this body to within 5% (it is what places the shoulder along the arm)
    assert np.all(np.abs(own / dist[:, head] - SHOULDER_FROM_TIP) < 0.05 * SHOULDER_FROM_TIP), own / dist[:, head]
    front = body_frame(truth)[2]
    before, after = [], []
    for sign in (1.0, -1.0):
        moved = vid.copy()
        for row, s in enumerate(SHOULDER_IDS):
            near = dijkstra(graph, directed=False, indices=vid[s], limit=0.15)
            ring = np.flatnonzero(np.isfinite(near) & (np.abs(dist[row] - own[row]) < 0.005))
            c = v[ring].mean(axis=0)
            axis = np.linalg.svd(v[ring] - c, full_matrices=False)[2][-1]
            r0 = truth[s] - c
            r0 -= axis * (r0 @ axis)
            side = np.cross(axis, r0)
            side *= sign * np.sign(side @ front)
            want = c + np.cos(np.radians(TURN_DEG)) * r0 + np.sin(np.radians(TURN_DEG)) * side
            moved[s] = ring[np.argmin(np.linalg.norm(v[ring] - want, axis=1))]
        start = v[moved]
        pts, ids = place_shoulders(v, graph, start, moved)
        others = [i for i in range(14) if i not in SHOULDER_IDS]
        assert np.array_equal(ids[others], moved[others])
        assert np.array_equal(v[ids], pts)
        for row, s in enumerate(SHOULDER_IDS):
            target = 0.5 * (SHOULDER_FROM_TIP * dist[row, head] + dist[row, moved[s]])
            assert abs(dist[row, ids[s]] - target) < 0.005              # on the ring at the averaged distance
        before.append(np.linalg.norm(start - truth, axis=1)[SHOULDER_IDS])
        after.append(np.linalg.norm(pts - truth, axis=1)[SHOULDER_IDS])
    before, after = np.array(before), np.array(after)
    assert np.all(before > 0.04), before                                # the perturbation is real
    assert np.all(after < before + 0.005), (before, after)
    assert after.mean() < 0.9 * before.mean(), (before, after)


def test_shoulders_stay_without_a_frame_or_a_path():
    """Degenerate landmarks (no body frame) or a head not joined to the arms leave the shoulders."""
    scan, truth = demo_body()
    v = scan.vertices
    graph = edge_graph(v, scan.faces)
    _, vid = cKDTree(v).query(truth)
    flat = v[vid].copy()
    flat[LANDMARK_INDEX["head"]] = flat[LANDMARK_INDEX["crotch"]]
    pts, ids = place_shoulders(v, graph, flat, vid)
    assert np.array_equal(ids, vid)
    # a separate blob carrying the head landmark: no path from the fingertips to it
    blob = trimesh.creation.icosphere(subdivisions=2, radius=0.05)
    off = len(v)
    v2 = np.vstack([v, np.asarray(blob.vertices) + truth[LANDMARK_INDEX["head"]] + [0.0, 0.3, 0.0]])
    f2 = np.vstack([scan.faces, np.asarray(blob.faces) + off])
    start = vid.copy()
    start[LANDMARK_INDEX["head"]] = off
    pts, ids = place_shoulders(v2, edge_graph(v2, f2), v2[start], start)
    assert np.array_equal(ids, start)


def test_a_cut_hand_keeps_its_shoulder_distance(shared_data):
    """FAUST tr_reg_047 with the right hand cut off (every face within 12 cm of the fingertip gone):
    the "fingertip" is then the stump's rim and its path to the head is short by the hand, so with
    the mesh's rims given the right shoulder keeps its own distance from it (only turned around the
    arm), while the left arm is placed as on the whole body."""
    from data_schema.mesh import open_edges

    scan, truth = faust_body()
    v = scan.vertices
    graph = edge_graph(v, scan.faces)
    _, vid = cKDTree(v).query(truth)
    r_hand = LANDMARK_INDEX["r_hand"]
    gone = dijkstra(graph, directed=False, indices=vid[r_hand], limit=0.12) < 0.12
    faces = scan.faces[~gone[scan.faces].any(axis=1)]
    cut_graph = edge_graph(v, faces)
    rims = np.unique(open_edges(faces))
    # the stump's end: the rim vertex nearest to the lost fingertip among those still joined to the
    # body (fingers cut loose leave small islands with their own rims)
    body = np.isfinite(dijkstra(cut_graph, directed=False, indices=vid[SHOULDER_IDS[0]]))
    stump = rims[body[rims]]
    start = vid.copy()
    start[r_hand] = stump[np.argmin(np.linalg.norm(v[stump] - truth[r_hand], axis=1))]
    with_rims, ids = place_shoulders(v, cut_graph, v[start], start, rims)
    without, ids_without = place_shoulders(v, cut_graph, v[start], start)
    d = dijkstra(cut_graph, directed=False, indices=start[r_hand], limit=2.0)
    rs, ls = SHOULDER_IDS
    assert abs(d[ids[rs]] - d[start[rs]]) < 0.005                      # the right arm: its own distance
    assert abs(d[ids_without[rs]] - d[start[rs]]) > 0.005              # without the rims it moves along (9 mm)
    assert ids[ls] == ids_without[ls]                                   # the left arm is untouched by the cut


def test_a_foot_cut_at_the_ankle_keeps_its_knee(shared_data):
    """FAUST tr_reg_041 (standing) with both feet cut off (every vertex less than 8 cm above its heel
    and within 25 cm of it): the "heel" is then on the stump, 8 cm above the true one, and the
    knee's expected path from it no longer holds. With the mesh's rims given the knees stay where
    they were (here: at the truth); without them they move off it (4-5 cm here)."""
    from data_schema.mesh import open_edges
    from lmnet.limbs import LEGS, place_knees, surface_scale

    scan, truth = faust_body("tr_reg_041")
    v = scan.vertices
    frame = body_frame(truth)
    _, vid = cKDTree(v).query(truth)
    gone = np.zeros(len(v), bool)
    for _, heel in LEGS:
        h = truth[LANDMARK_INDEX[heel]]
        gone |= ((v - h) @ frame[1] < 0.08) & (np.linalg.norm(v - h, axis=1) < 0.25)
    faces = scan.faces[~gone[scan.faces].any(axis=1)]
    cut_graph = edge_graph(v, faces)
    rims = np.unique(open_edges(faces))
    start = vid.copy()
    for _, heel in LEGS:   # the model puts a cut-off heel on the stump's rim, at the back
        j = LANDMARK_INDEX[heel]
        start[j] = rims[np.argmin(np.linalg.norm(v[rims] - truth[j], axis=1))]
    scale = surface_scale(v, faces)
    _, ids = place_knees(v, cut_graph, scale, v[start], start, rims=rims)
    _, ids_without = place_knees(v, cut_graph, scale, v[start], start)
    for knee, _ in LEGS:
        k = LANDMARK_INDEX[knee]
        assert ids[k] == start[k]                                               # kept at the truth
        assert np.linalg.norm(v[ids_without[k]] - truth[k]) > 0.02              # moved off it


def _bent_tube(bend_deg: float, radius: float = 0.04, segment: float = 0.3, sections: int = 48):
    """A closed tube of two straight segments (an upper arm along -z from (0, 0, segment) to the
    origin, a forearm turned ``bend_deg`` towards +x), each ring of ``sections`` vertices, the far
    end capped by one vertex (the "fingertip", returned as the last vertex). Joint at the origin."""
    t = np.radians(bend_deg)
    up, fore = np.array([0.0, 0.0, -1.0]), np.array([np.sin(t), 0.0, -np.cos(t)])
    angles = np.linspace(0.0, 2 * np.pi, sections, endpoint=False)
    rings = []
    for s in np.arange(-segment, segment + 1e-9, 0.005):
        d = up if s < 0 else fore
        mid = s * d          # s < 0 on the upper arm: above the joint
        # the ring's plane bisects the bend at the joint so that the two segments meet without overlap
        n = up + fore if abs(s) < 1e-12 else d
        n = n / np.linalg.norm(n)
        a = np.array([0.0, 1.0, 0.0])
        b = np.cross(n, a)
        rings.append(mid + radius * (np.outer(np.cos(angles), a) + np.outer(np.sin(angles), b)))
    v = np.vstack(rings + [segment * fore + radius * fore, -segment * up - radius * up])
    faces = []
    m, k = len(rings), sections
    for r in range(m - 1):
        for j in range(k):
            a0, a1, b0, b1 = r * k + j, r * k + (j + 1) % k, (r + 1) * k + j, (r + 1) * k + (j + 1) % k
            faces += [[a0, a1, b1], [a0, b1, b0]]
    tip, top = m * k, m * k + 1
    faces += [[(m - 1) * k + j, (m - 1) * k + (j + 1) % k, tip] for j in range(k)]
    faces += [[top, (j + 1) % k, j] for j in range(k)]
    return v, np.array(faces), tip


@pytest.mark.parametrize("bend", [60.0, 100.0])
def test_hinge_point_on_a_bent_tube(bend):
    """On a generated tube bent at the origin: the hinge's lateral end is the surface point on the
    joint's bending axis (within 25 degrees of it, seen from the joint), on the side the sign names
    (-y for a right elbow bending towards +x, +y for a left one), wherever on the elbow's ring the
    search starts, and turned ELBOW_BACK_DEG towards the outside of the bend when asked; a tube bent
    20 degrees gives none."""
    v, f, tip = _bent_tube(bend)
    graph = edge_graph(v, f)
    from_tip = dijkstra(graph, directed=False, indices=tip)
    at = np.flatnonzero(np.linalg.norm(v, axis=1) < 0.041)      # the ring through the joint
    for start in at[:: len(at) // 4]:
        right = hinge_point(v, from_tip, int(start), 1.0)
        left = hinge_point(v, from_tip, int(start), -1.0)
        for got, side in ((right, -1.0), (left, 1.0)):     # within 25 degrees of the axis's end
            assert side * v[got, 1] > np.cos(np.radians(25.0)) * np.linalg.norm(v[got]), v[got]
    # turned towards the back of the elbow: the outside of the bend is -x - z here (the upper arm
    # comes down -z to the joint, the forearm leaves towards +x)
    outside = np.array([-np.cos(np.radians(bend / 2)), 0.0, -np.sin(np.radians(bend / 2))])
    for side, sign in ((-1.0, 1.0), (1.0, -1.0)):
        got = v[hinge_point(v, from_tip, int(at[0]), sign, back_deg=ELBOW_BACK_DEG)]
        turn = np.radians(ELBOW_BACK_DEG)
        want = np.cos(turn) * np.array([0.0, side, 0.0]) + np.sin(turn) * outside
        assert got @ want > np.cos(np.radians(12.0)) * np.linalg.norm(got), (bend, side, got)
    v, f, tip = _bent_tube(20.0)
    from_tip = dijkstra(edge_graph(v, f), directed=False, indices=tip)
    start = int(np.argmin(np.linalg.norm(v - [0.04, 0.0, 0.0], axis=1)))
    assert hinge_point(v, from_tip, start, 1.0) is None
    # a straight tube asked for no least bend: parallel axes meet nowhere, no answer and no error
    v, f, tip = _bent_tube(0.0)
    from_tip = dijkstra(edge_graph(v, f), directed=False, indices=tip)
    start = int(np.argmin(np.linalg.norm(v - [0.04, 0.0, 0.0], axis=1)))
    assert hinge_point(v, from_tip, start, 1.0, min_bend_deg=0.0) is None


def _elbows_displaced(v: np.ndarray, graph, vid: np.ndarray, down: float = 0.03) -> np.ndarray:
    """``vid`` with each elbow moved ``down`` (m, edge path from the fingertip) down the forearm
    and to the far side of the arm."""
    moved = vid.copy()
    for joint, tip in ARMS:
        e, h = LANDMARK_INDEX[joint], LANDMARK_INDEX[tip]
        d = dijkstra(graph, directed=False, indices=vid[h], limit=1.0)
        ring = np.flatnonzero((np.abs(d - (d[vid[e]] - down)) < 0.005)
                              & (np.linalg.norm(v - v[vid[e]], axis=1) < 0.15))
        c = v[ring].mean(axis=0)
        away = c - (v[vid[e]] - c)
        moved[e] = ring[np.argmin(np.linalg.norm(v[ring] - away, axis=1))]
    return moved


def _faust_elbows_placed(name: str, down: float, place, **kwargs):
    """A FAUST registration's true landmarks with the elbows displaced (:func:`_elbows_displaced`),
    then placed by ``place``: ``((graph, true vertex ids), moved ids, placed ids, the elbows' errors
    before, after)``; asserts that nothing but the elbows moved."""
    scan, truth = faust_body(name)
    v = scan.vertices
    graph = edge_graph(v, scan.faces)
    _, vid = cKDTree(v).query(truth)
    moved = _elbows_displaced(v, graph, vid, down=down)
    pts, ids = place(v, graph, v[moved], moved, **kwargs)
    others = [i for i in range(14) if i not in ELBOW_IDS]
    assert np.array_equal(ids[others], moved[others]) and np.array_equal(v[ids], pts)
    before = np.linalg.norm(v[moved] - truth, axis=1)[ELBOW_IDS]
    after = np.linalg.norm(pts - truth, axis=1)[ELBOW_IDS]
    return (graph, vid), moved, ids, before, after


def test_bent_elbows_come_back_to_the_hinge(shared_data):
    """FAUST registrations with both arms bent (tr_reg_041, tr_reg_049): elbows moved 3 cm down the
    forearm and to its far side come back to the lateral elbow (within 3 cm of FAUST's, nearer
    than they were); a straight arm (tr_reg_000) keeps its elbow; only the elbows move."""
    for name, bent in (("tr_reg_041", True), ("tr_reg_049", True), ("tr_reg_000", False)):
        # the hinge's lateral end, unturned
        _, moved, ids, before, after = _faust_elbows_placed(name, 0.03, place_bent_elbows, back_deg=0.0)
        if bent:
            assert np.all(after < 0.03) and np.all(after < before - 0.02), (name, before, after)
        else:
            assert np.array_equal(ids, moved), name


def test_bent_elbows_of_a_synthetic_body_come_back(tmp_path):
    """A body of bodycorr's generator in a boxing guard (both elbows bent; its truth is the
    template's elbow vertex, which lies about 26 degrees in front of the hinge's lateral end):
    elbows moved 1 cm down the forearm and to its far side come back to within 3.5 cm of the
    truth, nearer by at least 4 cm (a bend this deep puts 3 cm down the forearm past where the
    upper arm's rings start)."""
    from bodycorr.synth.population import make_demo_scan
    from data_schema.landmark_io import read_landmarks
    from data_schema.scan import load_scan

    path = tmp_path / "guard.ply"
    make_demo_scan(path, seed=3, posture="boxing_guard")
    scan = load_scan(path)
    truth, _, _ = read_landmarks(tmp_path / "guard.landmarks.json")
    v = scan.vertices
    graph = edge_graph(v, scan.faces)
    _, vid = cKDTree(v).query(truth)
    moved = _elbows_displaced(v, graph, vid, down=0.01)
    pts, _ = place_bent_elbows(v, graph, v[moved], moved, back_deg=0.0)
    before = np.linalg.norm(v[moved] - truth, axis=1)[ELBOW_IDS]
    after = np.linalg.norm(pts - truth, axis=1)[ELBOW_IDS]
    assert np.all(after < 0.035) and np.all(after < before - 0.04), (before, after)


def test_hanging_point_on_a_straight_tube():
    """A generated straight tube hanging along -z (the body's up +z, front +y): the right arm's
    elbow goes to its lateral side (+x, away from the other shoulder) turned ELBOW_BACK_DEG
    towards the back (-y), the left arm's (-x) likewise, within 10 degrees, wherever on the ring it
    starts; a raised arm (its lateral side towards the other shoulder) and a bent one get none."""
    v, f, tip = _bent_tube(0.0)
    from_tip = dijkstra(edge_graph(v, f), directed=False, indices=tip)
    frame = np.array([[-1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]])     # left, up, front
    at = np.flatnonzero(np.abs(v[:, 2]) < 1e-9)                                 # the joint's ring
    back = ELBOW_BACK_DEG
    for start in at[:: len(at) // 4]:
        for sign, want in ((1.0, -back), (-1.0, 180.0 + back)):
            got = hanging_point(v, from_tip, int(start), sign, frame, outward=np.array([sign, 0.0, 0.0]))
            angle = np.degrees(np.arctan2(v[got, 1], v[got, 0]))
            assert abs((angle - want + 180.0) % 360.0 - 180.0) < 10.0, (sign, angle)
            assert hanging_point(v, from_tip, int(start), sign, frame, outward=np.array([-sign, 0.0, 0.0])) is None
    v, f, tip = _bent_tube(60.0)
    from_tip = dijkstra(edge_graph(v, f), directed=False, indices=tip)
    start = int(np.argmin(np.linalg.norm(v - [0.04, 0.0, 0.0], axis=1)))
    assert hanging_point(v, from_tip, start, 1.0, frame, outward=np.array([1.0, 0.0, 0.0])) is None


def test_hanging_elbows_come_back_around_the_arm(shared_data):
    """FAUST registrations standing with straight arms at the sides (tr_reg_000, tr_reg_010):
    elbows moved to the far side of the arm come back to its lateral side, within 3 cm of FAUST's
    lateral elbows and nearer by at least 2 cm, at the distance from the fingertip they were given;
    a registration with both arms bent (tr_reg_041) keeps its elbows; only the elbows move."""
    for name, hanging in (("tr_reg_000", True), ("tr_reg_010", True), ("tr_reg_041", False)):
        (graph, vid), moved, ids, before, after = _faust_elbows_placed(name, 0.0, place_hanging_elbows)
        if hanging:
            assert np.all(after < 0.03) and np.all(after < before - 0.02), (name, before, after)
            tips = dijkstra(graph, directed=False, indices=vid[HAND_IDS])
            assert np.allclose(tips[[0, 1], ids[ELBOW_IDS]], tips[[0, 1], moved[ELBOW_IDS]], atol=0.006)
        else:
            assert np.array_equal(ids, moved), name
