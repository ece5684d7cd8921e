"""Elbows placed along the arm from the fingertip's geodesic distance.

Once the middle-finger tip is found almost exactly (:mod:`lmnet.extremes`), it is a reference
point on the arm: the lateral elbow lies at a nearly fixed geodesic distance from it, the length
of the forearm and the hand, which scales with the body (its size: the square root of the
surface area). On a training-like synthetic population (``bodycorr synth --n 20 --seed 1``)
that distance is ``ELBOW_FROM_TIP`` = 0.337 x sqrt(area) (both arms of 20 bodies) with a coefficient of variation of
3%, i.e. about 13 mm; the Markov network's elbow is off along the arm by 32 mm on average on
FAUST, while its position around the arm (its front/back/side) is no worse than anything the
geometry alone gives (a lateral-extreme rule across the limb, as the template's landmark rule,
was tried and left the elbows as they were on held-out synthetic bodies).

:func:`place_elbows` therefore keeps the network's choice around the arm and corrects it along
the arm: the elbow moves to the vertex nearest (in space) to the network's elbow among those whose
geodesic distance from the fingertip is the average of the network elbow's own distance and the
expected one (the average of two estimates with similar errors; using the expected distance
alone was worse on SCAPE: elbows 104 / 82 mm instead of 80 / 65 automatic, 94 / 81 before).
Geodesic distances are Dijkstra distances along the mesh's edges (scipy), as for the constant.
"""
from __future__ import annotations

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from data_schema.landmarks import LANDMARK_INDEX

from .geodesics import vertex_areas

#: Expected edge-path (Dijkstra) distance from the middle-finger tip to the lateral elbow, as a
#: fraction of sqrt(surface area); measured on 20 training-like synthetic bodies (seed 1, the
#: generator of the default model's population, not the held-out bodies the choice was made on).
ELBOW_FROM_TIP = 0.337
#: Weight of the expected distance against the network elbow's own (0: keep the network's).
ELBOW_BLEND = 0.5
#: Half-width (m) of the band of vertices at the target distance; about half an edge of a
#: 10k-vertex body, so the band is a closed ring of vertices around the arm.
RING_HALF_WIDTH = 0.005
#: Farthest the search from the fingertip goes (m): beyond any adult's fingertip-to-elbow length.
MAX_REACH = 0.8
#: (elbow, hand) landmark names per side.
ARMS = (("r_elbow", "r_hand"), ("l_elbow", "l_hand"))


def surface_scale(vertices: np.ndarray, faces: np.ndarray) -> float:
    """sqrt(surface area) of a mesh, meters; ``vertices`` (n, 3), ``faces`` (m, 3)."""
    return float(np.sqrt(vertex_areas(np.asarray(vertices, float), np.asarray(faces, np.int64)).sum()))


def place_elbows(vertices: np.ndarray, graph: csr_matrix, scale: float, points: np.ndarray,
                 vertex_ids: np.ndarray, from_tip: float = ELBOW_FROM_TIP, blend: float = ELBOW_BLEND
                 ) -> tuple[np.ndarray, np.ndarray]:
    """Move the elbows of one option along the arm (see the module docstring).

    Parameters
    ----------
    vertices : (n, 3) mesh vertices, meters.
    graph : (n, n) edge-length graph of the mesh (:func:`lmnet.extremes.edge_graph`).
    scale : sqrt(surface area) of the mesh, meters (:func:`surface_scale`).
    points : (14, 3) the option's landmarks (hands already at the fingertips), meters.
    vertex_ids : (14,) their vertex indices.
    from_tip, blend : :data:`ELBOW_FROM_TIP`, :data:`ELBOW_BLEND`.

    Returns
    -------
    points : (14, 3), vertex_ids : (14,) with the elbows moved (the rest unchanged).
    """
    v = np.asarray(vertices, float)
    pts, vids = np.asarray(points, float).copy(), np.asarray(vertex_ids, np.int64).copy()
    hands = [vids[LANDMARK_INDEX[h]] for _, h in ARMS]
    dist = dijkstra(graph, directed=False, indices=hands, limit=MAX_REACH)
    for row, (elbow, _) in enumerate(ARMS):
        i = LANDMARK_INDEX[elbow]
        own = dist[row, vids[i]]
        if not np.isfinite(own):
            continue   # the elbow is not on the hand's component: nothing to measure along
        target = blend * from_tip * scale + (1.0 - blend) * own
        ring = np.flatnonzero(np.abs(dist[row] - target) < RING_HALF_WIDTH)
        if len(ring) == 0:
            continue
        best = ring[np.argmin(np.linalg.norm(v[ring] - pts[i], axis=1))]
        pts[i], vids[i] = v[best], best
    return pts, vids
