"""Tip landmarks moved to the surface extreme their definition names.

Four of the 14 landmarks are defined as extremes of the surface in a direction the body itself
gives: the head is the *top* of the head, the hand the *tip* of the middle finger, the toe the
*tip* of the second toe, the heel the *back* of the heel. The Markov network places them within a
few centimetres (its descriptors and canonical-form offsets are smooth there, so the MAP lands on
the right body part but anywhere on it); the extreme itself can then be found almost exactly.

:func:`refine_extremes` takes one labelled option (14 points on the mesh) and, for each such
landmark, collects the mesh vertices within a geodesic radius of the predicted point (Dijkstra on
the mesh's edge graph, cut off at the radius, so the neighbourhood never jumps to a nearby body
part that merely comes close in space, e.g. a hand resting on the thigh) and moves the landmark to
the vertex furthest along the landmark's direction, taken from the option's own landmarks:

* head: along the neck's axis (the shoulders' midpoint -> head), the head's own "up" even when the
  trunk bends (the body's crotch -> head axis then leaves the top of the head);
* hand: along the forearm (elbow -> hand);
* toe: along the foot (heel -> toe);
* heel: backwards along the foot (toe -> heel), made perpendicular to the shank (knee -> heel)
  and tilted ``HEEL_TILT_DEG`` towards the sole. Plain toe -> heel points up the Achilles tendon
  whenever the heel landmark sits higher than the toe tip (always), and with a pointed foot up the
  calf; perpendicular to the shank it still climbs the tendon's flat back; tilted down it finds
  the back of the heel (the comparison on held-out synthetic bodies is in ``benchmarks/RESULTS.md``).

The directions are taken from the option before any landmark is moved, so the result does not
depend on the order the landmarks are refined in. Pure geometry, no learnt parameter: the radii
are the body-part sizes that bound how far the network's prediction can be from the tip while
still being on the right part (chosen on held-out synthetic bodies and SCAPE, see
``benchmarks/RESULTS.md``).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import dijkstra

from data_schema.landmarks import LANDMARK_INDEX
from data_schema.mesh import mesh_edges

#: Geodesic search radius (m) around each predicted tip landmark. Hand: a little over a hand's
#: length (wrist to fingertip is 17-20 cm on adults), so a prediction on the wrist or the back of
#: the hand still reaches the fingertip; the neighbourhood can only grow up the
#: forearm, which lies behind the tip along the forearm's direction. Toe and heel: a little under
#: half a foot's length (the foot is 22-28 cm), so the toe's neighbourhood does not reach the heel
#: and vice versa. Head: 5 cm, the network's head
#: is already on the upper head, and a small neighbourhood keeps the extreme from sliding down the
#: dome when the direction is a little off. (The radii were chosen on held-out synthetic bodies and
#: SCAPE, ``benchmarks/RESULTS.md``.)
DEFAULT_RADII_M = {"head": 0.05, "hand": 0.20, "toe": 0.10, "heel": 0.08}

#: Downward tilt (degrees, towards the sole) of the heel's search direction; see the module docstring.
HEEL_TILT_DEG = 15.0

#: The landmarks refined, in order (their kinds are the keys of :data:`DEFAULT_RADII_M`).
EXTREME_LANDMARKS = ("head", "r_hand", "l_hand", "r_toe", "l_toe", "r_heel", "l_heel")


@dataclass(frozen=True)
class ExtremeParams:
    """Which tips to refine and how far to search (see :data:`DEFAULT_RADII_M`).

    Attributes
    ----------
    radii : landmark kind (``head``, ``hand``, ``toe``, ``heel``) -> geodesic radius in meters;
        a kind left out (or with radius 0) is not refined.
    """

    radii: dict = field(default_factory=lambda: dict(DEFAULT_RADII_M))


def _kind(name: str) -> str:
    return name.split("_", 1)[1] if name.startswith(("r_", "l_")) else name


def _unit(x: np.ndarray) -> np.ndarray | None:
    n = np.linalg.norm(x)
    return x / n if n > 0 else None


def extreme_direction(name: str, points: np.ndarray) -> np.ndarray | None:
    """(3,) unit direction along which landmark ``name`` is the surface extreme, from an option's
    (14, 3) labelled landmarks (see the module docstring); None if the landmarks are degenerate."""
    p = np.asarray(points, float)

    def at(n):
        return p[LANDMARK_INDEX[n]]

    kind = _kind(name)
    side = name[:2] if kind != "head" else ""
    if kind == "head":
        return _unit(at("head") - 0.5 * (at("r_shoulder") + at("l_shoulder")))
    if kind == "hand":
        return _unit(at(side + "hand") - at(side + "elbow"))
    if kind == "toe":
        return _unit(at(side + "toe") - at(side + "heel"))
    if kind == "heel":
        shank = _unit(at(side + "knee") - at(side + "heel"))
        back = at(side + "heel") - at(side + "toe")
        if shank is None:
            return _unit(back)
        flat = _unit(back - shank * (back @ shank))
        if flat is None:
            return None
        t = np.radians(HEEL_TILT_DEG)
        return flat * np.cos(t) - shank * np.sin(t)
    raise ValueError(f"{name!r} is not a tip landmark")


def edge_graph(vertices: np.ndarray, faces: np.ndarray) -> csr_matrix:
    """Sparse (n, n) symmetric matrix of the mesh's edge lengths (meters), for :func:`dijkstra`.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    """
    v = np.asarray(vertices, float)
    e = mesh_edges(faces)
    n = len(v)
    w = np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1)
    # zero-length edges (duplicate vertices) would be read as "no edge" by csgraph: keep them tiny
    w = np.maximum(w, 1e-12)
    g = coo_matrix((np.r_[w, w], (np.r_[e[:, 0], e[:, 1]], np.r_[e[:, 1], e[:, 0]])), shape=(n, n))
    return g.tocsr()


def refine_extremes(vertices: np.ndarray, graph: csr_matrix, points: np.ndarray, vertex_ids: np.ndarray,
                    params: ExtremeParams = ExtremeParams()) -> tuple[np.ndarray, np.ndarray]:
    """Move the tip landmarks of one option to the surface extremes (see the module docstring).

    Parameters
    ----------
    vertices : (n, 3) mesh vertices, meters.
    graph : (n, n) edge-length graph of the same mesh (:func:`edge_graph`).
    points : (14, 3) the option's landmarks, meters (vertices of the mesh).
    vertex_ids : (14,) their vertex indices.
    params : radii per landmark kind.

    Returns
    -------
    points : (14, 3) refined landmarks (the others unchanged).
    vertex_ids : (14,) their vertex indices.
    """
    v = np.asarray(vertices, float)
    p0 = np.asarray(points, float)
    pts, vids = p0.copy(), np.asarray(vertex_ids, np.int64).copy()
    todo = [(name, params.radii.get(_kind(name), 0.0)) for name in EXTREME_LANDMARKS]
    todo = [(name, r) for name, r in todo if r > 0]
    if not todo:
        return pts, vids
    sources = np.array([vids[LANDMARK_INDEX[name]] for name, _ in todo])
    # one multi-source call; the limit is the largest radius, each row is cut at its own below
    dist = dijkstra(graph, directed=False, indices=sources, limit=max(r for _, r in todo))
    for row, (name, radius) in enumerate(todo):
        d = extreme_direction(name, p0)
        near = np.flatnonzero(dist[row] <= radius)
        if d is None or len(near) == 0:
            continue
        best = near[np.argmax(v[near] @ d)]
        i = LANDMARK_INDEX[name]
        pts[i], vids[i] = v[best], best
    return pts, vids
