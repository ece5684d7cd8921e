"""A triangle surface from a point cloud of a body (screened Poisson, trimmed).

Body scanners and depth cameras deliver points, the fitting needs a surface. pymeshlab does every
geometric step: normals estimated from the ``NORMAL_NEIGHBOURS`` nearest points and oriented
consistently (when the file has none), screened Poisson reconstruction, and its output trimmed where
Poisson closes the surface far from any input point (open soles, the top of the head, missing parts):
faces with a corner farther than ``TRIM_SPACINGS`` times the points' median spacing from the nearest
input point are dropped (in a cloud sampled unevenly, times the spacing of the points around it, so that
its sparse parts stay). Where body parts touch (a foot against a knee, hands together) Poisson joins
their points into one surface, which changes the body's geodesics and pulls the fit across the gap;
:func:`separate_contacts` cuts the surface there and closes each side on its own. The loader
(:mod:`data_schema.scan`) then validates the result like any mesh.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

#: Neighbours for the normal estimate (pymeshlab's default; 16-24 oriented no better on FAUST).
NORMAL_NEIGHBOURS = 10
#: Octree depth of the Poisson solve: a 1.8 m body in 2^8 cells is ~7 mm resolution (~17k vertices on
#: FAUST; depth 9 doubles the time for detail finer than the fit uses).
POISSON_DEPTH = 8
#: One thread: the machines this runs on share their cores between scans.
POISSON_THREADS = 1
#: Reconstructed corners farther than this many median point spacings from every input point are
#: invented surface (Poisson closes all holes); on FAUST's 10k points the true surface stays within 2.
TRIM_SPACINGS = 3.0
#: ... the spacing of the points around: the mean over this many neighbours of their own nearest distance,
LOCAL_NEIGHBOURS = 8
#: ... when the cloud is uneven: this percentile of it over this many median spacings (FAUST's 10k points, with
#: noise and drops or not: 1.26-1.34; TOSCA's artist meshes 2.3-4.5, their faces and hands dense); an even cloud
#: is trimmed at its median spacing.
UNEVEN_PERCENTILE = 90
UNEVEN_SPACING = 2.0
#: The points must lie on the surface made of them: 90% within this share of the cloud's largest extent
#: (FAUST's 10k points: 0.1%, with 1 mm noise 0.13%; points filling a volume at random: 3-10%).
MAX_OFF_SURFACE = 0.01
#: ... that is, this percentile of the points' distances to the surface (the rest may be outliers).
ON_SURFACE_PERCENTILE = 90
#: Thinnest over largest principal spread of the points below which they are flat (a body: > 0.09,
#: bodycorr.human's bound for meshes).
MIN_THICKNESS = 0.01
#: Fewer points than this cannot describe a body.
MIN_POINTS = 100
#: Contacts are measured in Poisson cells (the largest extent over 2^``POISSON_DEPTH``: 7 mm on a 1.8 m
#: body), the resolution at which the surface can tell two parts apart (FAUST's 10k points are 1.6
#: cells apart).
#: An input point farther than this many cells from the Poisson surface lies inside it: where two body
#: parts touch, Poisson closes one surface around both and the points of the touching sides end up
#: within it (FAUST's 10k points: half of them within 0.1 cells, 99% within 0.8).
CONTACT_OFF_CELLS = 0.65
#: Such points within this many cells of each other form one contact ...
CONTACT_LINK_CELLS = 3.3
#: ... which counts when it spans at least this many cells: a foot against a knee, an arm against the
#: body, hands together (FAUST: 55-170 mm), not the ears and fingertips Poisson smooths over (15-47 mm).
#: Fingers held together count too (70-90 mm, FAUST pose 9), and cutting them costs their tips' landmarks
#: up to 10 cm: the price of the foot and knee cut apart (benchmarks/RESULTS.md, "touching parts").
CONTACT_MIN_EXTENT_CELLS = 7.0
#: Reconstructed vertices within this many cells of a contact's points are cut away, the first radius
#: that leaves the body in one piece: the wider cuts the crease that joins the two parts around the
#: contact (half of it left the foot joined to the knee on FAUST pose 7), the narrower ones keep a thin
#: part from being cut off with the contact; a contact that every radius cuts a part off is left joined.
CONTACT_CUT_CELLS = (3.3, 2.0, 1.3)
#: A cut leaves the body in one piece when no more than this share of its faces come apart from it.
MAX_DETACHED_SHARE = 0.002
#: Largest hole (in border edges) closed after the cut: any the cut makes (Poisson's surface is closed).
MAX_CLOSED_HOLE_EDGES = 100_000
#: Parts joined beyond such a cut (FAUST pose 6: fingers interlaced, palms pressed together, the wrists
#: joined too) can only be cut off whole. Their points are found more loosely than a contact's: over
#: ``JOINED_OFF_CELLS`` from the surface, linked within each of ``JOINED_LINK_CELLS`` (FAUST pose 6: at 6
#: cells the two hands' points form the largest group in all five bodies, where the contacts' rule found
#: none on two of them; with 1 mm noise the widest link joins them to an arm against the body, which the
#: narrower one keeps apart), the ``JOINED_GROUPS`` largest groups of each link kept for
#: ``bodycorr.joined`` to try, taking turns (on FAUST every body a cut made readable was made so by the
#: largest group of one link or the other; each group tried costs up to 3 landmark predictions).
JOINED_OFF_CELLS = 0.5
JOINED_LINK_CELLS = (6.0, 3.3)
JOINED_GROUPS = 1


@dataclass(frozen=True)
class Reconstruction:
    """A surface reconstructed from points.

    Attributes
    ----------
    vertices : float64 (n, 3), the points' units.
    faces : int64 (m, 3).
    nearest_point : int64 (n,), index of the input point nearest each vertex.
    notes : what was done, one sentence each (for the scan's repair list).
    joined : the :func:`joined_groups` of the input points, their coordinates ((c, 3) each, the points'
        units), largest first: where body parts may be joined beyond what :func:`separate_contacts` cut.
    cell : the reconstruction's resolution (Poisson cell size), in the points' units.
    """

    vertices: np.ndarray
    faces: np.ndarray
    nearest_point: np.ndarray
    notes: tuple[str, ...]
    joined: tuple[np.ndarray, ...] = ()
    cell: float = 0.0


def reconstruct_surface(points: np.ndarray, normals: np.ndarray | None = None) -> Reconstruction:
    """Screened Poisson surface of a point cloud, trimmed where it is far from the points.

    Parameters
    ----------
    points : (k, 3) float, any units.
    normals : (k, 3) float or None; used when given and non-zero for every point, else estimated
        from the nearest points and oriented consistently.

    Returns
    -------
    Reconstruction

    Raises
    ------
    ValueError when there are too few finite points or nothing is left after trimming.
    """
    import pymeshlab
    from scipy.spatial import cKDTree

    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"points have shape {p.shape}, expected (k, 3)")
    finite = np.all(np.isfinite(p), axis=1)
    n_in = len(p)
    notes = []
    if not finite.all():
        notes.append(f"{int((~finite).sum())} points with NaN or infinite coordinates were ignored")
    keep = np.flatnonzero(finite)
    p = p[keep]
    if len(p) < MIN_POINTS:
        raise ValueError(f"{len(p)} finite points are too few to reconstruct a body (at least {MIN_POINTS})")
    # pymeshlab's normal estimation crashes on coincident points and Poisson has nothing to close on a
    # plane or a line: refuse point sets without spread in three directions first.
    _, first = np.unique(p, axis=0, return_index=True)
    first = np.sort(first)
    unique = p[first]
    if len(unique) < MIN_POINTS:
        raise ValueError(f"{len(unique)} distinct points are too few to reconstruct a body (at least {MIN_POINTS})")
    spread = np.linalg.svd(unique - unique.mean(axis=0), compute_uv=False)
    if not np.all(np.isfinite(spread)) or spread[2] <= MIN_THICKNESS * spread[0]:
        raise ValueError("the points lie on a plane or a line, not around a body")
    given = None
    if normals is not None:
        nrm = np.asarray(normals, dtype=np.float64)
        if nrm.shape == (n_in, 3):
            nrm = nrm[keep][first]
            length = np.linalg.norm(nrm, axis=1)
            if np.all(np.isfinite(length)) and np.all(length > 1e-12):
                given = nrm / length[:, None]
    try:
        ms = pymeshlab.MeshSet()
        if given is not None:
            ms.add_mesh(pymeshlab.Mesh(vertex_matrix=unique, v_normals_matrix=given))
            notes.append(f"a surface was reconstructed from {len(unique)} points with the file's normals "
                         f"(screened Poisson, depth {POISSON_DEPTH})")
        else:
            ms.add_mesh(pymeshlab.Mesh(vertex_matrix=unique))
            ms.compute_normal_for_point_clouds(k=NORMAL_NEIGHBOURS)
            notes.append(f"a surface was reconstructed from {len(unique)} points: normals estimated from "
                         f"{NORMAL_NEIGHBOURS} neighbours and oriented, screened Poisson (depth {POISSON_DEPTH})")
        ms.generate_surface_reconstruction_screened_poisson(depth=POISSON_DEPTH, preclean=True,
                                                            threads=POISSON_THREADS)
        # Distance of each input point to the reconstruction (stored as the points' quality).
        ms.compute_scalar_by_distance_from_another_mesh_per_vertex(measuremesh=0, refmesh=1, signeddist=False)
        off = float(np.percentile(ms.mesh(0).vertex_scalar_array(), ON_SURFACE_PERCENTILE))
        extent = float(np.ptp(unique, axis=0).max())
        if off > MAX_OFF_SURFACE * extent:
            raise ValueError(f"the points do not sample one surface ({100 - ON_SURFACE_PERCENTILE}% of them are over "
                             f"{100 * off / extent:.1f}% of the extent from the surface made of them, at most "
                             f"{100 * MAX_OFF_SURFACE:g}%)")
    except pymeshlab.PyMeshLabException as e:  # e.g. points all on one line: nothing to orient or solve
        raise ValueError(f"pymeshlab could not reconstruct it ({e})") from None
    unique_tree = cKDTree(unique)
    neighbour = unique_tree.query(unique, k=LOCAL_NEIGHBOURS + 1)
    own = neighbour[0][:, 1]
    spacing = float(np.median(own))
    # each point's spacing among its neighbours: a cloud sampled unevenly (an artist's mesh, a depth
    # camera's falling density) is trimmed at its own sparse parts' spacing, never tighter than the median;
    # an even one at the median (looser where 20% of its points are missing, a hand's Poisson bulge stayed
    # joined to the hip: FAUST tr_reg_004 with noise, 2.0 -> 48.7 cm)
    local = np.maximum(spacing, own[neighbour[1]].mean(axis=1))
    uneven = np.percentile(local, UNEVEN_PERCENTILE) > UNEVEN_SPACING * spacing
    mesh = ms.mesh(1)
    v = np.asarray(mesh.vertex_matrix(), dtype=np.float64)
    f = np.asarray(mesh.face_matrix(), dtype=np.int64)
    cell = extent / 2 ** POISSON_DEPTH
    distances = ms.mesh(0).vertex_scalar_array()
    joined = tuple(unique[g] for g in joined_groups(unique, distances, cell))
    v, f, contact_note = separate_contacts(v, f, unique, distances, cell)
    if contact_note:
        notes.append(contact_note)
    tree = cKDTree(p)
    dist, nearest = tree.query(v)
    limit = TRIM_SPACINGS * spacing
    far = dist > (TRIM_SPACINGS * local[unique_tree.query(v)[1]] if uneven else limit)
    if len(f):
        kept = ~np.any(far[f], axis=1)
        n_cut = int((~kept).sum())
        f = f[kept]
        if n_cut:
            notes.append(f"{n_cut} of {len(kept)} reconstructed faces farther than {TRIM_SPACINGS:g} point "
                         f"spacings (the points' around them, at least {limit:.3g} file units) from every point "
                         "were trimmed")
    if len(f) == 0:
        raise ValueError("no surface was left near the points after reconstruction")
    return Reconstruction(vertices=v, faces=f, nearest_point=keep[nearest].astype(np.int64), notes=tuple(notes),
                          joined=joined, cell=cell)


def _groups(points: np.ndarray, inside: np.ndarray, link: float) -> tuple[np.ndarray, np.ndarray]:
    """The ``points[inside]`` linked within ``link`` of each other: ``(label per inside point, count)``."""
    import scipy.sparse as sp
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    q = points[inside]
    pairs = cKDTree(q).query_pairs(link, output_type="ndarray")
    graph = sp.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(q), len(q)))
    _, label = connected_components(graph, directed=False)
    return label, np.bincount(label)


def joined_groups(points: np.ndarray, distances: np.ndarray, cell: float) -> list[np.ndarray]:
    """The largest groups of points inside the surface reconstructed from them, found loosely
    (``JOINED_OFF_CELLS``, ``JOINED_LINK_CELLS``): where parts may be joined beyond a contact's cut.

    Parameters and returns as :func:`contact_points`: index arrays into ``points``, the largest group of
    each link first, then the second ones..., at most ``JOINED_GROUPS`` per link, none twice.
    """
    inside = np.flatnonzero(np.asarray(distances) > JOINED_OFF_CELLS * cell)
    if len(inside) < 2:
        return []
    by_link = []
    for link in JOINED_LINK_CELLS:
        label, count = _groups(points, inside, link * cell)
        by_link.append([inside[label == k] for k in np.argsort(-count, kind="stable")[:JOINED_GROUPS]])
    out: list[np.ndarray] = []
    for rank in range(JOINED_GROUPS):
        for groups in by_link:
            if rank < len(groups) and not any(np.array_equal(groups[rank], g) for g in out):
                out.append(groups[rank].astype(np.int64))
    return out


def contact_points(points: np.ndarray, distances: np.ndarray, cell: float) -> list[np.ndarray]:
    """The points that lie inside the surface reconstructed from them where parts touch, by contact.

    Parameters
    ----------
    points : (k, 3) float.
    distances : (k,) float, each point's distance to the reconstructed surface.
    cell : the reconstruction's resolution (Poisson cell size), in the points' units.

    Returns
    -------
    list of (c,) int64 indices into ``points``, one array per contact, the widest first: the points
    over ``CONTACT_OFF_CELLS`` from the surface, in groups (linked within ``CONTACT_LINK_CELLS``)
    spanning at least ``CONTACT_MIN_EXTENT_CELLS``.
    """
    inside = np.flatnonzero(np.asarray(distances) > CONTACT_OFF_CELLS * cell)
    if len(inside) < 2:
        return []
    q = points[inside]
    label, count = _groups(points, inside, CONTACT_LINK_CELLS * cell)
    n = len(count)
    lo = np.full((n, 3), np.inf)
    hi = np.full((n, 3), -np.inf)
    np.minimum.at(lo, label, q)
    np.maximum.at(hi, label, q)
    extent = np.max(hi - lo, axis=1)
    wide = [k for k in np.argsort(-extent, kind="stable") if extent[k] >= CONTACT_MIN_EXTENT_CELLS * cell]
    return [inside[label == k].astype(np.int64) for k in wide]


def _closed(vertices: np.ndarray, faces: np.ndarray):
    """``faces`` of ``vertices`` with every hole closed by pymeshlab: (vertices, faces), or None."""
    import pymeshlab

    try:
        ms = pymeshlab.MeshSet()
        ms.add_mesh(pymeshlab.Mesh(vertex_matrix=vertices, face_matrix=faces))
        ms.meshing_remove_unreferenced_vertices()
        # the cut can leave vertices where two border loops touch, which hole filling cannot follow
        ms.meshing_repair_non_manifold_vertices()
        # refined: the closing surface gets vertices at the mesh's spacing, for the fit to follow
        ms.meshing_close_holes(maxholesize=MAX_CLOSED_HOLE_EDGES, refinehole=True)
    except pymeshlab.PyMeshLabException:
        return None
    out = ms.current_mesh()
    return np.asarray(out.vertex_matrix(), dtype=np.float64), np.asarray(out.face_matrix(), dtype=np.int64)


def _largest_piece(faces: np.ndarray, n_vertices: int) -> int:
    """Faces in the largest connected piece of ``faces``."""
    from .mesh import mesh_components

    if len(faces) == 0:
        return 0
    _, label = mesh_components(faces, n_vertices)
    return int(np.bincount(label[faces[:, 0]]).max())


def separate_contacts(vertices: np.ndarray, faces: np.ndarray, points: np.ndarray, distances: np.ndarray,
                      cell: float) -> tuple[np.ndarray, np.ndarray, str]:
    """Cut a closed reconstruction apart where body parts touch and close each side on its own.

    Touching parts' points lie inside the surface Poisson closes around both (:func:`contact_points`);
    around each contact the faces within ``CONTACT_CUT_CELLS`` of them, the crease that joins the parts
    among them, are removed (the widest radius that cuts no part off the body) and every hole this
    leaves is closed by pymeshlab, so that parts the cut separated become closed surfaces of their own
    again (a cut that did not separate them is closed as it was).

    Parameters
    ----------
    vertices : (n, 3) float, faces : (m, 3) int: the closed reconstruction.
    points : (k, 3) float: the input points; distances : (k,) their distances to the reconstruction.
    cell : the reconstruction's resolution (Poisson cell size), in the points' units.

    Returns
    -------
    (vertices, faces, note): the separated surface and one sentence for the repair list, or the input
    and "" when no contact was cut or pymeshlab could not close the holes.
    """
    from scipy.spatial import cKDTree

    cut = np.zeros(len(faces), bool)
    n_cut = 0
    body = _largest_piece(faces, len(vertices))  # Poisson leaves small bubbles apart from the body
    for contact in contact_points(points, distances, cell):
        distance = cKDTree(points[contact]).query(vertices, distance_upper_bound=max(CONTACT_CUT_CELLS) * cell)[0]
        for radius in CONTACT_CUT_CELLS:
            trial = cut | np.any((distance < radius * cell)[faces], axis=1)
            # in one piece: the body loses the faces cut and no more than a sliver with them
            if _largest_piece(faces[~trial], len(vertices)) >= (1.0 - MAX_DETACHED_SHARE) * (body - trial.sum()):
                cut, n_cut = trial, n_cut + 1
                break
    closed = _closed(vertices, faces[~cut]) if n_cut else None
    if closed is None:
        return vertices, faces, ""
    note = (f"the surface was cut apart where body parts touch ({n_cut} contacts, whose points lay inside it): "
            f"{int(cut.sum())} faces were removed and the holes closed, so that the touching parts are "
            "surfaces of their own")
    return closed[0], closed[1], note


__all__ = ["Reconstruction", "reconstruct_surface", "separate_contacts", "contact_points", "joined_groups",
           "TRIM_SPACINGS",
           "POISSON_DEPTH"]
