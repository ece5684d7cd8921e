"""Joint landmarks placed from the limbs' own geometry: elbows and knees along the limb, the crotch
where the legs meet.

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
(``KNEE_FROM_HEEL``, 4%).

:func:`place_along` therefore keeps the network's choice around the limb and corrects it along
the limb: the joint moves to the vertex nearest (in space) to the network's joint among those
whose geodesic distance from the tip is the average of the network joint's own distance and the
expected one (the average of two estimates with similar errors; the expected distance alone was
worse on SCAPE, ``benchmarks/RESULTS.md``).
Geodesic distances are Dijkstra distances along the mesh's edges (scipy), as for the constants.

:func:`place_crotch` puts the crotch at the front end of the saddle between the legs, the point
first reached from both heels (see the function).
"""
from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from data_schema.landmarks import LANDMARK_INDEX

from .geodesics import vertex_areas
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
#: (elbow, hand) landmark names per side.
ARMS = (("r_elbow", "r_hand"), ("l_elbow", "l_hand"))
#: (knee, heel) landmark names per side.
LEGS = (("r_knee", "r_heel"), ("l_knee", "l_heel"))


def surface_scale(vertices: np.ndarray, faces: np.ndarray) -> float:
    """sqrt(surface area) of a mesh, meters; ``vertices`` (n, 3), ``faces`` (m, 3)."""
    return float(np.sqrt(vertex_areas(np.asarray(vertices, float), np.asarray(faces, np.int64)).sum()))


def place_along(vertices: np.ndarray, graph: csr_matrix, scale: float, points: np.ndarray,
                vertex_ids: np.ndarray, limbs, from_tip: float, blend: float
                ) -> tuple[np.ndarray, np.ndarray]:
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
        target = blend * from_tip * scale + (1.0 - blend) * own
        ring = np.flatnonzero(np.abs(dist[row] - target) < RING_HALF_WIDTH)
        if len(ring) == 0:
            continue
        best = ring[np.argmin(np.linalg.norm(v[ring] - pts[i], axis=1))]
        pts[i], vids[i] = v[best], best
    return pts, vids


def place_elbows(vertices: np.ndarray, graph: csr_matrix, scale: float, points: np.ndarray,
                 vertex_ids: np.ndarray, from_tip: float = ELBOW_FROM_TIP, blend: float = ELBOW_BLEND
                 ) -> tuple[np.ndarray, np.ndarray]:
    """The elbows moved along the arm from the fingertip (:func:`place_along` with :data:`ARMS`)."""
    return place_along(vertices, graph, scale, points, vertex_ids, ARMS, from_tip, blend)


def place_knees(vertices: np.ndarray, graph: csr_matrix, scale: float, points: np.ndarray,
                vertex_ids: np.ndarray, from_heel: float = KNEE_FROM_HEEL, blend: float = KNEE_BLEND
                ) -> tuple[np.ndarray, np.ndarray]:
    """The knees moved along the leg from the back of the heel (:func:`place_along` with :data:`LEGS`)."""
    return place_along(vertices, graph, scale, points, vertex_ids, LEGS, from_heel, blend)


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
