"""Shape fitting: a 3x4 affine transform per template vertex, after Allen et al. (2003).

With ``v~_i`` the posed template vertex (homogeneous) and ``A_i`` its affine transform::

    E_shape = alpha * sum_i g_i |A_i v~_i - NN(A_i v~_i)|^2        (data, normal-gated)
            + beta  * sum_(i,j) in edges |A_i - A_j|_F^2           (smoothness)
            + gamma * sum_l |A_l v~_l - landmark_l|^2              (optional landmarks)
            + alpha * alpha_scan * n/m * sum_j h_j |A_k(j) v~_k(j) - p_j|^2   (scan -> template)

The last term (ours, not the paper's; ``alpha_scan=0`` removes it) pulls, for each scan vertex
``p_j``, its nearest deformed template vertex ``k(j)``, with the same normal gate ``h_j``.

``g_i`` is 1 when the normals of the deformed vertex and of its nearest scan vertex differ by at
most 110 degrees, else 0. ``alpha = 1``, ``beta`` starts at 10 and is halved whenever the energy
stalls (relative change below ``stall``), down to ``beta_min``. Lengths are measured in
``length_unit`` (default 1 cm) around the posed mesh's centroid, so the weights do not depend on
where the body stands or on the file's units.

With the nearest neighbours fixed, each round is a linear least-squares problem. Its 12 unknowns
per vertex decouple into 3 independent systems (one per row of ``A``, i.e. per output coordinate)
of 4 unknowns per vertex that share one matrix ``K = alpha * blockdiag(g_i v~_i v~_i^T) +
beta * (Laplacian (x) I_4) + gamma * blockdiag(landmarks)``: ``method="direct"`` factors ``K`` once
per round (SuperLU via ``scipy.sparse.linalg.factorized``; CHOLMOD when scikit-sparse is installed)
and solves the 3 right-hand sides exactly. ``method="lbfgs"`` minimises the same energy with
NLopt's LD_LBFGS, as in the paper, for comparison.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from data_schema.scan import vertex_normals

from ._nlopt import minimize

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class ShapeFit:
    """Result of :func:`fit_shape`. Lengths in meters, in the scan's frame."""

    vertices: np.ndarray      # (n, 3) fitted template vertices
    affines: np.ndarray       # (n, 3, 4) per-vertex transforms, acting on the centred posed vertices in length_unit
    energies: list            # E_shape after each round
    betas: list               # beta used in each round
    gated: list               # fraction of vertices passing the normal gate, per round
    method: str
    timings: dict
    center: np.ndarray        # (3,) centroid used for the local coordinates
    length_unit: float


def mesh_edges(faces: np.ndarray) -> np.ndarray:
    """Unique undirected edges (e, 2) of a triangle mesh."""
    f = np.asarray(faces, dtype=np.int64)
    e = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    e = np.sort(e, axis=1)
    return np.unique(e, axis=0)


def _laplacian(n: int, edges: np.ndarray) -> sp.csr_matrix:
    i, j = edges[:, 0], edges[:, 1]
    W = sp.coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n))
    W = (W + W.T).tocsr()
    return (sp.diags(np.asarray(W.sum(axis=1)).ravel()) - W).tocsr()


def _factorize(K: sp.spmatrix):
    try:  # CHOLMOD when available (K is symmetric positive definite)
        from sksparse.cholmod import cholesky  # type: ignore

        return cholesky(K.tocsc())
    except ImportError:
        import scipy.sparse.linalg as spla

        return spla.factorized(K.tocsc())


class ShapeSystem:
    """One round's quadratic ``E(X) = sum_r x_r^T K x_r - 2 b_r^T x_r + const`` (X: (4n, 3))."""

    def __init__(self, vh, edges_lap, beta, terms):
        """``terms``: list of ``(vertex ids (k,), weights (k,), targets (k, 3))`` of data terms
        ``w |A_i v~_i - target|^2`` (ids may repeat)."""
        n = len(vh)
        self.n = n
        blocks = np.zeros((n, 4, 4))
        rhs = np.zeros((n, 4, 3))
        const = 0.0
        for idx, w, t in terms:
            np.add.at(blocks, idx, np.einsum("i,ij,ik->ijk", w, vh[idx], vh[idx]))
            np.add.at(rhs, idx, np.einsum("i,ij,ik->ijk", w, vh[idx], t))
            const += float(np.sum(w * np.einsum("ij,ij->i", t, t)))
        rows = (4 * np.arange(n)[:, None, None] + np.arange(4)[None, :, None]).repeat(4, 2)
        cols = (4 * np.arange(n)[:, None, None] + np.arange(4)[None, None, :]).repeat(4, 1)
        B = sp.coo_matrix((blocks.ravel(), (rows.ravel(), cols.ravel())), shape=(4 * n, 4 * n))
        self.K = (B + beta * sp.kron(edges_lap, sp.identity(4), format="csr")).tocsr()
        self.b = rhs.reshape(4 * n, 3)
        self.const = const

    def energy(self, X: np.ndarray) -> float:
        KX = self.K @ X
        return float(np.sum(X * KX) - 2 * np.sum(self.b * X) + self.const)

    def solve(self) -> np.ndarray:
        solve = _factorize(self.K)
        return np.column_stack([solve(self.b[:, r]) for r in range(3)])

    def solve_lbfgs(self, X0: np.ndarray, maxeval: int, ftol_rel: float) -> tuple[np.ndarray, str]:
        def fun(x):
            X = x.reshape(-1, 3)
            KX = self.K @ X
            e = float(np.sum(X * KX) - 2 * np.sum(self.b * X) + self.const)
            return e, (2 * (KX - self.b)).ravel()
        sol = minimize(fun, X0.ravel(), algorithm="LD_LBFGS", maxeval=maxeval, ftol_rel=ftol_rel,
                       xtol_rel=1e-10)
        return sol.x.reshape(-1, 3), sol.status


def _scan_arrays(scan):
    if isinstance(scan, tuple):
        v = np.asarray(scan[0], float)
        f = np.asarray(scan[1], np.int64)
        return v, vertex_normals(v, f)
    v = np.asarray(scan.vertices, float)
    n = getattr(scan, "normals", None)
    return v, (vertex_normals(v, scan.faces) if n is None else np.asarray(n, float))


def fit_shape(posed_vertices: np.ndarray, faces: np.ndarray, scan, *, alpha: float = 1.0,
              beta: float = 10.0, beta_min: float = 0.05, stall: float = 0.02, max_rounds: int = 40,
              normal_angle: float = 110.0, landmark_ids: np.ndarray | None = None,
              landmarks: np.ndarray | None = None, gamma: float = 1.0, length_unit: float = 0.01,
              alpha_scan: float = 1.0, method: str = "direct", lbfgs_maxeval: int = 200,
              target: str = "point", area_weighted: bool = False, progress: bool = False) -> ShapeFit:
    """Fit the posed template's detailed shape to a scan.

    Parameters
    ----------
    posed_vertices : (n, 3) template after posture fitting, meters.
    faces : (m, 3) template faces.
    scan : :class:`data_schema.scan.Scan` or ``(vertices, faces)`` in meters.
    alpha, beta : weights of the data and smoothness terms (the paper's 1 and 10).
    beta_min : the relaxation stops once ``beta`` falls below this.
    stall : ``beta`` is halved when the energy changes by less than this fraction in a round.
    max_rounds : bound on the rounds (nearest neighbours re-queried before each).
    normal_angle : the normal gate in degrees.
    landmark_ids, landmarks, gamma : optional landmark term: template vertex ids (14,) and their
        target points (14, 3) on the scan, weight ``gamma``.
    length_unit : meters per unit of length in the energy (0.01: centimeters).
    alpha_scan : weight of a second data term, beyond the paper: each scan vertex pulls its nearest
        template vertex (normal-gated, weighted so that both directions count alike at 1.0). It
        makes the template cover the whole scan instead of only the parts nearest to it; 0 gives
        the paper's energy.
    method : ``"direct"`` (exact sparse solve per round) or ``"lbfgs"`` (NLopt LD_LBFGS per round).
    target : ``"point"`` (default, the paper: each vertex pulled to its nearest scan vertex) or
        ``"plane"`` (beyond the paper: pulled to the foot of its perpendicular on the tangent plane of
        that scan vertex, i.e. point-to-plane with the targets fixed per round). Point targets snap
        template vertices onto the (noisy, coarser) scan vertices and fold some triangles (9% of them
        flipped on the 10k-vertex demo scan, seen as slits in pictures); plane targets only move
        vertices along the scan's normal (2% flipped) and look smoother, for the same correspondence
        error (1.42 vs 1.44 cm on the demo scan) but a larger vertex-to-vertex shape distance (5.9 vs
        3.0 mm: the paper's measure rewards landing on scan vertices) and about twice the rounds.
    area_weighted : weight each vertex's data term by its share of the surface (barycentric area
        over the mean) so densely meshed parts do not dominate; it did not reduce the folds above.
    lbfgs_maxeval : evaluations per round for ``"lbfgs"``.
    """
    if method not in ("direct", "lbfgs"):
        raise ValueError(f"method must be 'direct' or 'lbfgs', got {method!r}")
    if target not in ("point", "plane"):
        raise ValueError(f"target must be 'point' or 'plane', got {target!r}")
    plane = target == "plane"
    t_start = time.perf_counter()
    pv = np.asarray(posed_vertices, float)
    f = np.asarray(faces, np.int64)
    sv, sn = _scan_arrays(scan)
    w_area = 1.0
    if area_weighted:
        # Each template vertex pulls with the share of the surface it stands for (its barycentric
        # area over the mean), so densely meshed parts (head, hands) do not outweigh the rest.
        fa = 0.5 * np.linalg.norm(np.cross(pv[f[:, 1]] - pv[f[:, 0]], pv[f[:, 2]] - pv[f[:, 0]]), axis=1)
        va = np.bincount(f.ravel(), weights=np.repeat(fa / 3.0, 3), minlength=len(pv))
        w_area = va / va.mean()
    n = len(pv)
    center = pv.mean(axis=0)
    u = float(length_unit)
    vh = np.concatenate([(pv - center) / u, np.ones((n, 1))], axis=1)
    svu = (sv - center) / u
    tree = cKDTree(svu)
    lap = _laplacian(n, mesh_edges(f))
    lm_idx = lm_t = None
    if landmarks is not None and landmark_ids is not None and gamma > 0:
        lm_idx = np.asarray(landmark_ids, np.int64)
        lm_t = (np.asarray(landmarks, float) - center) / u
    X = np.zeros((n, 4, 3))
    X[:, :3, :] = np.eye(3)                      # A_i = identity
    X = X.reshape(4 * n, 3)
    cos_gate = np.cos(np.radians(normal_angle))
    energies, betas, gated = [], [], []
    t_solve = 0.0
    prev = None
    rounds = range(max_rounds)
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=max_rounds, desc="shape fit", leave=False)
    for _ in rounds:
        cur = np.einsum("nkr,nk->nr", X.reshape(n, 4, 3), vh)
        cn = vertex_normals(cur, f)
        _, nn = tree.query(cur)
        g = (np.einsum("ij,ij->i", cn, sn[nn]) >= cos_gate).astype(float)
        tgt = svu[nn]
        if plane:
            tgt = cur - sn[nn] * np.einsum("ij,ij->i", cur - tgt, sn[nn])[:, None]
        terms = [(np.arange(n), alpha * g * w_area, tgt)]
        if alpha_scan > 0:  # scan -> template: every scan point pulls its nearest template vertex
            _, back = cKDTree(cur).query(svu)
            gb = (np.einsum("ij,ij->i", cn[back], sn) >= cos_gate).astype(float)
            btgt = svu
            if plane:
                btgt = cur[back] - sn * np.einsum("ij,ij->i", cur[back] - svu, sn)[:, None]
            terms.append((back, alpha * alpha_scan * (n / len(svu)) * gb, btgt))
        if lm_idx is not None:
            terms.append((lm_idx, np.full(len(lm_idx), gamma), lm_t))
        system = ShapeSystem(vh, lap, beta, terms)
        t0 = time.perf_counter()
        if method == "direct":
            X = system.solve()
        else:
            X, _status = system.solve_lbfgs(X, lbfgs_maxeval, 1e-9)
        t_solve += time.perf_counter() - t0
        e = system.energy(X)
        energies.append(e)
        betas.append(beta)
        gated.append(float(g.mean()))
        if bar is not None:
            bar.update(1)
        if prev is not None and abs(prev - e) <= stall * abs(prev):
            beta *= 0.5
            if beta < beta_min:
                break
        prev = e
    if bar is not None:
        bar.close()
    Xn = X.reshape(n, 4, 3)
    out = np.einsum("nkr,nk->nr", Xn, vh) * u + center
    return ShapeFit(vertices=out, affines=np.transpose(Xn, (0, 2, 1)).copy(), energies=energies, betas=betas,
                    gated=gated, method=method,
                    timings={"solve": t_solve, "total": time.perf_counter() - t_start}, center=center,
                    length_unit=u)


def shape_distance(a: np.ndarray, b: np.ndarray) -> float:
    """The paper's symmetric shape distance between two vertex sets (meters).

    ``d(P0, P1) = mean_i |p0_i - NN_P1(p0_i)| / 2 + mean_j |p1_j - NN_P0(p1_j)| / 2``.
    Accepts arrays (n, 3) or objects with ``.vertices``.
    """
    a = np.asarray(getattr(a, "vertices", a), float)
    b = np.asarray(getattr(b, "vertices", b), float)
    da, _ = cKDTree(b).query(a)
    db, _ = cKDTree(a).query(b)
    return 0.5 * float(da.mean()) + 0.5 * float(db.mean())


__all__ = ["ShapeFit", "fit_shape", "shape_distance", "mesh_edges", "ShapeSystem"]
