"""How far the scan supports each predicted tip landmark: a per-scan, per-tip confidence in [0, 1].

The pipeline lets the tip landmarks (:data:`bodycorr.partial.TIPS`) pull harder than the others where the
landmark model puts them to a few millimetres (FAUST: hands 2-4 mm). On other scans the same tips can be
2-6 cm off (SCAPE's hands: 22 mm on average), and pulling hard on them pulls the fit off. A tip's
weight is therefore scaled by :func:`tip_confidence`, a check of the prediction against the scan itself:

* a **hand** is the tip of the middle finger, the point of the hand farthest from the elbow over the
  surface. The tip step (:mod:`lmnet.extremes`) finds the extreme *along the forearm*; where the
  geodesic extreme from the elbow lies elsewhere (a bent wrist, a fist, fingers fused in the scan),
  the two definitions disagree and the tip is not sure. The confidence falls linearly from 1 at a gap
  of :data:`HAND_GAP_FULL_M` to 0 at :data:`HAND_GAP_NONE_M`. On 20 FAUST scans the gap is under 5 mm
  on 38 of 40 hands (those resting on the hips included, where the fingertips touch the body); on 10
  SCAPE scans it is 9-34 mm on 17 of 20. (How sharp the extreme is, the spread of the extreme under a
  10-degree tilt of the direction, told SCAPE's hands too but also failed FAUST's on the hips.)
* the **heels and toes** get 0: at full weight they gave no gain on FAUST (intra-subject 2.419 cm
  against 2.408 without) and cost 0.06 cm on SCAPE, so they pull as ordinary landmarks.

The measurements are in benchmarks/RESULTS.md ("Ten seconds a scan", session 8).
"""
from __future__ import annotations

import numpy as np
from scipy.sparse.csgraph import dijkstra

from data_schema.landmarks import LANDMARK_INDEX
from lmnet.extremes import DEFAULT_RADII_M, edge_graph

from .partial import TIPS

#: Gap between the predicted hand and the geodesic extreme from the elbow (meters) up to which the hand
#: is fully trusted, and from which it is not trusted at all (a linear ramp between them).
HAND_GAP_FULL_M = 0.005
HAND_GAP_NONE_M = 0.015
#: The hand's neighbourhood (geodesic radius around the predicted tip, meters): the tip step's own
#: search radius, a little over a hand's length.
HAND_REACH_M = DEFAULT_RADII_M["hand"]
#: How far from the elbow over the surface the search goes (meters): past the fingertip of the longest
#: forearm and hand (elbow to fingertip is 40-50 cm on adults).
ELBOW_REACH_M = 0.8


def hand_gap(vertices: np.ndarray, graph, points: np.ndarray, side: str) -> float:
    """Distance (meters) between the predicted hand of ``side`` (``"r_"`` / ``"l_"``) and the vertex of
    its neighbourhood (:data:`HAND_REACH_M`) farthest from the predicted elbow over the surface.

    Parameters
    ----------
    vertices : (n, 3) the scan's vertices, meters.
    graph : its edge-length graph (:func:`lmnet.extremes.edge_graph`).
    points : (14, 3) one option's predicted landmarks.
    side : ``"r_"`` or ``"l_"``.
    """
    v = np.asarray(vertices, float)
    ids = [int(np.argmin(np.linalg.norm(v - points[LANDMARK_INDEX[side + n]], axis=1))) for n in ("elbow", "hand")]
    from_elbow, from_hand = dijkstra(graph, directed=False, indices=ids, limit=max(ELBOW_REACH_M, HAND_REACH_M))
    near = np.flatnonzero(from_hand <= HAND_REACH_M)
    reach = np.where(np.isfinite(from_elbow[near]), from_elbow[near], -1.0)
    if reach.max() < 0:  # the elbow lies on another piece of the scan: no check possible
        return float("inf")
    return float(np.linalg.norm(v[near[np.argmax(reach)]] - v[ids[1]]))


def tip_confidence(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray, graph=None) -> np.ndarray:
    """(6,) confidence in [0, 1] of each tip of one option (in the order of :data:`bodycorr.partial.TIPS`).

    Parameters
    ----------
    vertices, faces : the scan (meters).
    points : (14, 3) the option's predicted landmarks.
    graph : the scan's edge graph when already built (one scan, several options).
    """
    g = edge_graph(vertices, faces) if graph is None else graph
    out = np.zeros(len(TIPS))
    for k, name in enumerate(TIPS):
        if name.endswith("_hand"):
            gap = hand_gap(vertices, g, np.asarray(points, float), name[:2])
            out[k] = np.clip((HAND_GAP_NONE_M - gap) / (HAND_GAP_NONE_M - HAND_GAP_FULL_M), 0.0, 1.0)
    return out


__all__ = ["hand_gap", "tip_confidence", "HAND_GAP_FULL_M", "HAND_GAP_NONE_M", "HAND_REACH_M", "ELBOW_REACH_M"]
