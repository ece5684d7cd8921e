"""Joint landmarks placed from the limbs' own geometry: elbows and knees along the limb, bent
elbows on their hinges, hanging arms' elbows on their lateral side, the crotch where the legs
meet, the shoulders along and around the arm.

Once the middle-finger tip is found almost exactly (:mod:`lmnet.extremes`), it is a reference
point on the arm: the lateral elbow lies at a nearly fixed geodesic distance from it, the length
of the forearm and the hand, which scales with the body (its size: the square root of the
surface area). On the training population (the first 20 bodies of ``bodycorr synth --n 150
--seed 1``, the default model's) that distance is ``ELBOW_FROM_TIP`` x sqrt(area) (both arms)
with a coefficient of variation of 4%, about 15 mm; the Markov network's elbow was off along the
arm by 32 mm on average on FAUST, while its position around the arm (its front/back/side) is no
worse than anything the geometry alone gives (a lateral-extreme rule across the limb, as the
template's landmark rule, was tried and left the elbows as they were on held-out synthetic bodies).
The lateral knee is likewise at a nearly fixed distance from the back of the heel
(``KNEE_FROM_HEEL``, 4%). Neither holds when the tip is the end of a stump (a scan cut at the
wrist or the ankle: the "tip" lies on or near the cut's rim, short of the true one by what was
cut): such a limb keeps the network's joint (``rims``, :data:`TIP_RIM_REACH`; on FAUST bodies
with the feet cut at the ankles the rule put the knees 7 cm up the thighs).

:func:`place_along` therefore keeps the network's choice around the limb and corrects it along
the limb: the joint moves to the vertex nearest (in space) to the network's joint among those
whose geodesic distance from the tip is the average of the network joint's own distance and the
expected one (the average of two estimates with similar errors; the expected distance alone was
worse on SCAPE, ``benchmarks/RESULTS.md``).
Geodesic distances are Dijkstra distances along the mesh's edges (scipy), as for the constants.

:func:`place_bent_elbows` then moves the elbow of a bent arm onto its hinge: the forearm's and the
upper arm's axes (lines through the centres of their rings) meet at the joint, the elbow bends
about their cross product, and the lateral epicondyle is at that axis's lateral end (turned
:data:`ELBOW_BACK_DEG` towards the back of the elbow, as on a hanging arm), which end following
from the side alone because an elbow bends one way only. Along the arm this replaces the
fingertip distance, around it the network's guess; on FAUST the network's elbows were off around
the arm by 20-26 mm at random and the bent arms' elbows are the ones it missed most. An arm bent
less than :data:`ELBOW_MIN_BEND_DEG` keeps the elbow placed along it (its hinge axis is ill-defined).

:func:`place_hanging_elbows` turns the elbow of such a straight arm, where it hangs at the side,
around the arm on its ring to the lateral epicondyle: the arm's lateral side (perpendicular to the
upper arm and to the body's front, away from the body) turned :data:`ELBOW_BACK_DEG`
towards the back, where the humerus of an arm hanging relaxed puts it. On FAUST the network's
elbows of straight arms were 20-40 degrees in front of FAUST's, around the arm. A raised straight
arm (its lateral side towards the head) keeps the network's guess: how its humerus is turned is
not seen.

:func:`place_crotch` puts the crotch at the front end of the saddle between the legs, the point
first reached from both heels (see the function).

:func:`place_shoulders` moves each shoulder (acromion) both along the arm and around it. Along:
the fingertip's path to the shoulder is a nearly fixed fraction of its path on to the top of the
head (``SHOULDER_FROM_TIP``, CV 2-2.5% on the training population; the ratio is free of the
body's size and of holes that change its area), averaged with the network shoulder's own
distance as for the elbows. Around: on the ring of vertices at that distance (the arm's root, a
closed loop over the shoulder and through the armpit) the network's shoulder is turned half-way
(``SHOULDER_TURN``) towards the top of the loop, the direction of the body's up seen from the
loop's centre (:func:`ring_point`). The network's shoulders were off around the arm, front or
back, by 20-30 mm on real bodies, at random (FAUST: bias under 16 mm on every axis); both steps
together take 5-9 mm off FAUST's shoulders and 14-17 mm off SCAPE's. The loop's top alone,
without the network's, was worse on held-out synthetic bodies (the template's acromion is not
exactly the top of that loop). Choices and figures in ``benchmarks/RESULTS.md``.
"""
from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from data_schema.landmarks import EPICONDYLE_BACK_DEG, LANDMARK_INDEX
from data_schema.mesh import vertex_areas

from .orientation import body_frame

#: Expected edge-path (Dijkstra) distance from the middle-finger tip to the lateral elbow, as a
#: fraction of sqrt(surface area); measured on 20 bodies of the training population (seed 1, not
#: the held-out bodies the choices were made on).
ELBOW_FROM_TIP = 0.341
#: Weight of the expected distance against the network elbow's own (0: keep the network's).
ELBOW_BLEND = 0.5
#: Half-width (m) of the band of vertices at the target distance; about half an edge of a
#: 10k-vertex body, so the band is a closed ring of vertices around the arm.
RING_HALF_WIDTH = 0.005
#: Farthest the search from the fingertip goes (m): beyond any adult's fingertip-to-elbow length.
MAX_REACH = 0.8
#: Expected edge-path distance from the back of the heel to the lateral knee over sqrt(surface
#: area), measured as :data:`ELBOW_FROM_TIP` is (the same 20 bodies).
KNEE_FROM_HEEL = 0.389
#: Weight of the expected distance against the network knee's own.
KNEE_BLEND = 0.5
#: Geodesic radius (m) around the network's crotch searched for the saddle between the legs, and
#: how far (m) above the saddle's lowest value its perineum reaches (chosen on held-out synthetic
#: bodies and SCAPE, ``benchmarks/RESULTS.md``).
CROTCH_RADIUS = 0.10
CROTCH_TOLERANCE = 0.01
#: Expected edge-path distance from the middle-finger tip to the shoulder as a fraction of the
#: fingertip's distance to the top of the head (the same path, on over the shoulder); measured on
#: the truth of 20 bodies of a seed-1 synthetic population (``bodycorr synth --n 20 --seed 1``,
#: the training population's seed, not the held-out bodies the choices were made on): 0.633 and
#: 0.631 for the right and left arm, CV 2.0% and 2.5%.
SHOULDER_FROM_TIP = 0.632
#: Weight of the expected distance against the network shoulder's own.
SHOULDER_BLEND = 0.5
#: Fraction of the angle around the arm by which the network's shoulder is turned towards the
#: top of the arm's root (0: keep the network's; 1: the geometric rule alone).
SHOULDER_TURN = 0.5
#: Farthest the search from a fingertip goes for the shoulders (m): beyond any adult's path from
#: the fingertip to the top of the head.
HEAD_REACH = 2.0
#: Geodesic radius (m) around the network's joint within which its ring around the limb is taken:
#: the part of the arm root's loop (35-45 cm round on an adult) around the network's shoulder,
#: short of any other body part at the same distance from the fingertip (chosen with the rest of
#: the rule, not tuned on its own).
AROUND_REACH = 0.15
#: Least fraction of the reference direction that must lie in the ring's plane for the ring to
#: give a direction (about 17 degrees off the limb's axis); below it only the distance is used.
MIN_CROSS = 0.3
#: A fingertip this close (m, edge path) to a rim of the mesh (an open edge) may be the stump of a
#: cut arm, not a fingertip (a hand cut at the wrist leaves its "tip" up to ~6 cm from the rim,
#: ``bodycorr.partial``): its path to the head is then short by the missing hand and the ratio does
#: not hold, so that arm's shoulder keeps its own distance.
TIP_RIM_REACH = 0.08
#: Least angle (degrees) between the upper arm's and the forearm's axes for an elbow to be put on
#: its hinge (:func:`place_bent_elbows`); a straighter arm's hinge axis is ill-defined (chosen on
#: held-out synthetic bodies: 25 / 45 / 60 degrees, ``benchmarks/RESULTS.md``).
ELBOW_MIN_BEND_DEG = 45.0
#: Edge-path range (m) from the elbow, towards the hand and towards the shoulder, of the rings
#: whose centres give the forearm's and the upper arm's axes: clear of the elbow's own bulge and
#: short of the wrist and the armpit on an adult.
HINGE_AXIS_NEAR = 0.04
HINGE_AXIS_FAR = 0.15
#: Spacing (m) of those rings along the limb.
HINGE_AXIS_STEP = 0.01
#: Least number of rings on each side for an axis to be fitted.
HINGE_MIN_RINGS = 5
#: Least number of vertices for a ring's centre to count (a ring has 20-40 on a 10k-vertex arm).
HINGE_MIN_RING_VERTICES = 6
#: The rings are taken within this distance (m) of the elbow, so a band that reaches another body
#: part at the same distance from the fingertip (a hand on the hip) does not join them.
HINGE_REACH = 0.20
#: The two axes of a hinge's bones meet at the joint: axes passing further apart than this (m) saw
#: something other than one bent arm, and the joint centre found from them this far (m) from the
#: network's elbow is not its elbow.
HINGE_AXES_GAP = 0.02
HINGE_JOINT_REACH = 0.12
#: Radius (m) around the joint centre in which the hinge's lateral end is sought on the surface.
HINGE_SURFACE_REACH = 0.10
#: Below this ``sin^2`` of the angle between the two axes they count as parallel.
PARALLEL_TOL = 1e-9
#: Turn (degrees) from an elbow's lateral direction towards the back of the elbow (the olecranon:
#: the back of a hanging arm, the outside of a bent one's bend) at which its lateral epicondyle lies
#: seen from the joint (:func:`place_hanging_elbows`, :func:`hinge_point`). A relaxed arm hangs with
#: the palm towards the thigh, the humerus turned inwards, so the epicondyle faces out and back.
#: Chosen on SCAPE's hanging arms (0 / 30 / 60 degrees back: their elbows 78.9 / 65.8 / 80.9 mm
#: against the network's 71.5, ``benchmarks/RESULTS.md``); TOSCA's (75.9 / 70.3 / 66.6 against 75.1)
#: and FAUST's (30.2 / 25.4 / 34.0 against 32.4) agree; the synthetic bodies' elbows follow the
#: template's landmark, in front of the lateral end, and do not. On bent arms (0 / 30 / 60 degrees
#: towards the outside of the bend) SCAPE 141 / 126 / 112, TOSCA 139 / 130 / 124, FAUST 18.0 / 16.8
#: / 32.2 mm: the same turn is kept for both.
ELBOW_BACK_DEG = EPICONDYLE_BACK_DEG
#: (shoulder, hand) landmark names per side.
SHOULDERS = (("r_shoulder", "r_hand"), ("l_shoulder", "l_hand"))
#: (elbow, hand) landmark names per side.
ARMS = (("r_elbow", "r_hand"), ("l_elbow", "l_hand"))
#: (knee, heel) landmark names per side.
LEGS = (("r_knee", "r_heel"), ("l_knee", "l_heel"))


def surface_scale(vertices: np.ndarray, faces: np.ndarray) -> float:
    """sqrt(surface area) of a mesh, meters; ``vertices`` (n, 3), ``faces`` (m, 3)."""
    return float(np.sqrt(vertex_areas(np.asarray(vertices, float), np.asarray(faces, np.int64)).sum()))


def place_along(vertices: np.ndarray, graph: csr_matrix, scale: float, points: np.ndarray,
                vertex_ids: np.ndarray, limbs, from_tip: float, blend: float,
                rims: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Move joint landmarks of one option along their limbs (see the module docstring).

    Parameters
    ----------
    vertices : (n, 3) mesh vertices, meters.
    graph : (n, n) edge-length graph of the mesh (:func:`lmnet.extremes.edge_graph`).
    scale : sqrt(surface area) of the mesh, meters (:func:`surface_scale`).
    points : (14, 3) the option's landmarks (the tips already refined), meters.
    vertex_ids : (14,) their vertex indices.
    limbs : ``(joint, tip)`` landmark-name pairs (:data:`ARMS`, :data:`LEGS`).
    from_tip : expected tip-to-joint edge-path distance over ``scale``.
    blend : weight of the expected distance against the network joint's own.
    rims : vertex ids on the mesh's open edges (:func:`data_schema.mesh.open_edges`), or None for a
        closed mesh; a limb whose tip lies within :data:`TIP_RIM_REACH` of one may end at a cut
        (a foot cut at the ankle leaves its "heel" on the stump, 8 cm above the true one), so its
        joint stays where the network put it.

    Returns
    -------
    points : (14, 3), vertex_ids : (14,) with the joints moved (the rest unchanged).
    """
    v = np.asarray(vertices, float)
    pts, vids = np.asarray(points, float).copy(), np.asarray(vertex_ids, np.int64).copy()
    tips = [vids[LANDMARK_INDEX[t]] for _, t in limbs]
    dist = dijkstra(graph, directed=False, indices=tips, limit=MAX_REACH)
    for row, (joint, _) in enumerate(limbs):
        i = LANDMARK_INDEX[joint]
        own = dist[row, vids[i]]
        if not np.isfinite(own):
            continue   # the joint is not on the tip's component: nothing to measure along
        if rims is not None and len(rims) > 0 and dist[row, rims].min() < TIP_RIM_REACH:
            continue   # the tip may be a stump's end: the expected distance from it does not hold
        target = blend * from_tip * scale + (1.0 - blend) * own
        ring = np.flatnonzero(np.abs(dist[row] - target) < RING_HALF_WIDTH)
        if len(ring) == 0:
            continue
        best = ring[np.argmin(np.linalg.norm(v[ring] - pts[i], axis=1))]
        pts[i], vids[i] = v[best], best
    return pts, vids


def place_elbows(vertices: np.ndarray, graph: csr_matrix, scale: float, points: np.ndarray,
                 vertex_ids: np.ndarray, from_tip: float = ELBOW_FROM_TIP, blend: float = ELBOW_BLEND,
                 rims: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The elbows moved along the arm from the fingertip (:func:`place_along` with :data:`ARMS`)."""
    return place_along(vertices, graph, scale, points, vertex_ids, ARMS, from_tip, blend, rims)


def place_knees(vertices: np.ndarray, graph: csr_matrix, scale: float, points: np.ndarray,
                vertex_ids: np.ndarray, from_heel: float = KNEE_FROM_HEEL, blend: float = KNEE_BLEND,
                rims: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The knees moved along the leg from the back of the heel (:func:`place_along` with :data:`LEGS`)."""
    return place_along(vertices, graph, scale, points, vertex_ids, LEGS, from_heel, blend, rims)


def segment_axis(points: np.ndarray, from_tip: np.ndarray, distances: np.ndarray
                 ) -> tuple[np.ndarray, np.ndarray] | None:
    """A limb segment's axis from the centres of its rings at ``distances`` (m) from the tip.

    Parameters
    ----------
    points : (k, 3) the mesh vertices the rings may use, meters.
    from_tip : (k,) their edge-path distances from the limb's tip.
    distances : (r,) the rings' distances from the tip.

    Returns
    -------
    ``(centre (3,), direction (3,))`` of the least-squares line through the ring centres, or None
    with fewer than :data:`HINGE_MIN_RINGS` rings of :data:`HINGE_MIN_RING_VERTICES` vertices.
    """
    centres = []
    for d in distances:
        ring = np.abs(from_tip - d) < RING_HALF_WIDTH
        if ring.sum() >= HINGE_MIN_RING_VERTICES:
            centres.append(points[ring].mean(axis=0))
    if len(centres) < HINGE_MIN_RINGS:
        return None
    c = np.asarray(centres)
    mid = c.mean(axis=0)
    return mid, np.linalg.svd(c - mid, full_matrices=False)[2][0]


def _joint_axes(v: np.ndarray, from_tip: np.ndarray, joint: int):
    """The two segments' axes at a limb's joint (:func:`segment_axis`, rings from
    :data:`HINGE_AXIS_NEAR` to :data:`HINGE_AXIS_FAR` on either side of the joint's distance from the
    tip, among the vertices within :data:`HINGE_REACH` of it), both pointing away from the body.

    Returns ``(distal centre, distal direction, proximal centre, proximal direction, bend in degrees,
    the vertex ids near the joint)``, or None when the joint is not on the tip's component or a
    segment has too few rings.
    """
    at = float(from_tip[joint])
    if not np.isfinite(at):
        return None
    near = np.flatnonzero(np.linalg.norm(v - v[joint], axis=1) < HINGE_REACH)
    steps = np.arange(HINGE_AXIS_NEAR, HINGE_AXIS_FAR + 1e-9, HINGE_AXIS_STEP)
    around, around_tip = v[near], from_tip[near]
    distal = segment_axis(around, around_tip, at - steps)
    proximal = segment_axis(around, around_tip, at + steps)
    if distal is None or proximal is None:
        return None
    (cd, ud), (cp, up) = distal, proximal
    up = -up if (cd - cp) @ up < 0 else up
    ud = ud if (cd - cp) @ ud > 0 else -ud
    bend = float(np.degrees(np.arccos(np.clip(up @ ud, -1.0, 1.0))))
    return cd, ud, cp, up, bend, near


def hinge_point(vertices: np.ndarray, from_tip: np.ndarray, joint: int, lateral_sign: float,
                min_bend_deg: float = ELBOW_MIN_BEND_DEG, back_deg: float = 0.0) -> int | None:
    """The lateral end of a bent hinge joint's axis on the surface (the lateral epicondyle).

    The axes of the two segments (:func:`segment_axis`, rings from :data:`HINGE_AXIS_NEAR` to
    :data:`HINGE_AXIS_FAR` on either side of the joint's distance from the tip) span the plane the
    joint bends in; the hinge's axis is their cross product and passes through the point where they
    meet (the joint centre). An elbow bends only one way, so which end of that axis is lateral
    follows from the side alone, whatever the posture.

    Parameters
    ----------
    vertices : (n, 3) mesh vertices, meters.
    from_tip : (n,) edge-path distances from the limb's tip (the middle-finger tip).
    joint : vertex id of the joint landmark as placed so far.
    lateral_sign : +1 when ``proximal x distal`` (upper arm x forearm, both pointing away from the
        body) points laterally (the right elbow), -1 when it points medially (the left).
    min_bend_deg : least angle between the two axes.
    back_deg : turn (degrees) from the axis's lateral end towards the outside of the bend (the back
        of the joint); :func:`place_bent_elbows` gives :data:`ELBOW_BACK_DEG`.

    Returns
    -------
    The vertex within :data:`HINGE_SURFACE_REACH` of the joint centre whose direction from it is
    nearest the hinge's lateral end (turned by ``back_deg``), or None when the limb is too straight,
    a segment has too few rings, or the axes do not meet near the joint (:data:`HINGE_AXES_GAP`,
    :data:`HINGE_JOINT_REACH`).
    """
    v = np.asarray(vertices, float)
    axes = _joint_axes(v, from_tip, joint)
    if axes is None or axes[4] < min_bend_deg:
        return None
    return _hinge_end(v, joint, axes, lateral_sign, back_deg)


def _hinge_end(v: np.ndarray, joint: int, axes: tuple, lateral_sign: float, back_deg: float) -> int | None:
    """:func:`hinge_point` from the joint's axes (:func:`_joint_axes`)."""
    cd, ud, cp, up, _, _ = axes
    # the closest points of the two lines
    w = cp - cd
    b, dp, dd = up @ ud, up @ w, ud @ w
    den = 1.0 - b * b
    if den < PARALLEL_TOL:
        return None   # parallel axes (only with no least bend): they do not meet
    on_p = cp + ((b * dd - dp) / den) * up
    on_d = cd + ((dd - b * dp) / den) * ud
    if np.linalg.norm(on_p - on_d) > HINGE_AXES_GAP:
        return None
    centre = 0.5 * (on_p + on_d)
    if np.linalg.norm(centre - v[joint]) > HINGE_JOINT_REACH:
        return None
    axis = lateral_sign * np.cross(up, ud)
    axis /= np.linalg.norm(axis)
    outside = up - ud                            # away from the inside of the bend, across the axis
    outside /= np.linalg.norm(outside)
    turn = np.radians(back_deg)
    axis = np.cos(turn) * axis + np.sin(turn) * outside
    cand = np.flatnonzero(np.linalg.norm(v - centre, axis=1) < HINGE_SURFACE_REACH)
    if len(cand) == 0:
        return None
    r = v[cand] - centre
    return int(cand[np.argmax((r @ axis) / np.maximum(np.linalg.norm(r, axis=1), 1e-12))])


def place_bent_elbows(vertices: np.ndarray, graph: csr_matrix, points: np.ndarray, vertex_ids: np.ndarray,
                      paths: dict | None = None, min_bend_deg: float = ELBOW_MIN_BEND_DEG,
                      back_deg: float = ELBOW_BACK_DEG) -> tuple[np.ndarray, np.ndarray]:
    """Put the elbows of one option's bent arms on their hinges' lateral ends (:func:`hinge_point`).

    A bent arm shows where its elbow is: the forearm's and the upper arm's axes meet at the joint,
    and the lateral epicondyle is the lateral end of the axis the elbow bends about. Arms straighter
    than ``min_bend_deg`` keep the elbow placed along the arm (:func:`place_elbows`).

    Parameters
    ----------
    vertices : (n, 3) mesh vertices, meters.
    graph : (n, n) edge-length graph of the mesh (:func:`lmnet.extremes.edge_graph`).
    points : (14, 3) the option's landmarks (fingertips refined, elbows placed along the arm), meters.
    vertex_ids : (14,) their vertex indices.
    paths : the fingertips' edge-path distances shared by the options (:func:`place_shoulders`).
    min_bend_deg : least bend, degrees.
    back_deg : turn from the hinge's lateral end towards the back of the elbow, degrees.

    Returns
    -------
    points : (14, 3), vertex_ids : (14,) with the bent arms' elbows moved (the rest unchanged).
    """
    return place_elbows_around(vertices, graph, points, vertex_ids, paths, hanging=False,
                               min_bend_deg=min_bend_deg, back_deg=back_deg)


def hanging_point(vertices: np.ndarray, from_tip: np.ndarray, joint: int, lateral_sign: float, frame: np.ndarray,
                  outward: np.ndarray, back_deg: float = ELBOW_BACK_DEG,
                  min_bend_deg: float = ELBOW_MIN_BEND_DEG) -> int | None:
    """The lateral elbow of a straight arm hanging at the side: on the elbow's ring, lateral and
    ``back_deg`` towards the back.

    A straight arm shows no hinge axis (:func:`hinge_point`); where it hangs, its lateral side is
    known from the body: perpendicular to the upper arm and to the body's front, away from the body.

    Parameters
    ----------
    vertices : (n, 3) mesh vertices, meters.
    from_tip : (n,) edge-path distances from the limb's tip (the middle-finger tip).
    joint : vertex id of the elbow as placed so far (its distance from the tip is kept).
    lateral_sign : +1 for the right arm, -1 for the left (as :func:`hinge_point`).
    frame : (3, 3) the option's body frame (rows left, up, front: :func:`lmnet.orientation.body_frame`).
    outward : (3,) from the other shoulder to this arm's: an arm whose lateral side faces the other
        way is raised (above the shoulder its lateral side faces the head), not hanging.
    back_deg : turn from lateral towards the back, degrees.
    min_bend_deg : an arm bent this much or more is left to :func:`hinge_point`.

    Returns
    -------
    The vertex id, or None when the arm is bent, raised, or has too few rings for its axes.
    """
    v = np.asarray(vertices, float)
    axes = _joint_axes(v, from_tip, joint)
    if axes is None or axes[4] >= min_bend_deg:
        return None
    return _hanging_side(v, from_tip, joint, axes, lateral_sign, frame, outward, back_deg)


def _hanging_side(v: np.ndarray, from_tip: np.ndarray, joint: int, axes: tuple, lateral_sign: float,
                  frame: np.ndarray, outward: np.ndarray, back_deg: float) -> int | None:
    """:func:`hanging_point` from the joint's axes (:func:`_joint_axes`)."""
    _, _, _, up, _, near = axes
    at = float(from_tip[joint])
    front = np.asarray(frame, float)[2]
    lateral = _unit(-lateral_sign * np.cross(front, up))
    back = _unit(-(front - up * (front @ up)))
    if lateral is None or back is None or lateral @ np.asarray(outward, float) <= 0:
        return None
    ring = near[np.abs(from_tip[near] - at) < RING_HALF_WIDTH]
    turn = np.radians(back_deg)
    return ring_point(v, ring, np.cos(turn) * lateral + np.sin(turn) * back)


def place_hanging_elbows(vertices: np.ndarray, graph: csr_matrix, points: np.ndarray, vertex_ids: np.ndarray,
                         paths: dict | None = None, back_deg: float = ELBOW_BACK_DEG
                         ) -> tuple[np.ndarray, np.ndarray]:
    """Turn the elbows of one option's straight, hanging arms around the arm to their lateral
    epicondyle (:func:`hanging_point`); bent and raised arms are left as they are.

    Parameters
    ----------
    vertices, graph, points, vertex_ids, paths : as :func:`place_bent_elbows`.
    back_deg : turn from lateral towards the back, degrees (:data:`ELBOW_BACK_DEG`).

    Returns
    -------
    points : (14, 3), vertex_ids : (14,) with the hanging arms' elbows moved (the rest unchanged).
    """
    return place_elbows_around(vertices, graph, points, vertex_ids, paths, bent=False, back_deg=back_deg)


def place_elbows_around(vertices: np.ndarray, graph: csr_matrix, points: np.ndarray, vertex_ids: np.ndarray,
                        paths: dict | None = None, bent: bool = True, hanging: bool = True,
                        min_bend_deg: float = ELBOW_MIN_BEND_DEG, back_deg: float = ELBOW_BACK_DEG
                        ) -> tuple[np.ndarray, np.ndarray]:
    """Both elbow steps around the arm in one pass, each arm's two axes found once
    (:func:`_joint_axes`): a bent arm's elbow on its hinge (``bent``, :func:`hinge_point`), a straight
    hanging arm's on its lateral side (``hanging``, :func:`hanging_point`).

    Parameters
    ----------
    vertices, graph, points, vertex_ids, paths : as :func:`place_bent_elbows`.
    bent, hanging : which of the two steps to take.
    min_bend_deg : the bend from which an arm is bent, degrees.
    back_deg : turn towards the back of the elbow, degrees (:data:`ELBOW_BACK_DEG`).

    Returns
    -------
    points : (14, 3), vertex_ids : (14,) with the elbows moved (the rest unchanged).
    """
    v = np.asarray(vertices, float)
    pts, vids = np.asarray(points, float).copy(), np.asarray(vertex_ids, np.int64).copy()
    frame = body_frame(pts) if hanging else None
    shoulders = pts[LANDMARK_INDEX["r_shoulder"]] - pts[LANDMARK_INDEX["l_shoulder"]]
    paths = {} if paths is None else paths
    for (joint, tip), sign in zip(ARMS, (1.0, -1.0)):
        t = int(vids[LANDMARK_INDEX[tip]])
        if t not in paths:
            paths[t] = dijkstra(graph, directed=False, indices=t, limit=HEAD_REACH)
        i = LANDMARK_INDEX[joint]
        axes = _joint_axes(v, paths[t], int(vids[i]))
        if axes is None:
            continue
        best = None
        if axes[4] >= min_bend_deg:
            if bent:
                best = _hinge_end(v, int(vids[i]), axes, sign, back_deg)
        elif frame is not None:
            best = _hanging_side(v, paths[t], int(vids[i]), axes, sign, frame, sign * shoulders, back_deg)
        if best is not None:
            pts[i], vids[i] = v[best], best
    return pts, vids
    paths = {} if paths is None else paths
    shoulders = pts[LANDMARK_INDEX["r_shoulder"]] - pts[LANDMARK_INDEX["l_shoulder"]]
    for (joint, tip), sign in zip(ARMS, (1.0, -1.0)):
        t = int(vids[LANDMARK_INDEX[tip]])
        if t not in paths:
            paths[t] = dijkstra(graph, directed=False, indices=t, limit=HEAD_REACH)
        i = LANDMARK_INDEX[joint]
        best = hanging_point(v, paths[t], int(vids[i]), sign, frame, sign * shoulders, back_deg)
        if best is not None:
            pts[i], vids[i] = v[best], best
    return pts, vids


def place_crotch(vertices: np.ndarray, graph: csr_matrix, points: np.ndarray, vertex_ids: np.ndarray,
                 radius: float = CROTCH_RADIUS, tolerance: float = CROTCH_TOLERANCE
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Move the crotch of one option to the front end of the saddle between the legs.

    The crotch is where the two legs meet the torso: the point first reached from both heels (the
    minimum, over the vertices within ``radius`` (m, geodesic) of the network's crotch, of the
    larger of the two heels' edge-path distances). The perineum around it is flat, so that minimum
    is spread front to back; of the vertices within ``tolerance`` (m) of it, the most anterior one
    (the front of the option's body frame) is taken: the front end of the perineum, where the
    template's crotch rule puts it (``tools/build_template.py``).

    Parameters
    ----------
    vertices : (n, 3) mesh vertices, meters.
    graph : (n, n) edge-length graph of the mesh (:func:`lmnet.extremes.edge_graph`).
    points : (14, 3) the option's landmarks (heels already refined), meters.
    vertex_ids : (14,) their vertex indices.
    radius, tolerance : :data:`CROTCH_RADIUS`, :data:`CROTCH_TOLERANCE`.

    Returns
    -------
    points : (14, 3), vertex_ids : (14,) with the crotch moved (the rest unchanged).
    """
    v = np.asarray(vertices, float)
    pts, vids = np.asarray(points, float).copy(), np.asarray(vertex_ids, np.int64).copy()
    frame = body_frame(pts)
    i = LANDMARK_INDEX["crotch"]
    if frame is None:
        return pts, vids
    heels = [vids[LANDMARK_INDEX["r_heel"]], vids[LANDMARK_INDEX["l_heel"]]]
    from_crotch = dijkstra(graph, directed=False, indices=vids[i])
    near = np.flatnonzero(from_crotch <= radius)
    # A heel is at most (its distance to the crotch + radius) from any vertex near the crotch, so
    # the heels' searches can stop there: the same distances at a third less work on large scans.
    reach = float(from_crotch[heels].max())
    if not np.isfinite(reach):
        return pts, vids      # a leg on another component (a hole across the thigh): nothing to meet
    dist = dijkstra(graph, directed=False, indices=heels, limit=reach + radius + 1e-9)
    both = np.maximum(dist[0, near], dist[1, near])
    saddle = near[both <= both.min() + tolerance]
    best = saddle[np.argmax(v[saddle] @ frame[2])]
    pts[i], vids[i] = v[best], best
    return pts, vids


def _unit(x: np.ndarray) -> np.ndarray | None:
    n = np.linalg.norm(x)
    return x / n if n > 1e-12 else None


def ring_point(vertices: np.ndarray, ring: np.ndarray, reference: np.ndarray, start: np.ndarray | None = None,
               weight: float = 1.0, min_cross: float = 0.0) -> int | None:
    """The vertex of a ring around a limb that lies in ``reference``'s direction from the ring's centre.

    The ring (vertex ids of a closed band around the limb) gives the limb's own cross-section: its
    centroid is on the limb's axis and its least principal direction is the axis. ``reference``
    projected on the cross-section's plane gives the direction; the vertex whose direction from the
    centroid makes the least angle with it is returned (a ray from the axis, so a flat side of the
    limb does not let the point slide to the side's end as an extreme would). With a ``start``
    point (the network's joint) and ``weight`` < 1, the direction is that fraction of the way
    (in angle) from the start's direction to the reference's.

    Parameters
    ----------
    vertices : (n, 3) mesh vertices, meters.
    ring : (k,) vertex ids of the ring.
    reference : (3,) direction (need not be a unit vector or lie in the ring's plane).
    start : (3,) the point to turn from (the network's joint), or None.
    weight : fraction of the angle from ``start`` to ``reference`` (1: the reference's direction).
    min_cross : least norm of ``reference``'s part in the ring's plane, relative to its own norm.

    Returns
    -------
    The chosen vertex id, or None when the ring has fewer than 4 vertices or ``reference`` lies
    within ``arccos(min_cross)`` of the ring's axis.
    """
    if len(ring) < 4:
        return None
    p = np.asarray(vertices, float)[ring]
    c = p.mean(axis=0)
    d = p - c
    axis = np.linalg.svd(d, full_matrices=False)[2][-1]

    def in_plane(x):
        x = np.asarray(x, float)
        return x - np.multiply.outer(x @ axis, axis)

    ref = in_plane(reference)
    if np.linalg.norm(ref) <= min_cross * np.linalg.norm(reference):
        return None
    ref /= np.linalg.norm(ref)
    if start is not None and weight < 1.0:
        s = _unit(in_plane(np.asarray(start, float) - c))
        if s is not None:
            angle = np.arccos(np.clip(s @ ref, -1.0, 1.0))
            if angle > 1e-6:
                ref = (np.sin((1 - weight) * angle) * s + np.sin(weight * angle) * ref) / np.sin(angle)
    d = in_plane(d)
    d /= np.linalg.norm(d, axis=1, keepdims=True) + 1e-12
    return int(ring[np.argmax(d @ ref)])


def place_shoulders(vertices: np.ndarray, graph: csr_matrix, points: np.ndarray, vertex_ids: np.ndarray,
                    rims: np.ndarray | None = None, from_tip: float = SHOULDER_FROM_TIP,
                    blend: float = SHOULDER_BLEND, turn: float = SHOULDER_TURN,
                    paths: dict | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Move the shoulders of one option along and around the arm (see the module docstring).

    Parameters
    ----------
    vertices : (n, 3) mesh vertices, meters.
    graph : (n, n) edge-length graph of the mesh (:func:`lmnet.extremes.edge_graph`).
    points : (14, 3) the option's landmarks (the tips already refined), meters.
    vertex_ids : (14,) their vertex indices.
    rims : vertex ids on the mesh's open edges (:func:`data_schema.mesh.open_edges`), or None for a
        closed mesh; an arm whose fingertip lies within :data:`TIP_RIM_REACH` of one is not placed
        along the arm (only around it).
    from_tip : expected fingertip-to-shoulder distance over the fingertip-to-head-top distance.
    blend : weight of the expected distance against the network shoulder's own.
    turn : fraction of the angle around the arm towards the top of the arm's root.
    paths : a dict kept across the options of one mesh (vertex id -> its edge-path distances up to
        :data:`HEAD_REACH`): the options mostly share their refined fingertips, and on a 100k-vertex
        scan these searches are most of the step's cost. None: not kept.

    Returns
    -------
    points : (14, 3), vertex_ids : (14,) with the shoulders moved (the rest unchanged).
    """
    v = np.asarray(vertices, float)
    pts, vids = np.asarray(points, float).copy(), np.asarray(vertex_ids, np.int64).copy()
    frame = body_frame(pts)
    if frame is None:
        return pts, vids
    up = frame[1]
    tips = [int(vids[LANDMARK_INDEX[t]]) for _, t in SHOULDERS]
    joints = [vids[LANDMARK_INDEX[j]] for j, _ in SHOULDERS]
    paths = {} if paths is None else paths
    todo = [t for t in dict.fromkeys(tips) if t not in paths]
    if todo:
        for t, row in zip(todo, dijkstra(graph, directed=False, indices=todo, limit=HEAD_REACH)):
            paths[t] = row
    dist = np.stack([paths[t] for t in tips])
    near = dijkstra(graph, directed=False, indices=joints, limit=AROUND_REACH)
    head = vids[LANDMARK_INDEX["head"]]
    for row, (joint, _) in enumerate(SHOULDERS):
        i = LANDMARK_INDEX[joint]
        own, to_head = dist[row, vids[i]], dist[row, head]
        if not (np.isfinite(own) and np.isfinite(to_head)):
            continue   # the arm is not joined to the shoulder or the head (a hole across it)
        cut = rims is not None and len(rims) > 0 and dist[row, rims].min() < TIP_RIM_REACH
        target = own if cut else blend * from_tip * to_head + (1.0 - blend) * own
        local = np.flatnonzero(np.isfinite(near[row]))
        ring = local[np.abs(dist[row, local] - target) < RING_HALF_WIDTH]
        if len(ring) == 0:
            continue
        best = ring_point(v, ring, up, start=pts[i], weight=turn, min_cross=MIN_CROSS)
        if best is None:   # the body's up along the arm's root: the distance alone
            best = ring[np.argmin(np.linalg.norm(v[ring] - pts[i], axis=1))]
        pts[i], vids[i] = v[best], best
    return pts, vids
