"""Scan-like degradation of a posed body: new connectivity, noise, holes, debris.

Every step takes an explicit ``numpy.random.Generator`` and returns what it did, for the item's
``meta["degradations"]``. pymeshlab filters run single-threaded (Poisson ``threads=1``) so the
output is the same bytes for the same seed.

* **Remeshing** (new connectivity, vertex counts spread over ~8k-60k):
  ``isotropic`` (80%) — pymeshlab isotropic explicit remeshing (no surface-distance check, which
  is 4x slower and not needed on a smooth body) to a target edge length for a vertex count drawn
  log-uniformly in 8k-60k (two passes below 16k; above, a midpoint split of the long edges and one
  pass); or ``poisson`` (20%) — screened Poisson reconstruction (depth 8 or 9)
  of the posed vertices with their normals, followed by quadric decimation to a random vertex
  count (like a scanner's fused surface: touching limbs may merge, fingers get smoothed).
* **Dense map**: every new vertex is projected to the posed template surface
  (:class:`~bodycorr.synth.geometry.MeshProjector`): its template face and barycentric weights.
* **Noise**: Gaussian displacement along the vertex normal, sd drawn in [0.5, 1.2] mm.
* **Holes** where scanners miss: armpits, crotch, soles, top of the head (each with a
  probability); a hole removes the faces near a random centre of the region (radius 1.5-4 cm;
  soles: the whole sole, as when standing on a platform). Faces within 2 cm of a landmark are
  kept, so the landmarks stay on the surface.
* **Debris**: 0-4 small noisy blobs (5-15 mm) floating 3-25 cm away from the body; their
  vertices map to no template face (``face = -1``).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from data_schema import skeleton as sk
from data_schema.mesh import mesh_components, triangle_areas
from data_schema.scan import vertex_normals

from .geometry import MeshProjector

log = logging.getLogger(__name__)

#: Vertex counts of the remeshed scans (drawn log-uniformly).
VERTEX_RANGE = (8_000, 60_000)
#: Share of the scans remeshed isotropically (the others: screened Poisson), and the Poisson depths
#: with their probabilities.
ISOTROPIC_SHARE = 0.8
POISSON_DEPTHS = (8, 9)
POISSON_DEPTH_P = (0.6, 0.4)
#: Standard deviation (m) of the noise along the normals, drawn uniformly in this range.
NOISE_SD_RANGE = (0.0005, 0.0012)
HOLE_PROBABILITY = {"armpit_l": 0.3, "armpit_r": 0.3, "crotch": 0.3, "soles": 0.25, "head_top": 0.25}
#: Radius (m) of a hole around its random centre, drawn uniformly (the soles lose the whole region).
HOLE_RADIUS_RANGE = (0.015, 0.04)
#: A hole that would remove fewer vertices than this is not made.
MIN_HOLE_VERTICES = 3
#: Faces within this distance (m) of a landmark are never removed.
LANDMARK_KEEP_RADIUS = 0.02
#: Hole regions on the rest template (m): the armpit's centre from the shoulder joint (towards the
#: trunk, down) and its radius; the crotch's radius around its landmark; the soles: faces whose
#: normal points down (its y below this) lower than this under the higher ankle; the top of the head:
#: within a radius of the head landmark and less than a depth below it.
ARMPIT_OFFSET = (0.03, 0.07)
ARMPIT_RADIUS = 0.05
CROTCH_RADIUS = 0.06
SOLE_NORMAL_Y = -0.6
SOLE_BELOW_ANKLE = 0.03
HEAD_TOP_RADIUS = 0.08
HEAD_TOP_DEPTH = 0.035
#: Probabilities of 0, 1, 2, ... debris blobs; their radius (m), distance from the body (m), the margin
#: (m) around the body's box their centres are drawn in (above the head: a smaller one), and the draws
#: tried before giving up.
DEBRIS_COUNT_P = (0.3, 0.25, 0.2, 0.15, 0.1)
DEBRIS_RADIUS_RANGE = (0.005, 0.015)
DEBRIS_DISTANCE_RANGE = (0.03, 0.25)
DEBRIS_BOX_MARGIN = 0.15
DEBRIS_ABOVE_HEAD = 0.05
DEBRIS_TRIES = 50
#: MeshLab's isotropic remeshing gives about ``c * area / L^2`` vertices for target edge L
#: (measured: two passes from the template / split + one pass).
_ISO_DENSITY = (1.35, 1.0)
_ISO_SPLIT_ABOVE = 16_000


@dataclass(frozen=True)
class Degraded:
    """A degraded scan: mesh, per-vertex template map (face -1 for debris), what was done."""

    vertices: np.ndarray
    faces: np.ndarray
    template_face: np.ndarray
    template_bary: np.ndarray
    meta: dict


def template_regions(template) -> dict[str, np.ndarray]:
    """Template vertex ids of the regions where scanners leave holes (rest pose geometry)."""
    v = template.vertices
    J = template.joints
    I = sk.JOINT_INDEX
    from data_schema.landmarks import LANDMARK_INDEX

    lm = template.landmarks
    n = vertex_normals(v, template.faces)
    out = {}
    for s, name in (("l", "armpit_l"), ("r", "armpit_r")):
        sh = J[I[f"{s}_shoulder"]]
        # the armpit: below the shoulder joint, towards the trunk
        centre = sh + np.array([-ARMPIT_OFFSET[0] * np.sign(sh[0]), -ARMPIT_OFFSET[1], 0.0])
        out[name] = np.flatnonzero(np.linalg.norm(v - centre, axis=1) < ARMPIT_RADIUS)
    out["crotch"] = np.flatnonzero(np.linalg.norm(v - lm[LANDMARK_INDEX["crotch"]], axis=1) < CROTCH_RADIUS)
    ankle_y = max(J[I["l_ankle"], 1], J[I["r_ankle"], 1])
    out["soles"] = np.flatnonzero((n[:, 1] < SOLE_NORMAL_Y) & (v[:, 1] < ankle_y - SOLE_BELOW_ANKLE))
    top = lm[LANDMARK_INDEX["head"]]
    out["head_top"] = np.flatnonzero((np.linalg.norm(v - top, axis=1) < HEAD_TOP_RADIUS)
                                     & (v[:, 1] > top[1] - HEAD_TOP_DEPTH))
    return out


def _mesh_set(v: np.ndarray, f: np.ndarray, normals: np.ndarray | None = None):
    import pymeshlab

    ms = pymeshlab.MeshSet()
    if normals is None:
        ms.add_mesh(pymeshlab.Mesh(vertex_matrix=v, face_matrix=f.astype(np.int32)))
    else:
        ms.add_mesh(pymeshlab.Mesh(vertex_matrix=v, face_matrix=f.astype(np.int32), v_normals_matrix=normals))
    return ms


def _largest_components(v: np.ndarray, f: np.ndarray, min_fraction: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
    """Drop connected components with fewer than ``min_fraction`` of the faces; reindex."""
    _, lab = mesh_components(f, len(v))
    face_lab = lab[f[:, 0]]
    counts = np.bincount(face_lab)
    keep = counts[face_lab] >= min_fraction * len(f)
    return _compact(v, f[keep])


def _compact(v: np.ndarray, f: np.ndarray, *extra: np.ndarray):
    used = np.zeros(len(v), bool)
    used[f.ravel()] = True
    new = -np.ones(len(v), dtype=np.int64)
    new[used] = np.arange(used.sum())
    return (v[used], new[f]) + tuple(x[used] for x in extra)


def remesh(vertices: np.ndarray, faces: np.ndarray, rng: np.random.Generator,
           method: str | None = None,
           vertex_range: tuple[int, int] = VERTEX_RANGE) -> tuple[np.ndarray, np.ndarray, dict]:
    """New connectivity for a posed body (see the module docstring); returns (v, f, meta)."""
    import pymeshlab

    if method is None:
        method = "isotropic" if rng.random() < ISOTROPIC_SHARE else "poisson"
    target = int(np.exp(rng.uniform(np.log(vertex_range[0]), np.log(vertex_range[1]))))
    if method == "isotropic":
        area = triangle_areas(vertices, faces).sum()
        ms = _mesh_set(vertices, faces)
        if target <= _ISO_SPLIT_ABOVE:
            L = float(np.sqrt(_ISO_DENSITY[0] * area / target))
            ms.meshing_isotropic_explicit_remeshing(iterations=2, targetlen=pymeshlab.PureValue(L), checksurfdist=False)
            steps = "isotropic remeshing x2"
        else:
            # finer than the template: split long edges first, then one remeshing pass (40% faster
            # than two passes from the template, and more regular)
            L = float(np.sqrt(_ISO_DENSITY[1] * area / target))
            ms.meshing_surface_subdivision_midpoint(iterations=1, threshold=pymeshlab.PureValue(1.2 * L))
            ms.meshing_isotropic_explicit_remeshing(iterations=1, targetlen=pymeshlab.PureValue(L), checksurfdist=False)
            steps = "midpoint split + isotropic remeshing x1"
        meta = {"method": "isotropic", "steps": steps, "target_vertices": target, "target_edge_m": round(L, 6)}
    elif method == "poisson":
        depth = int(rng.choice(list(POISSON_DEPTHS), p=list(POISSON_DEPTH_P)))
        ms = _mesh_set(vertices, faces, vertex_normals(vertices, faces))
        ms.generate_surface_reconstruction_screened_poisson(depth=depth, threads=1, preclean=True)
        n_out = ms.current_mesh().vertex_number()
        meta = {"method": "poisson", "depth": depth, "poisson_vertices": int(n_out)}
        if target < n_out:
            ms.meshing_decimation_quadric_edge_collapse(targetfacenum=int(2 * target), preservenormal=True,
                                                        preservetopology=True)
            meta["decimated_to_faces"] = int(2 * target)
    else:
        raise ValueError(f"unknown remeshing method {method!r}")
    m = ms.current_mesh()
    v = np.asarray(m.vertex_matrix(), dtype=np.float64)
    f = np.asarray(m.face_matrix(), dtype=np.int64)
    v, f = _largest_components(v, f)
    return v, f, meta


def _blob(rng: np.random.Generator, centre: np.ndarray, radius: float) -> tuple[np.ndarray, np.ndarray]:
    """A small noisy closed blob (a subdivided octahedron pushed to a bumpy sphere)."""
    v = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    f = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    for _ in range(2):  # midpoint subdivision
        edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        uniq, inv = np.unique(edges, axis=0, return_inverse=True)
        mids = len(v) + inv.reshape(3, -1).T
        v = np.concatenate([v, 0.5 * (v[uniq[:, 0]] + v[uniq[:, 1]])])
        a, b, c = f.T
        ab, bc, ca = mids.T
        f = np.concatenate([np.stack([a, ab, ca], 1), np.stack([ab, b, bc], 1),
                            np.stack([ca, bc, c], 1), np.stack([ab, bc, ca], 1)])
    v = v / np.linalg.norm(v, axis=1, keepdims=True)
    scale = radius * (1 + 0.25 * rng.standard_normal(3))
    v = v * np.abs(scale) * (1 + 0.15 * rng.standard_normal((len(v), 1)))
    return v + centre, f.astype(np.int64)


def degrade(posed_vertices: np.ndarray, template, rng: np.random.Generator, *, regions: dict | None = None,
            landmarks: np.ndarray | None = None, method: str | None = None, holes: bool = True,
            debris: bool = True, vertex_range: tuple[int, int] = VERTEX_RANGE) -> Degraded:
    """Turn a posed body (template connectivity) into a scan-like mesh with a dense template map.

    Parameters
    ----------
    posed_vertices : (n, 3) the posed body on the template's faces.
    template : the :class:`~data_schema.template.Template` (faces, landmarks).
    rng : the random generator (all randomness comes from it).
    regions : :func:`template_regions` (computed if not given).
    landmarks : (14, 3) landmark points to protect from holes (default: the posed template's).
    method : ``"isotropic"``, ``"poisson"`` or None (random, 80% isotropic).
    """
    faces_t = template.faces
    regions = template_regions(template) if regions is None else regions
    lm = posed_vertices[template.landmark_ids] if landmarks is None else landmarks
    v, f, remesh_meta = remesh(posed_vertices, faces_t, rng, method, vertex_range)
    proj = MeshProjector(posed_vertices, faces_t).project(v)
    tface, tbary = proj.face, proj.bary
    meta: dict = {"remesh": remesh_meta,
                  "map_distance_m": {"mean": float(proj.distance.mean()), "max": float(proj.distance.max())}}
    # noise along the normals
    sd = float(rng.uniform(*NOISE_SD_RANGE))
    n = vertex_normals(v, f)
    v = v + n * (sd * rng.standard_normal(len(v)))[:, None]
    meta["noise"] = {"kind": "gaussian along the normal", "sd_m": round(sd, 6)}
    # holes
    hole_log = []
    if holes:
        nearest_t = faces_t[tface, np.argmax(tbary, axis=1)]          # template vertex of each new vertex
        protect = cKDTree(lm).query(v, distance_upper_bound=LANDMARK_KEEP_RADIUS)[0] < np.inf
        remove = np.zeros(len(v), bool)
        for name, p in HOLE_PROBABILITY.items():
            if rng.random() >= p:
                continue
            ids = regions[name]
            if len(ids) == 0:
                continue
            in_region = np.isin(nearest_t, ids)
            if name == "soles":
                hit = in_region
                radius = None
            else:
                centre = posed_vertices[ids[rng.integers(len(ids))]]
                radius = float(rng.uniform(*HOLE_RADIUS_RANGE))
                hit = in_region & (np.linalg.norm(v - centre, axis=1) < radius)
            hit &= ~protect
            if hit.sum() < MIN_HOLE_VERTICES:
                continue
            remove |= hit
            hole_log.append({"region": name, "radius_m": None if radius is None else round(radius, 4),
                             "vertices_removed": int(hit.sum())})
        if remove.any():
            keep_face = ~remove[f].any(axis=1)
            v, f, tface, tbary = _compact(v, f[keep_face], tface, tbary)
    meta["holes"] = hole_log
    # debris
    debris_log = []
    if debris:
        k = int(rng.choice(list(range(len(DEBRIS_COUNT_P))), p=list(DEBRIS_COUNT_P)))
        tree = cKDTree(v)
        lo, hi = v.min(0) - DEBRIS_BOX_MARGIN, v.max(0) + DEBRIS_BOX_MARGIN
        hi[1] = v[:, 1].max() + DEBRIS_ABOVE_HEAD
        lo[1] = max(lo[1], v[:, 1].min())
        tries = 0
        while len(debris_log) < k and tries < DEBRIS_TRIES:
            tries += 1
            c = rng.uniform(lo, hi)
            d = tree.query(c)[0]
            if not (DEBRIS_DISTANCE_RANGE[0] <= d <= DEBRIS_DISTANCE_RANGE[1]):
                continue
            r = float(rng.uniform(*DEBRIS_RADIUS_RANGE))
            bv, bf = _blob(rng, c, r)
            f = np.concatenate([f, bf + len(v)])
            v = np.concatenate([v, bv])
            tface = np.concatenate([tface, -np.ones(len(bv), dtype=np.int64)])
            tbary = np.concatenate([tbary, np.zeros((len(bv), 3))])
            debris_log.append({"centre_m": [round(float(x), 4) for x in c], "radius_m": round(r, 4),
                               "distance_m": round(float(d), 4), "vertices": int(len(bv))})
    meta["debris"] = debris_log
    return Degraded(v, f, tface, tbary, meta)
