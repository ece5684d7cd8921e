"""The posture-and-shape stage: skeleton parameters and shape-space coefficients fitted together.

Between the posture fit (the template's own rest shape, :mod:`fitting.posture`) and the dense fit
(:mod:`fitting.shape`): the rest body becomes ``V(beta) = mean + sum_c beta_c U_c`` and the joints
``J(beta)`` likewise (a :class:`data_schema.shape_space.ShapeSpace`, learned from the synthetic
population), skinned with the template's weights. NLopt minimises, over ``z = (x (72), beta (k))``,

* ``E_surface``: mean squared distance of skinned template vertices to the closest points of the
  scan's surface, gated by the 110-degree normal test (targets fixed per round);
* ``E_cover``: the same from a subsample of scan vertices to their nearest skinned template vertex,
  so the body cannot shrink inside the scan;
* ``landmark_weight * E_lnd`` and the posture regulariser of :mod:`fitting.posture`;
* ``prior * |beta|^2`` (coefficients are in standard deviations),

under the same limits: ``|beta_c| <= bound`` (3 standard deviations), standing height
``s * h(beta)`` within 1.40-2.10 m, the head not facing backwards. The dense stage then only fits
what the shape space cannot express.

Gradients are exact: the skinned points depend on ``beta`` through the rest vertices (linear) and the
joints; the global bone transforms are affine-linear in the joint positions for fixed rotations, so
``dG/dbeta_c = G(x, J + U^J_c) - G(x, J)`` holds exactly.
"""
from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from data_schema.scan import vertex_normals

from . import skeleton as sk
from ._nlopt import minimize
from .head import search_head
from .energies import NORMAL_GATE_DEGREES, normal_gate, skinned_points_energy
from .posture import (_E_SCALE, DEFAULT_LIMITS, HINGE_WEIGHT, PostureFit, PostureLimits, _as_landmarks, _PostureProblem,
                      MIN_GATED_POINTS, head_angle,
                      solver_limits)
from .surface import SurfaceQuery, scan_arrays

#: Standard deviations allowed for each shape coefficient.
COEFFICIENT_BOUND = 3.0
#: Weight (cm^2 per squared standard deviation) of the pull of the coefficients towards the mean body.
SHAPE_PRIOR = 0.01
#: Weight of E_lnd beside the surface terms (the landmarks only anchor; the surfaces decide).
LANDMARK_WEIGHT = 0.1
#: Weight of the scan -> template term relative to the template -> scan term.
COVER_WEIGHT = 1.0
#: Rounds of closest-point targets (re-queried between rounds) and evaluations per round.
ROUNDS = 12
MAXEVAL = 60
#: Points of each surface term (even subsamples): half as many cost accuracy in some postures
#: (benchmarks/RESULTS.md, "Ten seconds a scan").
MAX_POINTS = 3000
#: Rounds stop when the energy changes by less than this fraction.
ROUND_TOL = 5e-3
#: Regulariser of the bone quaternions towards the posture fit's (as in :func:`fitting.fit_posture`).
POSTURE_REGULARIZER = 1.0


@dataclass(frozen=True, eq=False)
class PostureShapeFit:
    """Result of :func:`fit_posture_shape` (lengths in meters, the scan's frame)."""

    params: np.ndarray            # (72,) skeleton parameters
    coefficients: np.ndarray      # (k,) shape coefficients, standard deviations
    vertices: np.ndarray          # (n, 3) posed shaped template
    rest_vertices: np.ndarray     # (n, 3) the shaped body in the rest posture
    rest_joints: np.ndarray       # (18, 3)
    joints: np.ndarray            # (18, 3) posed joints
    height: float                 # standing height of the fitted body, m
    head_angle: float
    active_constraints: tuple
    energies: list                # energy (m^2 per point, surface terms) after each round
    timings: dict
    nevals: int
    head: dict | None = None      # the head search's outcome (:func:`fitting.head.search_head`)

    def summary(self) -> dict:
        return {"coefficients": [round(float(b), 4) for b in self.coefficients], "height_m": round(self.height, 4),
                "head_angle_deg": round(self.head_angle, 2), "active_constraints": list(self.active_constraints),
                "rounds": len(self.energies), "nevals": int(self.nevals),
                **({"head_turn_deg": self.head["turn_deg"] if self.head["kept"] else [0.0, 0.0, 0.0]}
                   if self.head else {}),
                "seconds": round(float(self.timings.get("total", 0.0)), 3)}


class ShapedSkeleton:
    """Skinning of the shape space's body and its exact linearisation in the coefficients."""

    def __init__(self, template, space, k: int):
        self.weights = np.asarray(template.weights, float)
        self.mean_v = np.asarray(space.mean_vertices, float)
        self.mean_j = np.asarray(space.mean_joints, float)
        self.U = np.asarray(space.vertex_components[:k], float)          # (k, n, 3)
        self.UJ = np.asarray(space.joint_components[:k], float)          # (k, 18, 3)
        self.k = k
        top, bottom = int(np.argmax(self.mean_v[:, 1])), int(np.argmin(self.mean_v[:, 1]))
        self.top, self.bottom = top, bottom

    def rest(self, beta):
        return (self.mean_v + np.tensordot(beta, self.U, axes=1), self.mean_j + np.tensordot(beta, self.UJ, axes=1))

    def rest_height(self, beta) -> tuple[float, np.ndarray]:
        """Standing height of the rest body (head top minus lowest foot vertex, along +y) and its gradient."""
        g = self.U[:, self.top, 1] - self.U[:, self.bottom, 1]
        h = self.mean_v[self.top, 1] - self.mean_v[self.bottom, 1] + float(beta @ g)
        return h, g

    def linearised(self, x, beta, ids):
        """Skinned points (m, 3) of vertex ids at ``(x, beta)`` and their derivatives (m, 3, k) w.r.t. beta."""
        V, J = self.rest(beta)
        G = sk.forward_kinematics(x, J)
        v, w = V[ids], self.weights[ids]
        A = np.einsum("nb,bij->nij", w, G)
        p = np.einsum("nij,nj->ni", A[:, :, :3], v) + A[:, :, 3]
        D = np.matmul(A[:, :, :3], self.U[:, ids].transpose(1, 2, 0))     # the rest vertices move
        points = sk.SkinnedPoints(v, w)
        for ci in range(self.k):                                          # the joints move
            D[:, :, ci] += points.points(sk.forward_kinematics(x, J + self.UJ[ci]) - G)
        return p, D

    def posed(self, z):
        x, beta = z[: sk.N_PARAMS], z[sk.N_PARAMS:]
        V, J = self.rest(beta)
        G = sk.forward_kinematics(x, J)
        return sk.skin(V, self.weights, G), V, J, G


def fit_posture_shape(template, space, scan, landmarks, posture: PostureFit | None = None,
                      limits: PostureLimits = DEFAULT_LIMITS, *, n_components: int | None = None,
                      bound: float = COEFFICIENT_BOUND, prior: float = SHAPE_PRIOR,
                      landmark_weight=LANDMARK_WEIGHT, cover_weight: float = COVER_WEIGHT,
                      rounds: int = ROUNDS, maxeval: int = MAXEVAL, max_points: int = MAX_POINTS,
                      normal_angle: float = NORMAL_GATE_DEGREES, regularizer: float = POSTURE_REGULARIZER,
                      algorithm: str = "AUGLAG:LD_LBFGS", trim: bool = False,
                      without_data: np.ndarray | None = None, head_search: bool = True,
                      hinge_weight: float = HINGE_WEIGHT) -> PostureShapeFit:
    """Fit skeleton and shape coefficients together (see the module docstring).

    Each round re-queries the closest points, then minimises the same energy over the skeleton
    (NLopt, the shape fixed; the scale bounded so that the shaped body's height stays within the
    limits) and over the coefficients (the posture fixed: the skinned points are then linear in the
    coefficients up to a small cross term, so a bounded linear least-squares step, Gauss-Newton,
    scipy's ``lsq_linear``, solves it exactly).

    Parameters
    ----------
    template : :class:`data_schema.template.Template` (meters); its weights skin the shape space.
    space : :class:`data_schema.shape_space.ShapeSpace` of this template.
    scan : :class:`data_schema.scan.Scan` or ``(vertices, faces)`` in meters.
    landmarks : (14, 3) landmarks on the scan, meters.
    posture : the posture fit to start from (:func:`fitting.fit_posture`; required).
    limits : height bounds and the head constraint (as in :func:`fitting.fit_posture`).
    n_components : shape components used (default all of the space).
    bound : each coefficient within ``[-bound, bound]`` standard deviations.
    prior : weight of ``|beta|^2`` (cm^2 per squared standard deviation).
    landmark_weight, cover_weight : weights of E_lnd (a number, or one weight per landmark: a
        landmark known to be precise may pull harder) and of the scan -> template term.
    rounds, maxeval : rounds of closest-point targets and NLopt evaluations per round.
    max_points : template (and scan) points per surface term.
    head_search : after the rounds, turn the head bone to where the head lies closest to the scan
        (:func:`fitting.head.search_head`): the closest points leave a turned head turned.
    trim : drop template points whose closest scan point lies on the rim of a hole or cut (no data
        there; :func:`fitting.shape.data_terms`).
    without_data : (n,) bool, template vertices the scan is known to lack (:func:`fitting.fit_posture`):
        they neither pull nor are pulled by scan points.
    hinge_weight : weight of the elbows' hinge term (as in :func:`fitting.fit_posture`).
    """
    from scipy.optimize import lsq_linear

    t_start = time.perf_counter()
    if len(space.mean_vertices) != len(template.vertices):
        raise ValueError(f"the shape space has {len(space.mean_vertices)} vertices, the template "
                         f"{len(template.vertices)}: it was built for another template")
    if posture is None:
        raise ValueError("fit_posture_shape starts from a posture fit: pass posture=fit_posture(...)")
    lm = _as_landmarks(landmarks)
    sv, sf, sn = scan_arrays(scan)
    k = space.n_components if n_components is None else int(min(n_components, space.n_components))
    model = ShapedSkeleton(template, space, k)
    faces = np.asarray(template.faces, np.int64)
    n = len(template.vertices)
    lid = np.asarray(template.landmark_ids)
    lm_w = np.broadcast_to(np.asarray(landmark_weight, float), (len(lid),))
    query = SurfaceQuery(sv, sf, sn)
    sub = np.arange(0, n, max(1, int(np.ceil(n / max_points))))
    lacking = np.zeros(n, bool) if without_data is None else np.asarray(without_data, bool)
    sub = sub[~lacking[sub]]
    scan_sub = np.arange(0, len(sv), max(1, int(np.ceil(len(sv) / max_points))))
    x_ref = np.asarray(posture.params, float)
    x = x_ref.copy()
    beta = np.zeros(k)
    # the posture fit scaled the template; keep the same height for the mean body to start
    h0, _ = model.rest_height(beta)
    x[sk.SCALE_INDEX] *= float(template.height) / h0

    regularizer_ = _PostureProblem(template, x_ref, regularizer, hinge_weight).regularizer
    lo, hi, cons = solver_limits(limits)

    energies, nevals = [], 0
    cos_gate = np.cos(np.radians(normal_angle))
    prev = None
    for _ in range(rounds):
        posed, V, J, _ = model.posed(np.concatenate([x, beta]))
        pn = vertex_normals(posed, faces)
        hit = query.closest(posed[sub], rims=trim)
        keep = normal_gate(pn[sub], hit.normals, normal_angle)
        if trim:
            keep &= ~hit.on_boundary
        _, back = cKDTree(posed).query(sv[scan_sub])
        keep_b = (np.einsum("ij,ij->i", pn[back], sn[scan_sub]) >= cos_gate) & ~lacking[back]
        if keep.sum() < MIN_GATED_POINTS:
            break
        ids = np.concatenate([sub[keep], back[keep_b], lid])
        tgt = np.concatenate([hit.points[keep], sv[scan_sub][keep_b], lm])
        c = np.concatenate([np.full(int(keep.sum()), _E_SCALE / keep.sum()),
                            np.full(int(keep_b.sum()), _E_SCALE * cover_weight / max(int(keep_b.sum()), 1)),
                            _E_SCALE * lm_w / len(lid)])
        # the skeleton, shape fixed
        pts = sk.SkinnedPoints(V[ids], model.weights[ids])

        def fun(xx, J=J, pts=pts, tgt=tgt, c=c):
            e, g = skinned_points_energy(xx, J, pts, tgt, c)
            er, gr = regularizer_(xx)
            return e + er, g + gr
        h, _ = model.rest_height(beta)
        if limits.height is not None:
            lo[sk.SCALE_INDEX], hi[sk.SCALE_INDEX] = limits.height[0] / h, limits.height[1] / h
        else:
            lo[sk.SCALE_INDEX], hi[sk.SCALE_INDEX] = 1e-3, 1e3
        x = np.clip(x, lo, hi)
        sol = minimize(fun, x, lower=lo, upper=hi, inequalities=cons, algorithm=algorithm, maxeval=maxeval,
                       ftol_rel=1e-6)
        x = sol.x
        nevals += sol.nevals
        # the shape, skeleton fixed: Gauss-Newton on the (nearly linear) coefficients, bounded
        for _gn in range(2):
            p0, Dm = model.linearised(x, beta, ids)
            w = np.sqrt(np.repeat(c, 3))
            A = np.vstack([w[:, None] * Dm.reshape(-1, k), np.sqrt(prior) * np.eye(k)])
            b = np.concatenate([w * (tgt - p0).ravel() + w * (Dm.reshape(-1, k) @ beta), np.zeros(k)])
            beta = lsq_linear(A, b, bounds=(-bound, bound)).x
        if limits.height is not None:  # keep the height legal for the new shape
            h, _ = model.rest_height(beta)
            x[sk.SCALE_INDEX] = float(np.clip(x[sk.SCALE_INDEX], limits.height[0] / h, limits.height[1] / h))
        e = (fun(x)[0] + prior * float(beta @ beta)) / _E_SCALE
        energies.append(e)
        if prev is not None and abs(prev - e) <= ROUND_TOL * prev:
            break
        prev = e
    head = None
    if head_search:
        _, V, J, _ = model.posed(np.concatenate([x, beta]))
        max_angle = limits.max_head_angle if limits.forbid_head_backward else None
        x, head = search_head(x, V, J, model.weights, faces, sv, sn, tree=getattr(scan, "kdtree", None),
                              max_angle=max_angle)
    z = np.concatenate([x, beta])
    posed, V, J, G = model.posed(z)
    h, _ = model.rest_height(beta)
    height = float(x[sk.SCALE_INDEX] * h)
    active = []
    if limits.height is not None:
        if height <= limits.height[0] * (1 + 1e-4):
            active.append("height_min")
        if height >= limits.height[1] * (1 - 1e-4):
            active.append("height_max")
    ang = head_angle(x)
    if limits.forbid_head_backward and ang >= limits.max_head_angle - 0.5:
        active.append("head_backward")
    active += [f"shape_bound_{i}" for i in np.flatnonzero(np.abs(beta) >= bound * (1 - 1e-3))]
    return PostureShapeFit(params=x, coefficients=beta, vertices=posed, rest_vertices=V, rest_joints=J,
                           joints=sk.posed_joints(x, J, G), height=height, head_angle=ang,
                           active_constraints=tuple(active), energies=energies,
                           timings={"total": time.perf_counter() - t_start}, nevals=nevals, head=head)


__all__ = ["PostureShapeFit", "ShapedSkeleton", "fit_posture_shape", "COEFFICIENT_BOUND", "SHAPE_PRIOR"]
