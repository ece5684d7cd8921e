"""Is this scan a person? The check shared by ``landmarks``, ``fit``, ``correspond`` and ``batch``.

A few cheap geometric tests, each aimed at one kind of shape that cannot be a human body, each
with a threshold set with a wide margin from what every real body measures (all FAUST registrations
and remeshed bodies, SCAPE, TOSCA and 50 ``bodycorr synth`` bodies; figures in
``benchmarks/RESULTS.md``):

* **too few vertices** (a single triangle, a tetrahedron): a body scan has thousands;
* **flat** (a plane, a sheet): the thinnest principal extent is a tiny fraction of the largest;
* **scattered triangles** (random noise): edges are long compared with the shape's extent;
* **solid blob** (box, sphere, capsule, cylinder): the volume fills most of the convex hull;
* **ring** (a torus, oval or round): the centre lies in a hole the shape surrounds. Seen along any of
  its principal planes, a body's silhouette covers its area centroid or leaves it outside; a ring's
  silhouette encloses it in a hole;
* **extremities**: a body has a head, hands and feet, i.e. a few (2-12) prominent peaks of the
  distance from its centre over the surface. A sphere or a torus has none (its farthest points form
  a ring or a whole surface), a spiky sphere has dozens.

The peaks are counted with the 0-dimensional persistence (topographic prominence) of the distance
from the area centroid on the mesh's edge graph: a peak counts when it stands out by at least
:data:`PEAK_PROMINENCE` times the largest distance before it merges with a higher peak.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from data_schema.errors import NotHumanError
from data_schema.mesh import signed_volume, triangle_areas
from data_schema.scan import Scan

#: Fewer vertices than this cannot describe a body (the coarsest scans have thousands).
MIN_VERTICES = 200
#: Thinnest over largest principal extent: bodies >= 0.09 in any posture; a plane is 0.
MIN_THICKNESS_RATIO = 0.03
#: Median edge length over the largest extent: bodies <= 0.01; random triangles ~0.5.
MAX_EDGE_RATIO = 0.08
#: Volume over convex-hull volume: 0.10-0.45 on the FAUST, SCAPE and TOSCA bodies (any posture), 1.0 for
#: a sphere, box or capsule. Above this a shape cannot be a human body with limbs.
MAX_HUMAN_SOLIDITY = 0.75
#: A peak of the distance from the centre counts as an extremity when its prominence is at least this
#: fraction of the largest distance (fingers, noses and scanner noise stay far below it).
PEAK_PROMINENCE = 0.15
#: Cells across the largest extent of the grid the extremities are counted on (~2 cm for a body).
CELLS_PER_EXTENT = 90
#: Area of the silhouette hole around the area centroid over the silhouette's filled area, in the
#: principal plane that shows it largest: 0 on every real and synthetic body but one SCAPE posture
#: (0.043, hands on the knees), 0.21-0.48 for tori of tube radius 0.15-0.33 of the ring's. A thicker
#: torus is a solid blob to the solidity test.
MAX_RING_HOLE = 0.1
#: Silhouette pixels across its largest extent (~2 cm for a body) and the surface points splatted.
RING_GRID = 100
RING_SAMPLES = 60000
#: The ring test's principal axes come from every this-many-th surface sample (enough for three axes).
RING_AXES_STRIDE = 10
#: At most about this many vertices give the scan's principal extents (a dense scan is subsampled).
EXTENT_AXES_POINTS = 20000
#: Prominent peaks: on every real and synthetic body measured the second peak stands out by >= 0.49
#: and the sixth by <= 0.09 (so 2-5 count), a sphere or a torus has one at most, a spiky sphere dozens.
MIN_EXTREMITIES = 2
MAX_EXTREMITIES = 12


@dataclass(frozen=True)
class HumanMeasures:
    """The measures :func:`check_human` judges (see the module docstring)."""

    n_vertices: int
    thickness_ratio: float
    edge_ratio: float
    solidity: float
    ring_hole: float
    extremities: int

    def as_dict(self) -> dict:
        return {"n_vertices": self.n_vertices, "thickness_ratio": round(float(self.thickness_ratio), 4),
                "edge_ratio": round(float(self.edge_ratio), 5), "solidity": round(float(self.solidity), 4),
                "ring_hole": round(float(self.ring_hole), 4),
                "extremities": self.extremities}


def _solidity(v: np.ndarray, f: np.ndarray) -> float:
    volume = abs(signed_volume(v, f))
    from scipy.spatial import ConvexHull
    try:
        hull = ConvexHull(v).volume
    except Exception:  # qhull fails on flat or degenerate input (caught by the thickness test first)
        return 0.0
    return volume / hull if hull > 0 else 1.0


def ring_hole_fraction(v: np.ndarray, f: np.ndarray) -> float:
    """Largest fraction, over the three principal planes, of the filled silhouette that is the hole
    around the area centroid (0 when the centroid is covered or outside the silhouette).

    The silhouette is the surface sampled (``RING_SAMPLES`` points, a fixed seed) and splatted on a
    ``RING_GRID`` pixel grid, closed by one pixel so that sampling gaps do not read as holes.
    """
    import trimesh
    from scipy import ndimage

    area = triangle_areas(v, f)
    if area.sum() <= 0:
        return 0.0
    centre = (v[f].mean(axis=1) * area[:, None]).sum(0) / area.sum()
    points, _ = trimesh.sample.sample_surface(trimesh.Trimesh(v, f, process=False), RING_SAMPLES, seed=0)
    x = np.asarray(points) - centre
    _, _, axes = np.linalg.svd(x[::RING_AXES_STRIDE], full_matrices=False)
    largest = 0.0
    for i, j in ((0, 1), (0, 2), (1, 2)):
        p = x @ axes[[i, j]].T
        low = p.min(0)
        cell = float(np.ptp(p, axis=0).max()) / RING_GRID
        if cell <= 0:
            continue
        k = np.floor((p - low) / cell).astype(np.int64) + 1
        image = np.zeros(k.max(0) + 2, bool)
        image[k[:, 0], k[:, 1]] = True
        image = ndimage.binary_closing(image)
        filled = ndimage.binary_fill_holes(image)
        holes, _ = ndimage.label(filled & ~image)
        c = np.floor(-low / cell).astype(np.int64) + 1
        hole = holes[c[0], c[1]]
        if hole:
            largest = max(largest, float((holes == hole).sum()) / float(filled.sum()))
    return largest


def count_extremities(v: np.ndarray, f: np.ndarray, prominence: float = PEAK_PROMINENCE) -> int:
    """Number of peaks of the distance from the area centroid whose prominence is at least
    ``prominence`` times the largest distance (the highest peak always counts)."""
    return int(np.sum(peak_prominences(v, f) >= prominence))


def peak_prominences(v: np.ndarray, f: np.ndarray) -> np.ndarray:
    """Prominences of the peaks of the distance from the area centroid over the surface, as
    fractions of the largest distance, largest first (the highest peak has the whole range).

    Kruskal-style merge tree: edges are taken from high to low (an edge's level is the lower of its
    two ends); joining two regions retires the lower region's peak with prominence
    ``peak - level``.
    """
    a = v[f]
    area = triangle_areas(v, f)
    centre = (a.mean(axis=1) * area[:, None]).sum(0) / max(area.sum(), 1e-300)
    h = np.linalg.norm(v - centre, axis=1)
    top = float(h.max())
    if top <= 0:
        return np.zeros(0)
    # On a grid of cells (CELLS_PER_EXTENT across the largest extent) rather than on every vertex:
    # the merge tree is a Python loop over edges, and a 50k-vertex scan would take seconds; a cell
    # of ~2 cm keeps every limb apart (touching limbs join on the surface anyway).
    cell = float(np.ptp(v, axis=0).max()) / CELLS_PER_EXTENT
    keys = np.floor((v - v.min(0)) / cell).astype(np.int64)
    _, node = np.unique(keys, axis=0, return_inverse=True)
    node = node.ravel()
    n_nodes = int(node.max()) + 1
    h_node = np.zeros(n_nodes)
    np.maximum.at(h_node, node, h)
    h = h_node
    pairs = node[np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])]
    pairs = pairs[pairs[:, 0] != pairs[:, 1]]
    pairs = np.sort(pairs, axis=1)
    key = np.unique(pairs[:, 0] * n_nodes + pairs[:, 1])  # 1-D keys: much faster than unique rows
    edges = np.c_[key // n_nodes, key % n_nodes]
    level = np.minimum(h[edges[:, 0]], h[edges[:, 1]])
    order = np.argsort(-level, kind="stable")
    parent = np.arange(n_nodes)     # union-find forest over the cells
    peak = np.arange(n_nodes)        # the vertex of the highest point of each region (at its root)
    found = [(top - float(h.min())) / top]   # the global maximum
    e0, e1, lev = edges[order, 0].tolist(), edges[order, 1].tolist(), level[order].tolist()
    par, pk, hh = parent.tolist(), peak.tolist(), h.tolist()  # Python lists: fast scalar access

    def root(x: int) -> int:
        while par[x] != x:
            par[x] = par[par[x]]
            x = par[x]
        return x

    for i, j, lv in zip(e0, e1, lev):
        ri, rj = root(i), root(j)
        if ri == rj:
            continue
        pi, pj = pk[ri], pk[rj]
        low, high = (ri, rj) if hh[pi] < hh[pj] else (rj, ri)
        if hh[pk[low]] - lv > 0:
            found.append((hh[pk[low]] - lv) / top)
        par[low] = high
    return np.sort(np.array(found))[::-1]


def human_measures(scan: Scan) -> HumanMeasures:
    """The measures of :func:`check_human` for a loaded scan (meters)."""
    v, f = np.asarray(scan.vertices, float), np.asarray(scan.faces, np.int64)
    centred = v - v.mean(0)
    # Principal extents (posture-independent enough: a flat sheet is flat in every frame).
    _, _, axes = np.linalg.svd(centred[:: max(1, len(v) // EXTENT_AXES_POINTS)], full_matrices=False)
    ext = np.ptp(centred @ axes.T, axis=0)
    largest = float(ext.max()) if ext.size else 0.0
    thickness = float(ext.min() / largest) if largest > 0 else 0.0
    e = v[f[:, [1, 2, 0]]] - v[f]
    edge = float(np.median(np.linalg.norm(e, axis=2))) / largest if largest > 0 else np.inf
    solidity = _solidity(v, f) if thickness >= MIN_THICKNESS_RATIO else 0.0
    enough = len(v) >= MIN_VERTICES
    ring = ring_hole_fraction(v, f) if enough and thickness >= MIN_THICKNESS_RATIO else 0.0
    extremities = count_extremities(v, f) if enough else 0
    return HumanMeasures(len(v), thickness, edge, solidity, ring, extremities)


def check_human(scan: Scan) -> HumanMeasures:
    """Refuse (:class:`~data_schema.errors.NotHumanError`, one line saying why) shapes that cannot be
    a human body; returns the measures of an accepted one."""
    m = human_measures(scan)
    hint = "give a scan of one whole human body"
    # Order: the reason that names the shape best first (a box is "a solid blob" before "8 vertices").
    if m.thickness_ratio < MIN_THICKNESS_RATIO:
        raise NotHumanError(f"the shape is flat (thinnest extent {100 * m.thickness_ratio:.1f}% of its largest), "
                            "not a human body", path=scan.path, hint=hint)
    if m.n_vertices >= MIN_VERTICES and m.edge_ratio > MAX_EDGE_RATIO:
        raise NotHumanError(f"the triangles are scattered across the shape (median edge {100 * m.edge_ratio:.0f}% "
                            "of its extent), not a body surface", path=scan.path, hint=hint)
    if m.solidity > MAX_HUMAN_SOLIDITY:
        raise NotHumanError(f"the shape fills {100 * m.solidity:.0f}% of its convex hull (a human body fills 10-45%): "
                            "it looks like a solid blob, not a person with limbs", path=scan.path, hint=hint)
    if m.n_vertices < MIN_VERTICES:
        raise NotHumanError(f"the mesh has only {m.n_vertices} vertices; a body scan has thousands",
                            path=scan.path, hint=hint)
    if m.ring_hole > MAX_RING_HOLE:
        raise NotHumanError(f"the shape is a ring around an empty centre (the hole is {100 * m.ring_hole:.0f}% of its "
                            "silhouette), not a human body", path=scan.path, hint=hint)
    if m.extremities < MIN_EXTREMITIES:
        raise NotHumanError(f"the shape has {m.extremities} extremit{'y' if m.extremities == 1 else 'ies'} "
                            "(a body has head, hands and feet standing out from its centre)",
                            path=scan.path, hint=hint)
    if m.extremities > MAX_EXTREMITIES:
        raise NotHumanError(f"the shape has {m.extremities} spikes (a body has head, hands and feet: "
                            f"{MIN_EXTREMITIES}-{MAX_EXTREMITIES} extremities)", path=scan.path, hint=hint)
    return m


__all__ = ["HumanMeasures", "check_human", "count_extremities", "human_measures", "ring_hole_fraction"]
