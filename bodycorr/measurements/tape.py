"""Tape-measure geometry on a triangle mesh: planar cuts, the loop around a point, hull perimeters.

A tape measure laid around a body part spans the hollows between its bulges: its length is the
perimeter of the convex hull of the part's cross-section, not the length of the (wiggly) cut. The
cut of a plane through a whole body holds several loops (the torso and the two arms, two thighs);
the one measured is the loop that encloses the plane's anchor point (a point on the bone of the
part), the innermost if several do.

Free functions over ``(n, 3)`` vertices and ``(m, 3)`` faces, trimesh-style; the cut itself is
``trimesh.intersections.mesh_plane``, the hull ``scipy.spatial.ConvexHull``.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import ConvexHull, QhullError

from data_schema.mesh import mesh_edges

#: Fewest cut segments a loop needs to be measured (a lone grazed triangle is no loop).
MIN_LOOP_SEGMENTS = 6


@dataclass(frozen=True, eq=False)
class Tape:
    """One circumference: the hull's perimeter and polygon, and whether the anchor was inside."""

    length: float            # perimeter of the convex hull of the chosen loop, mesh units
    hull: np.ndarray         # (h, 3) the hull polygon, in order, on the plane
    loop: np.ndarray         # (k, 2, 3) the cut segments of the chosen loop
    encloses_anchor: bool    # the hull contains the anchor point (else the nearest loop was taken)
    loops: int               # how many loops the plane cut
    faces: np.ndarray        # (k,) ids of the faces the chosen loop crosses
    origin: np.ndarray       # (3,) the plane
    normal: np.ndarray       # (3,)


def plane_basis(normal: np.ndarray) -> np.ndarray:
    """(2, 3) orthonormal directions spanning the plane of ``normal``."""
    n = np.asarray(normal, float)
    n = n / np.linalg.norm(n)
    a = np.eye(3)[int(np.argmin(np.abs(n)))]
    u = np.cross(n, a)
    u /= np.linalg.norm(u)
    return np.stack([u, np.cross(n, u)])


def cut_loops(vertices: np.ndarray, faces: np.ndarray, origin: np.ndarray, normal: np.ndarray,
              mesh=None) -> list[np.ndarray]:
    """The connected pieces of a mesh's cut by a plane.

    Parameters
    ----------
    vertices, faces : (n, 3) float, (m, 3) int -- the mesh.
    origin, normal : (3,) a point of the plane and its normal.
    mesh : an existing ``trimesh.Trimesh`` of the same arrays (its face adjacency is cached).

    Returns
    -------
    list of ``(segments (k, 2, 3), face ids (k,))``: the cut segments of each piece (faces cut by
    the plane and connected through shared edges) and the faces they lie in, largest first.
    """
    import trimesh
    from trimesh.intersections import mesh_plane

    if mesh is None:
        mesh = trimesh.Trimesh(np.asarray(vertices, float), np.asarray(faces, np.int64), process=False)
    segments, face_ids = mesh_plane(mesh, plane_normal=normal, plane_origin=origin, return_faces=True)
    if len(segments) == 0:
        return []
    # Pieces: the cut faces joined through the edges they share.
    local = -np.ones(len(mesh.faces), dtype=np.int64)
    local[face_ids] = np.arange(len(face_ids))
    adj = mesh.face_adjacency
    both = (local[adj[:, 0]] >= 0) & (local[adj[:, 1]] >= 0)
    a, b = local[adj[both, 0]], local[adj[both, 1]]
    graph = coo_matrix((np.ones(len(a)), (a, b)), shape=(len(face_ids), len(face_ids)))
    n, labels = connected_components(graph, directed=False)
    pieces = [(segments[labels == k], np.asarray(face_ids)[labels == k]) for k in range(n)]
    return sorted(pieces, key=lambda p: len(p[1]), reverse=True)


def hull_of(points: np.ndarray, origin: np.ndarray, normal: np.ndarray):
    """The 2-D convex hull of points projected onto a plane: (scipy hull, (k, 2) projected points),
    or None when the points do not span an area."""
    basis = plane_basis(normal)
    p2 = (np.asarray(points, float) - origin) @ basis.T
    if len(p2) < 3:
        return None
    try:
        return ConvexHull(p2), p2
    except QhullError:
        return None


def circumference(vertices: np.ndarray, faces: np.ndarray, origin: np.ndarray, normal: np.ndarray,
                  mesh=None) -> Tape | None:
    """A tape measure around the loop of a planar cut that encloses ``origin``.

    Parameters
    ----------
    vertices, faces : the mesh (meters or any unit; the length comes out in the same unit).
    origin : (3,) the anchor, a point of the plane inside the part to measure (e.g. on its bone).
    normal : (3,) the plane's normal.
    mesh : optional ``trimesh.Trimesh`` of the same arrays, reused between calls.

    Returns
    -------
    :class:`Tape`, or None if the plane misses the mesh. Among the cut's loops, the one whose hull
    contains the anchor (the smallest such hull); else the pieces nearest to the anchor that
    together enclose it; else the nearest piece (``encloses_anchor`` False).
    """
    origin = np.asarray(origin, float)
    normal = np.asarray(normal, float) / np.linalg.norm(normal)
    cut = [p for p in cut_loops(vertices, faces, origin, normal, mesh=mesh) if len(p[1]) >= MIN_LOOP_SEGMENTS]
    pieces = [p[0] for p in cut]
    if not pieces:
        return None
    hulls = [hull_of(p.reshape(-1, 3), origin, normal) for p in pieces]
    # 1. the largest single loop around the anchor (the outer surface: a fold of the fit inside it
    # can form a smaller loop around the anchor too);
    found = [(h[0].volume, k) for k, h in enumerate(hulls) if h is not None and _encloses(h[0])]
    if found:
        chosen = [max(found)[1]]
    else:
        # 2. a loop broken into pieces (a cut restricted to some bones leaves gaps): the pieces nearest
        # to the anchor, joined one by one until together they enclose it;
        near = sorted(range(len(pieces)), key=lambda k: float(np.min(np.linalg.norm(
            pieces[k].reshape(-1, 3) - origin, axis=1))))
        chosen = None
        for m in range(2, len(near) + 1):
            h = hull_of(np.concatenate([pieces[k].reshape(-1, 3) for k in near[:m]]), origin, normal)
            if h is not None and _encloses(h[0]):
                chosen = near[:m]
                break
        # 3. else the nearest piece, flagged.
        if chosen is None:
            chosen = [near[0]]
    loop = np.concatenate([pieces[k] for k in chosen])
    loop_faces = np.concatenate([cut[k][1] for k in chosen])
    hull, p2 = hull_of(loop.reshape(-1, 3), origin, normal) or (None, None)
    if hull is None:
        return None
    ring = p2[hull.vertices]                       # counter-clockwise for 2-D hulls
    hull3 = origin + ring @ plane_basis(normal)
    # In 2-D, scipy's ``area`` is the hull's perimeter (and ``volume`` its area).
    return Tape(length=float(hull.area), hull=hull3, loop=loop, encloses_anchor=_encloses(hull), loops=len(pieces),
                faces=loop_faces, origin=origin, normal=normal)


def _encloses(hull) -> bool:
    """Whether a 2-D hull of points relative to the anchor contains the anchor (the origin)."""
    return bool(np.all(hull.equations[:, 2] <= 1e-12))


def crossing_points(vertices: np.ndarray, faces: np.ndarray, origin: np.ndarray, normal: np.ndarray):
    """Where a plane crosses the edges of some faces, as edge interpolations.

    Returns ``(a, b, t)``: the crossing points are ``(1 - t) v[a] + t v[b]`` (one per crossed edge),
    so the same material points can be found on any mesh of the same topology.
    """
    v = np.asarray(vertices, float)
    d = (v - origin) @ normal
    edges = mesh_edges(faces)
    da, db = d[edges[:, 0]], d[edges[:, 1]]
    cross = (da * db < 0) | ((da == 0) != (db == 0))
    a, b = edges[cross, 0], edges[cross, 1]
    denom = d[a] - d[b]
    t = np.where(denom == 0, 0.0, d[a] / np.where(denom == 0, 1.0, denom))
    return a, b, np.clip(t, 0.0, 1.0)


def carried_circumference(tape_: Tape, rest_vertices: np.ndarray, faces: np.ndarray, vertices: np.ndarray):
    """The same loop's tape on another pose of the mesh (same topology): the material points where the
    rest plane crosses the loop's edges, found on ``vertices``, their best-fit plane (least squares),
    the convex-hull perimeter there. Returns ``(length, hull (h, 3))``, or None if degenerate."""
    a, b, t = crossing_points(rest_vertices, np.asarray(faces)[tape_.faces], tape_.origin, tape_.normal)
    p = np.asarray(vertices, float)
    pts = (1 - t)[:, None] * p[a] + t[:, None] * p[b]
    if len(pts) < 3:
        return None
    c = pts.mean(axis=0)
    normal = np.linalg.svd(pts - c, full_matrices=False)[2][2]
    h = hull_of(pts, c, normal)
    if h is None:
        return None
    hull, p2 = h
    return float(hull.area), c + p2[hull.vertices] @ plane_basis(normal)


def path_length(points: np.ndarray) -> float:
    """Length of the polyline through ``points`` (k, 3): a tape pulled taut from point to point."""
    p = np.asarray(points, float)
    return float(np.sum(np.linalg.norm(np.diff(p, axis=0), axis=1))) if len(p) > 1 else 0.0


__all__ = ["Tape", "carried_circumference", "circumference", "crossing_points", "cut_loops", "hull_of", "path_length",
           "plane_basis"]
