"""The dense stage: a 3x4 affine transform per template vertex, after Allen et al. (2003).

With ``v~_i`` the posed template vertex (homogeneous) and ``A_i`` its affine transform::

    E_shape = alpha * sum_i g_i |A_i v~_i - CP_scan(A_i v~_i)|^2            (data, normal-gated)
            + beta  * sum_(i,j) in edges |A_i - A_j|_F^2                   (smoothness, the paper)
            + kappa * sum_(i,j) |A_i v~_j - A_j v~_j|^2                    (consistency, ours)
            + gamma * sum_l |A_l v~_l - landmark_l|^2                      (optional landmarks)
            + alpha * alpha_scan * n/m * sum_j h_j |CP_fit(p_j) - p_j|^2   (scan -> template, ours)

Each term is one function of :mod:`fitting.energies`. ``CP_scan`` is the closest point of the scan's
*surface* (:class:`fitting.surface.SurfaceQuery`), not the nearest scan vertex: nearest-vertex targets
(the paper's, ``target="point"``) snap half the template's vertices onto scan vertices and collapse
an eighth of its faces while the paper's vertex-to-vertex distance looks excellent. ``CP_fit(p_j)`` is
the closest point of the deformed template's surface to scan vertex ``p_j``, a point inside a face
whose three vertices share the pull by their barycentric weights. The consistency term keeps
neighbouring affines in agreement where they act, which keeps the template's small triangles from
flipping (see :func:`fitting.energies.E_consistency`).

``g_i`` (``h_j``) is 1 when the normals of the pair differ by at most 110 degrees, else 0.
``beta`` starts at :data:`BETA_START` and is halved whenever the energy stalls (relative change
below ``stall``), down to ``beta_min``. Lengths are measured in ``length_unit`` (default 1 cm)
around the posed mesh's centroid, so the weights do not depend on where the body stands or on the
file's units.

With the closest points fixed, each round is a linear least-squares problem. Its 12 unknowns per
vertex decouple into 3 independent systems (one per row of ``A``, i.e. per output coordinate) of 4
unknowns per vertex that share one sparse matrix ``K``: ``method="direct"`` solves them exactly
(:class:`ReusedFactorSolver`: SuperLU, re-used as the preconditioner of conjugate gradients while
``K`` changes little between rounds); ``method="lbfgs"`` minimises the same energy with NLopt's
LD_LBFGS, as in the paper, for comparison.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.spatial import cKDTree

from data_schema.mesh import mesh_edges, vertex_areas  # mesh_edges re-exported: part of this module's API
from data_schema.scan import vertex_normals

from ._nlopt import minimize
from .energies import NORMAL_GATE_DEGREES, deformed_points, relax_beta
from .surface import SurfaceQuery, scan_arrays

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


def _laplacian(n: int, edges: np.ndarray) -> sp.csr_matrix:
    i, j = edges[:, 0], edges[:, 1]
    W = sp.coo_matrix((np.ones(len(i)), (i, j)), shape=(n, n))
    W = (W + W.T).tocsr()
    return (sp.diags(np.asarray(W.sum(axis=1)).ravel()) - W).tocsr()


def _factorize(K: sp.spmatrix):
    """SuperLU factorisation of the symmetric positive definite ``K``; ``.solve`` takes all
    right-hand sides at once.

    Symmetric mode (a minimum-degree ordering of ``K + K^T`` applied to rows and columns alike, no
    pivoting, which a positive definite matrix does not need) keeps 2.5x less fill than SuperLU's
    default column ordering on the dense stage's systems: 0.4 s instead of 1.1 s per factorisation
    and a third less per solve on a 13k-vertex template.
    """
    import scipy.sparse.linalg as spla

    return spla.splu(K.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                     options={"SymmetricMode": True})


def preconditioned_cg(K: sp.spmatrix, B: np.ndarray, X0: np.ndarray, precondition, rtol: float,
                      max_iterations: int) -> tuple[np.ndarray, int, bool]:
    """Conjugate gradients on ``K X = B`` for all columns of ``B`` at once.

    Written here because scipy's ``cg`` takes one right-hand side per call, so each of its steps
    would cost three separate preconditioner solves; here each step is one sparse product and one
    call of ``precondition`` with every column (the columns are independent problems; each has its
    own step sizes). Stops when every column's residual is at most ``rtol`` times its ``|b|``.

    Returns ``(X, iterations, converged)``.
    """
    X = np.array(X0, float)
    R = B - K @ X
    target = rtol * np.linalg.norm(B, axis=0)
    Z = precondition(R)
    P = Z.copy()
    rz = np.einsum("ij,ij->j", R, Z)
    for it in range(max_iterations):
        if np.all(np.linalg.norm(R, axis=0) <= target):
            return X, it, True
        KP = K @ P
        pkp = np.einsum("ij,ij->j", P, KP)
        a = np.divide(rz, pkp, out=np.zeros_like(rz), where=pkp > 0)
        X += a * P
        R -= a * KP
        Z = precondition(R)
        rz_new = np.einsum("ij,ij->j", R, Z)
        P = Z + np.divide(rz_new, rz, out=np.zeros_like(rz), where=rz > 0) * P
        rz = rz_new
    return X, max_iterations, bool(np.all(np.linalg.norm(R, axis=0) <= target))


#: Unknowns per vertex and output coordinate: the 4 entries of one row of the vertex's 3x4 affine.
_BLOCK = 4


class BlockPattern:
    """The (4n, 4n) matrices of the dense stage, as 4x4 blocks on the template's mesh graph.

    Every term couples a vertex with itself or with a neighbour (the corners of one face, an edge),
    so all the round's matrices share one pattern: the diagonal blocks and one block per direction
    of every edge. Blocks are summed into that fixed pattern (``numpy.bincount``) and the result is a
    block-sparse (BSR) matrix; the per-round COO -> CSR conversion of ~2M duplicate entries that
    scipy would otherwise do costs more than the round's solve.

    Parameters
    ----------
    n : vertices.
    edges : (e, 2) unique undirected edges (:func:`mesh_edges`).
    """

    def __init__(self, n: int, edges: np.ndarray):
        e = np.asarray(edges, np.int64).reshape(-1, 2)
        rows = np.concatenate([np.arange(n), e[:, 0], e[:, 1]])
        cols = np.concatenate([np.arange(n), e[:, 1], e[:, 0]])
        order = np.lexsort((cols, rows))
        self.n = n
        self.edges = e
        self.rows, self.cols = rows[order], cols[order]
        self.keys = self.rows * n + self.cols
        self.indptr = np.searchsorted(self.rows, np.arange(n + 1))
        self.diagonal = self.locate(np.arange(n), np.arange(n))

    @classmethod
    def from_laplacian(cls, laplacian: sp.spmatrix) -> BlockPattern:
        """The pattern of a graph Laplacian's nonzeros (its edges)."""
        c = sp.triu(laplacian, k=1).tocoo()
        return cls(laplacian.shape[0], np.column_stack([c.row, c.col]))

    def __len__(self) -> int:
        return len(self.keys)

    def locate(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Positions (k,) of the blocks ``(a_k, b_k)``; raises ValueError for a block off the mesh graph."""
        key = np.asarray(a, np.int64) * self.n + np.asarray(b, np.int64)
        at = np.minimum(np.searchsorted(self.keys, key), len(self.keys) - 1)
        if not np.array_equal(self.keys[at], key):
            raise ValueError("a term couples vertices that share no edge")
        return at

    def sum_blocks(self, at: np.ndarray, blocks: np.ndarray) -> np.ndarray:
        """The blocks (k, 4, 4) summed into the pattern: (len(self), 4, 4)."""
        size = _BLOCK * _BLOCK
        flat = (np.asarray(at, np.int64)[:, None] * size + np.arange(size)).ravel()
        weights = np.asarray(blocks, float).ravel()
        return np.bincount(flat, weights=weights, minlength=size * len(self)).reshape(-1, _BLOCK, _BLOCK)

    def smoothness(self) -> np.ndarray:
        """The blocks of :func:`~fitting.energies.E_smooth`: ``Laplacian (x) I_4``."""
        i, j = self.edges[:, 0], self.edges[:, 1]
        deg = np.bincount(np.concatenate([i, j]), minlength=self.n).astype(float)
        at = np.concatenate([self.diagonal, self.locate(i, j), self.locate(j, i)])
        w = np.concatenate([deg, -np.ones(2 * len(i))])
        return self.sum_blocks(at, w[:, None, None] * np.eye(4))

    def consistency(self, vh: np.ndarray, edge_weights: np.ndarray | None = None) -> np.ndarray:
        """The blocks of :func:`~fitting.energies.E_consistency`.

        For both directions ``(i, j)`` of every edge: ``+-w_e v~_j v~_j^T`` on the blocks
        ``(i, i), (j, j)`` and ``(i, j), (j, i)`` (``edge_weights`` ``w_e``, default 1).
        """
        e = self.edges
        i = np.concatenate([e[:, 0], e[:, 1]])
        j = np.concatenate([e[:, 1], e[:, 0]])
        w = np.ones(len(e)) if edge_weights is None else np.asarray(edge_weights, float)
        blk = np.concatenate([w, w])[:, None, None] * np.einsum("ej,ek->ejk", vh[j], vh[j])
        at = np.concatenate([self.locate(i, i), self.locate(j, j), self.locate(i, j), self.locate(j, i)])
        return self.sum_blocks(at, np.concatenate([blk, blk, -blk, -blk]))

    def matrix(self, blocks: np.ndarray) -> sp.bsr_matrix:
        """The (4n, 4n) block-sparse matrix of pattern-shaped blocks (len(self), 4, 4)."""
        return sp.bsr_matrix((blocks, self.cols, self.indptr), shape=(4 * self.n, 4 * self.n))


#: Relative residual at which a round's conjugate gradients stop, and their most iterations before the
#: system is factored anew. The rounds re-solve with new targets anyway: 1e-3 instead of 1e-4 took a
#: third of the iterations at the same correspondence (+0.003 cm on 5 FAUST scans; RESULTS.md).
CG_RTOL = 1e-3
CG_MAX_ITERATIONS = 8


class ReusedFactorSolver:
    """Solves one round's ``K X = B`` after another, factoring ``K`` only when it has changed too much.

    Between rounds ``K`` changes only where the normal gate or the closest points change (and when
    beta is halved), so the last factorisation is an excellent preconditioner: conjugate gradients
    with it converge in a few steps, each costing one triangular solve, where a new SuperLU
    factorisation of the 50k-unknown system costs as much as ~25 of them. When CG needs more than
    ``max_iterations`` the system is factored anew and solved directly.
    """

    def __init__(self, rtol: float = CG_RTOL, max_iterations: int = CG_MAX_ITERATIONS):
        self.rtol = rtol
        self.max_iterations = max_iterations
        self.factor = None
        self.factorizations = 0
        self.iterations = 0

    def solve(self, K: sp.spmatrix, B: np.ndarray, X0: np.ndarray | None = None) -> np.ndarray:
        if self.factor is not None and X0 is not None:
            X, its, ok = preconditioned_cg(K, B, X0, self.factor.solve, self.rtol, self.max_iterations)
            self.iterations += its
            if ok:
                return X
        self.factor = _factorize(K)
        self.factorizations += 1
        return self.factor.solve(np.asarray(B, float))


class ShapeSystem:
    """One round's quadratic ``E(X) = sum_r x_r^T K x_r - 2 b_r^T x_r + const`` (X: (4n, 3)).

    ``E = sum of alpha-weighted`` :func:`~fitting.energies.E_data` ``terms + beta *``
    :func:`~fitting.energies.E_smooth`, with the points and targets of each data term fixed for the
    round. The 3 output coordinates share ``K``, so one factorisation solves all of them.
    """

    def __init__(self, vh, edges_lap, beta, terms, kappa: float = 0.0, regularizer=None,
                 pattern: BlockPattern | None = None):
        """``terms``: list of ``(ids (k,) or (k, c), bary None or (k, c), weights (k,), targets (k, 3))``
        data terms ``w |sum_a b_a A_(i_a) v~_(i_a) - target|^2`` (ids may repeat; the ids of one
        point must be one vertex or the corners of one face). ``kappa``: add ``kappa *
        E_consistency`` over the mesh graph's edges. ``regularizer``: the blocks of ``beta * E_smooth + kappa *
        E_consistency`` if already summed (:class:`BlockPattern`); ``pattern``: the template's
        :class:`BlockPattern` (default: from the Laplacian)."""
        n = len(vh)
        self.n = n
        pattern = pattern if pattern is not None else BlockPattern.from_laplacian(edges_lap)
        if regularizer is None:
            regularizer = beta * pattern.smoothness()
            if kappa > 0:
                regularizer = regularizer + kappa * pattern.consistency(vh)
        at, blocks, rhs_ids, rhs_parts = [], [], [], []
        const = 0.0
        for idx, bary, w, t in terms:
            idx = np.asarray(idx, np.int64)
            if idx.ndim == 1:
                idx = idx[:, None]
                bary = np.ones((len(idx), 1))
            k, c = idx.shape
            V = vh[idx]                                              # (k, c, 4)
            wb = np.asarray(w, float)[:, None] * bary                # (k, c): w b_a
            # all corner pairs (a, b) of every point at once: w b_a b_b v~_a v~_b^T
            pair = (wb[:, :, None] * bary[:, None, :])[:, :, :, None, None]
            blocks.append((pair * V[:, :, None, :, None] * V[:, None, :, None, :]).reshape(-1, 4, 4))
            at.append(pattern.locate(np.repeat(idx, c, axis=1).ravel(), np.tile(idx, (1, c)).ravel()))
            rhs_ids.append(idx.ravel())
            rhs_parts.append((wb[:, :, None, None] * V[:, :, :, None] * t[:, None, None, :]).reshape(-1, 12))
            const += float(np.sum(w * np.einsum("ij,ij->i", t, t)))
        data = regularizer + pattern.sum_blocks(np.concatenate(at), np.concatenate(blocks))
        self.K = pattern.matrix(data)
        # the right-hand side scattered with one bincount (np.add.at is several times slower)
        ids, parts = np.concatenate(rhs_ids), np.concatenate(rhs_parts)
        flat = (ids[:, None] * 12 + np.arange(12)).ravel()
        self.b = np.bincount(flat, weights=parts.ravel(), minlength=12 * n).reshape(4 * n, 3)
        self.const = const

    def energy(self, X: np.ndarray) -> float:
        KX = self.K @ X
        return float(np.sum(X * KX) - 2 * np.sum(self.b * X) + self.const)

    def solve(self) -> np.ndarray:
        return _factorize(self.K).solve(self.b)

    def solve_lbfgs(self, X0: np.ndarray, maxeval: int, ftol_rel: float) -> tuple[np.ndarray, str]:
        def fun(x):
            X = x.reshape(-1, 3)
            KX = self.K @ X
            e = float(np.sum(X * KX) - 2 * np.sum(self.b * X) + self.const)
            return e, (2 * (KX - self.b)).ravel()
        sol = minimize(fun, X0.ravel(), algorithm="LD_LBFGS", maxeval=maxeval, ftol_rel=ftol_rel,
                       xtol_rel=1e-10)
        return sol.x.reshape(-1, 3), sol.status


#: The targets of the dense stage.
TARGETS = ("surface", "point", "plane")


def data_terms(cur: np.ndarray, cur_normals: np.ndarray, faces: np.ndarray, scan_query: SurfaceQuery,
               scan_vertices: np.ndarray, scan_normals: np.ndarray, target: str, alpha: float,
               alpha_scan: float, cos_gate: float, w_area=1.0, trim: bool = False,
               pulling: np.ndarray | None = None, facing: np.ndarray | None = None,
               without_data: np.ndarray | None = None) -> tuple[list, float]:
    """The data terms of one round (both directions) and the fraction of template vertices gated in.

    ``pulling``: the scan vertices of the scan -> template term (indices; None: all of them).

    ``trim``: the trimmed data term: a template vertex whose closest scan point lies on the rim of a
    hole or cut (an open edge) has no data there, so it does not pull (it follows its neighbours
    through the smoothness terms instead of being dragged onto the rim).

    ``facing``: a single view's direction to the camera (3,): template points whose normal faces away
    from it are on the hidden side and have no data in either direction (the back of the shoulders
    otherwise passes the normal gate against the seen top of the shoulders and is pulled onto it).

    ``without_data``: (n,) bool, template vertices the scan is known to lack (a limb past its
    stump): they pull towards no scan point, and no scan point pulls a face of theirs (the scan's other
    parts would drag them onto themselves).

    ``target="surface"``: each template vertex pulled to the closest point of the scan's surface, and
    each scan vertex pulls the closest point of the template's surface (a point inside a face: its
    three vertices share the pull by their barycentric weights); ``"point"``: nearest vertices both
    ways (the paper; snaps template vertices onto scan vertices); ``"plane"``: the nearest scan
    vertex's tangent plane.
    """
    n = len(cur)
    terms = []
    if target == "surface":
        hit = scan_query.closest(cur, rims=trim)
        g = (np.einsum("ij,ij->i", cur_normals, hit.normals) >= cos_gate).astype(float)
        if trim:
            g[hit.on_boundary] = 0.0
        if facing is not None:
            g[cur_normals @ facing < 0.0] = 0.0
        if without_data is not None:
            g[without_data] = 0.0
        terms.append((np.arange(n), None, alpha * g * w_area, hit.points))
    else:
        _, nn = scan_query.tree.query(cur)
        sn = scan_normals[nn]
        g = (np.einsum("ij,ij->i", cur_normals, sn) >= cos_gate).astype(float)
        if trim:
            g[scan_query.open_vertices[nn]] = 0.0
        if facing is not None:
            g[cur_normals @ facing < 0.0] = 0.0
        if without_data is not None:
            g[without_data] = 0.0
        tgt = scan_vertices[nn]
        if target == "plane":
            tgt = cur - sn * np.einsum("ij,ij->i", cur - tgt, sn)[:, None]
        terms.append((np.arange(n), None, alpha * g * w_area, tgt))
    if alpha_scan > 0:  # scan -> template: every (pulling) scan vertex pulls the template towards it
        if pulling is not None:
            scan_vertices, scan_normals = scan_vertices[pulling], scan_normals[pulling]
        w_back = alpha * alpha_scan * (n / len(scan_vertices))
        if target == "surface":
            back = SurfaceQuery(cur, faces, cur_normals).closest(scan_vertices)
            gb = (np.einsum("ij,ij->i", back.normals, scan_normals) >= cos_gate).astype(float)
            if facing is not None:
                gb[back.normals @ facing < 0.0] = 0.0
            if without_data is not None:
                gb[without_data[faces[back.faces]].any(axis=1)] = 0.0
            terms.append((faces[back.faces], back.bary, w_back * gb, scan_vertices))
        else:
            _, back = cKDTree(cur).query(scan_vertices)
            gb = (np.einsum("ij,ij->i", cur_normals[back], scan_normals) >= cos_gate).astype(float)
            if facing is not None:
                gb[cur_normals[back] @ facing < 0.0] = 0.0
            if without_data is not None:
                gb[without_data[back]] = 0.0
            btgt = scan_vertices
            if target == "plane":
                btgt = cur[back] - scan_normals * np.einsum("ij,ij->i", cur[back] - scan_vertices,
                                                            scan_normals)[:, None]
            terms.append((back, None, w_back * gb, btgt))
    return terms, float(g.mean())


#: Defaults of the dense stage, chosen by measurement on FAUST (benchmarks/RESULTS.md, "A faithful
#: fit"): surface targets, E_consistency at KAPPA, and the paper's beta relaxation started lower and
#: halved sooner (the consistency term, not beta, keeps the triangles from folding).
KAPPA = 1.0
#: Each template vertex's pull towards the scan weighed by its share of the surface: the template's
#: face (eyelids, lips, ears) is meshed in 1-mm triangles, and pulled vertex by vertex onto the
#: smoother scan those folds turned over (on 50 FAUST fits 0.94% of all faces flipped, on 5 of them 92%
#: on the head; weighed by area 0.18%, the same correspondence, the fit -> scan distance weighed by
#: area 1.18 -> 0.87 mm; benchmarks/RESULTS.md, fitting, "Session 11 (lead)").
AREA_WEIGHTED = True
BETA_START = 2.0
BETA_MIN = 0.1
STALL = 0.05
MAX_ROUNDS = 10
#: Most scan vertices in the scan -> template term: a larger scan pulls through an even random subsample
#: of this many (a fixed seed: the same fit every run), so the dense stage's cost stops growing with
#: the scan once its vertices are far denser than the template's.
MAX_PULLING, PULLING_SEED = 20000, 0

#: Bounds of the per-edge weight ``(median edge / edge)^2`` of the scale-invariant E_consistency.
EDGE_WEIGHT_RANGE = (0.25, 100.0)


def fit_shape(posed_vertices: np.ndarray, faces: np.ndarray, scan, *, alpha: float = 1.0,
              beta: float = BETA_START, beta_min: float = BETA_MIN, stall: float = STALL,
              max_rounds: int = MAX_ROUNDS,
              normal_angle: float = NORMAL_GATE_DEGREES, landmark_ids: np.ndarray | None = None,
              landmarks: np.ndarray | None = None, gamma=1.0, length_unit: float = 0.01,
              alpha_scan: float = 1.0, method: str = "direct", lbfgs_maxeval: int = 200,
              target: str = "surface", area_weighted: bool = AREA_WEIGHTED,
              kappa: float = KAPPA, scale_invariant: bool = True, cg_rtol: float = CG_RTOL,
              trim: bool = False, max_pulling: int | None = MAX_PULLING, facing: np.ndarray | None = None,
              without_data: np.ndarray | None = None, progress: bool = False) -> ShapeFit:
    """Fit the posed template's detailed shape to a scan.

    Parameters
    ----------
    posed_vertices : (n, 3) template after posture fitting, meters.
    faces : (m, 3) template faces.
    scan : :class:`data_schema.scan.Scan` or ``(vertices, faces)`` in meters.
    alpha, beta : weights of the data and smoothness terms (the paper's 1 and 10; ``beta`` starts at
        :data:`BETA_START` here, see ``kappa``).
    beta_min : the relaxation stops once ``beta`` falls below this.
    stall : ``beta`` is halved when the energy changes by less than this fraction in a round.
    max_rounds : bound on the rounds (closest points re-queried before each).
    normal_angle : the normal gate in degrees.
    landmark_ids, landmarks, gamma : optional landmark term: template vertex ids (14,) and their
        target points (14, 3) on the scan, weight ``gamma`` (a number, or one weight per landmark;
        0 leaves a landmark out).
    length_unit : meters per unit of length in the energy (0.01: centimeters).
    alpha_scan : weight of the scan -> template data term (beyond the paper): each scan vertex pulls
        the template towards it, weighted so that both directions count alike at 1.0. It makes the
        template cover the whole scan instead of only the parts nearest to it; 0 gives the paper's
        energy.
    method : ``"direct"`` (exact sparse solve per round) or ``"lbfgs"`` (NLopt LD_LBFGS per round).
    target : ``"surface"`` (default): closest points of the surfaces both ways, so template vertices
        slide over the scan instead of landing on its vertices; ``"point"``: the paper's nearest
        vertices (snaps and collapses the template: see ``benchmarks/RESULTS.md``); ``"plane"``: the
        nearest scan vertex's tangent plane.
    area_weighted : weight each vertex's data term by its share of the surface (barycentric area
        over the mean) so densely meshed parts do not dominate (:data:`AREA_WEIGHTED`).
    kappa : weight of :func:`~fitting.energies.E_consistency` (0: the paper's energy).
    scale_invariant : weight each edge's consistency by ``(median edge length / its length)^2``, so
        short edges (the face's, the fingers') resist the same relative distortion as long ones.
    lbfgs_maxeval : evaluations per round for ``"lbfgs"``.
    cg_rtol : relative residual at which a round's conjugate gradients stop (``"direct"``).
    trim : the trimmed data term (:func:`data_terms`): no pull towards the rims of the scan's holes
        and cuts, so where the scan has no data the template keeps its own shape.
    max_pulling : at most this many scan vertices (an even random subsample) in the scan -> template
        term (None: all).
    facing : (3,) a single view's unit direction to its camera (:func:`data_terms`), or None.
    without_data : (n,) bool, template vertices the scan is known to lack (:func:`data_terms`), or None.
    """
    if method not in ("direct", "lbfgs"):
        raise ValueError(f"method must be 'direct' or 'lbfgs', got {method!r}")
    if target not in TARGETS:
        raise ValueError(f"target must be one of {TARGETS}, got {target!r}")
    t_start = time.perf_counter()
    pv = np.asarray(posed_vertices, float)
    f = np.asarray(faces, np.int64)
    sv, sf, sn = scan_arrays(scan)
    w_area = 1.0
    if area_weighted:
        va = vertex_areas(pv, f)
        w_area = va / va.mean()
    n = len(pv)
    center = pv.mean(axis=0)
    u = float(length_unit)
    vh = np.concatenate([(pv - center) / u, np.ones((n, 1))], axis=1)
    svu = (sv - center) / u
    query = SurfaceQuery(svu, sf, sn)
    pulling = None
    if max_pulling is not None and len(svu) > max_pulling:
        pulling = np.sort(np.random.default_rng(PULLING_SEED).choice(len(svu), int(max_pulling), replace=False))
    edges = mesh_edges(f)
    lap = _laplacian(n, edges)
    solver = ReusedFactorSolver(rtol=cg_rtol)
    reg, reg_beta = None, None
    edge_w = None
    if scale_invariant:
        # the same relative mismatch costs the same on a 1-mm triangle (face, fingers) as on a 2-cm one
        length = np.linalg.norm(pv[edges[:, 0]] - pv[edges[:, 1]], axis=1)
        edge_w = np.clip((np.median(length) / np.maximum(length, 1e-9)) ** 2, *EDGE_WEIGHT_RANGE)
    pattern = BlockPattern(n, edges)
    smooth = pattern.smoothness()
    consistency = kappa * pattern.consistency(vh, edge_w) if kappa > 0 else np.zeros_like(smooth)
    lm_idx = lm_t = None
    lm_gamma = None
    if landmarks is not None and landmark_ids is not None and np.any(np.asarray(gamma, float) > 0):
        lm_gamma = np.broadcast_to(np.asarray(gamma, float), (len(landmark_ids),))
        used = lm_gamma > 0
        lm_idx = np.asarray(landmark_ids, np.int64)[used]
        lm_t = ((np.asarray(landmarks, float) - center) / u)[used]
        lm_gamma = lm_gamma[used]
    X = np.zeros((n, 4, 3))
    X[:, :3, :] = np.eye(3)                      # A_i = identity
    X = X.reshape(4 * n, 3)
    cos_gate = np.cos(np.radians(normal_angle))
    lacking = None if without_data is None else np.asarray(without_data, bool)
    energies, betas, gated = [], [], []
    t_solve = 0.0
    prev = None
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=max_rounds, desc="shape fit", leave=False)
    for _ in range(max_rounds):
        cur = deformed_points(X, vh, np.arange(n))
        terms, g = data_terms(cur, vertex_normals(cur, f), f, query, svu, sn, target, alpha, alpha_scan,
                              cos_gate, w_area, trim, pulling,
                              None if facing is None else np.asarray(facing, float), lacking)
        if lm_idx is not None:
            terms.append((lm_idx, None, lm_gamma, lm_t))
        if reg_beta != beta:  # the parts are built once; beta only rescales the smoothness
            reg, reg_beta = beta * smooth + consistency, beta
        system = ShapeSystem(vh, lap, beta, terms, regularizer=reg, pattern=pattern)
        t0 = time.perf_counter()
        if method == "direct":
            X = solver.solve(system.K, system.b, X)
        else:
            X, _status = system.solve_lbfgs(X, lbfgs_maxeval, 1e-9)
        t_solve += time.perf_counter() - t0
        e = system.energy(X)
        energies.append(e)
        betas.append(beta)
        gated.append(g)
        if bar is not None:
            bar.update(1)
        beta_next = relax_beta(beta, prev, e, stall)
        if beta_next < beta_min:
            break
        beta = beta_next
        prev = e
    if bar is not None:
        bar.close()
    Xn = X.reshape(n, 4, 3)
    out = deformed_points(X, vh, np.arange(n)) * u + center
    return ShapeFit(vertices=out, affines=np.transpose(Xn, (0, 2, 1)).copy(), energies=energies, betas=betas,
                    gated=gated, method=method,
                    timings={"solve": t_solve, "total": time.perf_counter() - t_start,
                             "factorizations": solver.factorizations, "cg_iterations": solver.iterations},
                    center=center,
                    length_unit=u)


def shape_distance(a: np.ndarray, b: np.ndarray) -> float:
    """The paper's symmetric shape distance between two vertex sets (meters).

    ``d(P0, P1) = mean_i |p0_i - NN_P1(p0_i)| / 2 + mean_j |p1_j - NN_P0(p1_j)| / 2``.
    Accepts arrays (n, 3) or objects with ``.vertices`` (and uses ``b.kdtree`` when ``b`` has one).
    """
    tree_b = getattr(b, "kdtree", None)          # a Scan's own tree, built once per scan
    a = np.asarray(getattr(a, "vertices", a), float)
    b = np.asarray(getattr(b, "vertices", b), float)
    da, _ = (tree_b if tree_b is not None else cKDTree(b)).query(a)
    db, _ = cKDTree(a).query(b)
    return 0.5 * float(da.mean()) + 0.5 * float(db.mean())


__all__ = ["ShapeFit", "fit_shape", "shape_distance", "mesh_edges", "ShapeSystem"]
