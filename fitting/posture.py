"""Posture fitting: the template's skeleton brought to a scan's posture from 14 landmarks.

:func:`initial_skeleton` turns the landmarks into joints and a first parameter vector;
:func:`fit_posture` then minimises, with NLopt,

* ``E_lnd``: mean squared distance between the skinned template landmarks and the landmarks,
* ``E_nn``: mean squared distance between the skinned template vertices and their nearest scan
  vertices, keeping only pairs whose normals differ by at most 110 degrees; nearest neighbours
  (``scipy.spatial.cKDTree``) are re-queried between solver rounds,

under limits (:class:`PostureLimits`): bounds on the scale keep the person's height within
1.40-2.10 m, and a nonlinear inequality keeps the head from facing backwards.

A light regulariser ``lambda * sum_b |q_b - q_b^0|^2`` pulls each bone quaternion towards the
initial skeleton's. It is needed: 14 landmarks (42 equations) cannot determine 72 parameters (the
twist of each limb about its own axis, for instance, is free in ``E_lnd``), and the normalisation
``q / |q|`` leaves every quaternion's length free; the term fixes both (it is minimal along the
length direction at ``|q| = 1``), and at the default weight it moves the fit by well under a
millimetre where the data do determine the posture. The regulariser also keeps each elbow to its
hinge (:func:`fitting.energies.E_hinge`, weight :data:`HINGE_WEIGHT`): a bent arm fits the surface
about as well with the elbow bent sideways and the upper arm turned as with the upper arm turned
right, and without it the fits bent FAUST's elbows 30-60 degrees out of their hinges in four of its
ten postures (``benchmarks/RESULTS.md``). The posture-and-shape stage uses the same regulariser.
"""
from __future__ import annotations

import logging
import time
from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from data_schema.errors import LandmarkError
from data_schema.landmarks import LANDMARK_INDEX as L
from data_schema.landmarks import N_LANDMARKS
from data_schema.scan import vertex_normals
from data_schema.skeleton import BONE_JOINTS, BONE_NAMES, BONE_PARENTS, JOINT_INDEX as J, N_BONES, N_JOINTS

from . import skeleton as sk
from ._nlopt import minimize
from .energies import E_hinge, E_lnd, hinge_frames, normal_gate, skinned_points_energy
from .surface import open_edges, scan_arrays

log = logging.getLogger(__name__)

#: Within this many degrees of the head limit the augmented-Lagrangian solution is polished with SLSQP
#: (which lands on an active constraint exactly; the augmented Lagrangian only approaches it).
HEAD_POLISH_MARGIN_DEGREES = 30.0
#: E_nn stops when fewer template points than this pass the normal gate (no posture information left).
MIN_GATED_POINTS = 10
#: E_nn rounds stop when the energy changes by less than this fraction.
NN_ROUND_TOL = 5e-3

#: Energies are handed to the solvers in cm^2 (meters^2 * 1e4) so that they are O(1).
_E_SCALE = 1e4
_HEAD_BONE = 2

#: For each joint, the landmarks whose affine combination gives it (fitted on the template).
JOINT_LANDMARKS: dict[str, tuple[str, ...]] = {
    "pelvis": ("crotch", "r_shoulder", "l_shoulder", "head"),
    "spine": ("crotch", "r_shoulder", "l_shoulder", "head"),
    "neck": ("crotch", "r_shoulder", "l_shoulder", "head"),
    "head": ("head", "r_shoulder", "l_shoulder", "crotch"),
    "r_hip": ("crotch", "r_shoulder", "l_shoulder", "head"),
    "l_hip": ("crotch", "r_shoulder", "l_shoulder", "head"),
    "r_knee": ("r_knee", "r_heel", "r_toe", "crotch"),
    "l_knee": ("l_knee", "l_heel", "l_toe", "crotch"),
    "r_ankle": ("r_heel", "r_toe", "r_knee", "crotch"),
    "l_ankle": ("l_heel", "l_toe", "l_knee", "crotch"),
    "r_toe": ("r_toe", "r_heel", "r_knee", "crotch"),
    "l_toe": ("l_toe", "l_heel", "l_knee", "crotch"),
    "r_shoulder": ("r_shoulder", "l_shoulder", "crotch", "head"),
    "l_shoulder": ("l_shoulder", "r_shoulder", "crotch", "head"),
    "r_elbow": ("r_elbow", "r_shoulder", "r_hand", "crotch"),
    "l_elbow": ("l_elbow", "l_shoulder", "l_hand", "crotch"),
    "r_hand": ("r_hand", "r_elbow", "r_shoulder", "crotch"),
    "l_hand": ("l_hand", "l_elbow", "l_shoulder", "crotch"),
}
_TORSO_BONES = (0, 1, 3, 7, 11, 14)
#: The elbows as hinges (:func:`fitting.energies.E_hinge`): each forearm bone with its (shoulder, elbow,
#: hand) joints, whose rest bend gives the hinge's axis.
HINGE_BONES = tuple(BONE_NAMES.index(f"{s}_forearm") for s in ("r", "l"))
HINGE_JOINTS = tuple((J[f"{s}_shoulder"], J[f"{s}_elbow"], J[f"{s}_hand"]) for s in ("r", "l"))
#: Weight (cm^2) of E_hinge in every posture fit's regulariser: an elbow 60 degrees out of its hinge
#: costs 0.14 cm^2, what E_nn charges when every template point lies 3.7 mm further off. Stronger
#: weights (3, 10, 30) keep the elbows nearer their hinges but turn the whole arm with them
#: (benchmarks/RESULTS.md).
HINGE_WEIGHT = 1.0
_TORSO_JOINTS = tuple(J[n] for n in ("pelvis", "spine", "neck", "r_hip", "l_hip", "r_shoulder", "l_shoulder"))


def joint_regressor(landmarks: np.ndarray, joints: np.ndarray) -> np.ndarray:
    """The (18, 14) matrix ``C`` with ``joints = C @ landmarks`` for the given template.

    Each row is an affine combination (sums to 1, so it moves with any rotation, scale and
    translation of the landmarks) of the few landmarks named in :data:`JOINT_LANDMARKS`, solved
    (minimum norm) so that the template's own landmarks reproduce its joints.
    """
    lm = np.asarray(landmarks, float)
    jt = np.asarray(joints, float)
    from data_schema.skeleton import JOINT_NAMES

    C = np.zeros((N_JOINTS, N_LANDMARKS))
    for j, name in enumerate(JOINT_NAMES):
        idx = [L[n] for n in JOINT_LANDMARKS[name]]
        A = np.vstack([lm[idx].T, np.ones(len(idx))])      # (4, k)
        b = np.append(jt[j], 1.0)
        c, *_ = np.linalg.lstsq(A, b, rcond=1e-10)
        C[j, idx] = c
    return C


@dataclass(frozen=True)
class PostureLimits:
    """Physical limits of the posture fit.

    height : (min, max) standing height in meters, enforced as bounds on the scale (template
        height times scale). None disables.
    forbid_head_backward : keep the head facing forwards: the angle between the head's front and
        the chest's front stays at most ``max_head_angle`` degrees (a nonlinear inequality).
    """

    height: tuple[float, float] | None = (1.40, 2.10)
    forbid_head_backward: bool = True
    max_head_angle: float = 90.0


#: The limits of the reference paper: standing height 1.40-2.10 m, the head not backwards.
DEFAULT_LIMITS = PostureLimits()


@dataclass(frozen=True)
class InitialSkeleton:
    joints: np.ndarray        # (18, 3) joints on the scan, from the landmarks
    params: np.ndarray        # (72,) the deformation taking the template skeleton close to them
    regressor: np.ndarray     # (18, 14) joints = regressor @ landmarks


@dataclass(frozen=True, eq=False)
class PostureFit:
    """Result of :func:`fit_posture` (all lengths in meters, in the scan's frame)."""

    params: np.ndarray                  # (72,)
    vertices: np.ndarray                # (n, 3) skinned template vertices
    joints: np.ndarray                  # (18, 3) posed joints
    initial: InitialSkeleton
    energies: dict                      # stage -> list of energies (m^2, mean per point) after each round
    active_constraints: tuple           # names of the limits active at the end
    height: float                       # fitted standing height (template height * scale), m
    head_angle: float                   # degrees between head front and chest front
    timings: dict                       # seconds per stage
    nevals: dict                        # objective evaluations per stage
    status: dict                        # NLopt result per stage (last round)


def _as_landmarks(landmarks) -> np.ndarray:
    lm = np.asarray(landmarks, dtype=float)
    if lm.shape != (N_LANDMARKS, 3) or not np.all(np.isfinite(lm)):
        raise LandmarkError(f"need ({N_LANDMARKS}, 3) finite landmark coordinates in meters, got shape {lm.shape}")
    return lm


#: Signs of ``(w, x, y, z)^2`` in ``|q|^2 R_zz(q)``.
_RZZ_SIGNS = np.array([1.0, -1.0, -1.0, 1.0])


def _head_cos(x: np.ndarray) -> tuple[float, np.ndarray]:
    """cos of the angle between the head's front and its parent's (chest) front, with gradient.

    The front is +z, so the cosine is ``R_zz = (w^2 - x^2 - y^2 + z^2) / |q|^2`` of the head's
    quaternion; written out because the solvers call it at every evaluation.
    """
    sl = sk.quat_slice(_HEAD_BONE)
    q = x[sl]
    n2 = float(q @ q)
    c = float(_RZZ_SIGNS @ (q * q)) / n2
    g = np.zeros(sk.N_PARAMS)
    g[sl] = 2.0 * q * (_RZZ_SIGNS - c) / n2
    return c, g


def head_angle(params: np.ndarray) -> float:
    """Degrees between the head's front and the chest's front for a parameter vector."""
    return float(np.degrees(np.arccos(np.clip(_head_cos(np.asarray(params, float))[0], -1, 1))))


def scale_bounds(template, limits: PostureLimits) -> tuple[float, float]:
    if limits.height is None:
        return 1e-3, 1e3
    h = template.height
    return limits.height[0] / h, limits.height[1] / h


def initial_skeleton(template, landmarks, limits: PostureLimits = DEFAULT_LIMITS) -> InitialSkeleton:
    """Joints from the landmarks and the parameters taking the template's skeleton onto them.

    The joints are affine combinations of the landmarks (:func:`joint_regressor`, fitted on the
    template). The scale is the ratio of torso bone lengths (clipped to the height limits); the
    root rotation and translation align the torso joints (Kabsch); every other bone is given the
    smallest rotation, relative to its parent, that points it along its initial joint direction.
    """
    lm = _as_landmarks(landmarks)
    JT = np.asarray(template.joints, float)
    C = joint_regressor(template.landmarks, JT)
    JP = C @ lm
    len_t = sum(np.linalg.norm(JT[t] - JT[h]) for h, t in (BONE_JOINTS[b] for b in _TORSO_BONES))
    len_p = sum(np.linalg.norm(JP[t] - JP[h]) for h, t in (BONE_JOINTS[b] for b in _TORSO_BONES))
    lo, hi = scale_bounds(template, limits)
    s = float(np.clip(len_p / max(len_t, 1e-12), lo, hi))
    idx = list(_TORSO_JOINTS)
    A = JT[idx] - JT[idx].mean(0)
    B = JP[idx] - JP[idx].mean(0)
    U, _, Vt = np.linalg.svd(B.T @ A)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(U @ Vt))])
    R0 = U @ D @ Vt
    c = JT[sk.ROOT_JOINT]
    t = JP[idx].mean(0) - c - s * R0 @ (JT[idx].mean(0) - c)
    x = sk.identity_params()
    x[sk.quat_slice(0)] = sk.matrix_to_quat(R0)
    x[sk.SCALE_INDEX] = s
    x[sk.TRANSLATION_SLICE] = t
    Rg = np.empty((N_BONES, 3, 3))
    Rg[0] = R0
    for b in range(1, N_BONES):
        h, tl = BONE_JOINTS[b]
        Rp = Rg[BONE_PARENTS[b]]
        d_t = JT[tl] - JT[h]
        d_p = JP[tl] - JP[h]
        if np.linalg.norm(d_t) < 1e-9 or np.linalg.norm(d_p) < 1e-9:
            Rb = np.eye(3)
        else:
            Rb = sk.rotation_between(d_t, Rp.T @ d_p)
        q = sk.matrix_to_quat(Rb)
        x[sk.quat_slice(b)] = q
        Rg[b] = Rp @ sk.quat_to_matrix(q)
    if limits.forbid_head_backward:  # the head bone's own direction rarely needs twist: keep it legal
        cos, _ = _head_cos(x)
        if cos < np.cos(np.radians(limits.max_head_angle)):
            x[sk.quat_slice(_HEAD_BONE)] = (1.0, 0.0, 0.0, 0.0)
    return InitialSkeleton(joints=JP, params=x, regressor=C)


class _PostureProblem:
    """Energy of a parameter vector against fixed targets, with analytic gradient."""

    def __init__(self, template, x_ref, reg, hinge_weight: float = HINGE_WEIGHT):
        self.JT = np.asarray(template.joints, float)
        self.x_ref = x_ref
        self.reg = reg
        self.qidx = sk.QUAT_INDEX[1:].ravel()
        self.hinge_weight = hinge_weight
        frames = [hinge_frames(self.JT, [joints]) for joints in HINGE_JOINTS]   # empty where no rest bend
        self.hinge_idx = sk.QUAT_INDEX[[b for b, f in zip(HINGE_BONES, frames) if len(f)]]
        self.hinge_frames = np.concatenate(frames)

    def regularizer(self, x):
        d = x[self.qidx] - self.x_ref[self.qidx]
        q0 = x[sk.quat_slice(0)]
        n0 = float(q0 @ q0) - 1.0
        g = np.zeros_like(x)
        g[self.qidx] = 2 * self.reg * d
        g[sk.quat_slice(0)] = 4 * self.reg * n0 * q0
        e = self.reg * (float(d @ d) + n0 * n0)
        if self.hinge_weight > 0 and len(self.hinge_idx):
            eh, gh = E_hinge(x[self.hinge_idx], self.hinge_frames)
            e += self.hinge_weight * eh
            g[self.hinge_idx] += self.hinge_weight * gh
        return e, g

    def energy(self, x, terms):
        """``terms``: list of (points :class:`~fitting.skeleton.SkinnedPoints`, targets (k, 3), weight per
        point (k,))."""
        G_dG = sk.forward_kinematics(x, self.JT, jacobian=True)
        e, g = self.regularizer(x)
        for points, target, c in terms:
            et, gt = skinned_points_energy(x, self.JT, points, target, c, G_dG)
            e += _E_SCALE * et
            g = g + _E_SCALE * gt
        return e, g


#: Bounds of the raw quaternion components and of the translation (meters) in the solvers.
QUATERNION_BOUND = 2.0
TRANSLATION_BOUND = 1e3


def solver_limits(limits: PostureLimits) -> tuple[np.ndarray, np.ndarray, list]:
    """Lower and upper bounds (72,) of the skeleton parameters (scale unbounded: set it from the
    height limits) and the head-not-backwards inequality ``c(x) <= 0`` with its gradient."""
    lo = np.full(sk.N_PARAMS, -QUATERNION_BOUND)
    hi = np.full(sk.N_PARAMS, QUATERNION_BOUND)
    lo[sk.TRANSLATION_SLICE], hi[sk.TRANSLATION_SLICE] = -TRANSLATION_BOUND, TRANSLATION_BOUND
    lo[sk.SCALE_INDEX], hi[sk.SCALE_INDEX] = 1e-3, 1e3
    cons = []
    if limits.forbid_head_backward:
        cmin = float(np.cos(np.radians(limits.max_head_angle)))

        def head_con(xx):
            c, g = _head_cos(xx)
            return cmin - c, -g
        cons.append(head_con)
    return lo, hi, cons


def fit_posture(template, scan, landmarks, limits: PostureLimits = DEFAULT_LIMITS, *,
                initial: InitialSkeleton | None = None, algorithm: str = "AUGLAG:LD_LBFGS",
                landmark_maxeval: int = 300, nn_rounds: int = 8, nn_maxeval: int = 60,
                ftol_rel: float = 1e-6, normal_angle: float = 110.0, nn_landmark_weight: float = 0.1,
                max_points: int = 4000, regularizer: float = 1.0, landmark_weight=1.0, trim: bool = False,
                without_data: np.ndarray | None = None, hinge_weight: float = HINGE_WEIGHT,
                progress: bool = False) -> PostureFit:
    """Fit the template's skeleton posture to a scan.

    Parameters
    ----------
    template : :class:`data_schema.template.Template` (meters).
    scan : :class:`data_schema.scan.Scan`, or a tuple ``(vertices, faces)`` in meters.
    landmarks : (14, 3) landmarks on the scan, meters, canonical order.
    limits : height bounds and the head constraint.
    initial : start from this initial skeleton instead of :func:`initial_skeleton`.
    algorithm : NLopt algorithm: ``"AUGLAG:LD_LBFGS"`` (augmented Lagrangian for the head constraint
        around quasi-Newton LBFGS, the default: faster and lower energies than ``"LD_SLSQP"`` here),
        ``"LD_SLSQP"``, ``"LD_MMA"``...; algorithms without constraint support are wrapped in AUGLAG.
    landmark_maxeval : evaluations for the ``E_lnd`` stage.
    nn_rounds, nn_maxeval : rounds of ``E_nn`` (nearest neighbours re-queried before each) and the
        evaluations per round; rounds stop early when the energy changes by less than 0.5%.
    ftol_rel : NLopt relative tolerance on the energy.
    normal_angle : the normal gate in degrees (pairs whose normals differ more are dropped).
    nn_landmark_weight : weight of ``E_lnd`` kept during the ``E_nn`` stage (0: the paper's pure ``E_nn``).
    max_points : template vertices used in ``E_nn`` (an even subsample; all of them if fewer).
    regularizer : ``lambda`` (cm^2 per squared quaternion difference) of the pull towards the
        initial skeleton's bone rotations.
    landmark_weight : a number, or one weight per landmark, of its share of ``E_lnd`` (0 leaves out a
        landmark the scan lacks; it then only helps to place the initial skeleton).
    trim : leave out of ``E_nn`` the template points whose nearest scan vertex is on the rim of a
        hole or cut (the scan has no data there).
    without_data : (n,) bool, the template vertices the scan is known to lack (a limb past its
        stump): left out of ``E_nn``, so that the nearest scan points do not drag them onto other parts.
    hinge_weight : weight (cm^2) of :func:`fitting.energies.E_hinge` on the elbows (0: ball joints).
    progress : show a tqdm bar over the rounds.
    """
    t_start = time.perf_counter()
    lm = _as_landmarks(landmarks)
    lm_w = np.broadcast_to(np.asarray(landmark_weight, float), (N_LANDMARKS,))
    if not np.any(lm_w > 0):
        raise ValueError("fit_posture needs at least one landmark of positive weight")
    sv, sf, sn = scan_arrays(scan)
    timings, energies, nevals, status = {}, {}, {}, {}
    init = initial if initial is not None else initial_skeleton(template, lm, limits)
    timings["initial"] = time.perf_counter() - t_start
    x = init.params.copy()
    TV = np.asarray(template.vertices, float)
    TW = np.asarray(template.weights, float)
    TF = np.asarray(template.faces, np.int64)
    lid = np.asarray(template.landmark_ids)
    prob = _PostureProblem(template, init.params, regularizer, hinge_weight)

    lo, hi, cons = solver_limits(limits)
    lo[sk.SCALE_INDEX], hi[sk.SCALE_INDEX] = scale_bounds(template, limits)

    lm_term = (sk.SkinnedPoints(TV[lid], TW[lid]), lm, lm_w / N_LANDMARKS)

    def solve(fun, x0, maxeval):
        sol = minimize(fun, x0, lower=lo, upper=hi, inequalities=cons, algorithm=algorithm,
                       maxeval=maxeval, ftol_rel=ftol_rel)
        near_limit = limits.max_head_angle - HEAD_POLISH_MARGIN_DEGREES
        if cons and algorithm != "LD_SLSQP" and max(head_angle(x0), head_angle(sol.x)) > near_limit:
            # The head limit is (nearly) active: an augmented Lagrangian only approaches the
            # boundary from inside; SLSQP lands on it exactly. Polish from the best x.
            pol = minimize(fun, sol.x, lower=lo, upper=hi, inequalities=cons, algorithm="LD_SLSQP",
                           maxeval=maxeval, ftol_rel=ftol_rel)
            if pol.f <= sol.f:
                return type(sol)(x=pol.x, f=pol.f, status=sol.status + "+slsqp:" + pol.status,
                                 nevals=sol.nevals + pol.nevals)
        return sol

    # Stage 1: landmarks.
    t0 = time.perf_counter()
    sol = solve(lambda xx: prob.energy(xx, [lm_term]), x, landmark_maxeval)
    x = sol.x
    e_lnd = E_lnd(x, template, lm)[0]
    energies["landmarks"] = [e_lnd]
    nevals["landmarks"], status["landmarks"] = sol.nevals, sol.status
    timings["landmarks"] = time.perf_counter() - t0

    # Stage 2: nearest neighbours, re-queried between rounds.
    t0 = time.perf_counter()
    tree = getattr(scan, "kdtree", None)   # a Scan's own tree, shared by all its options' fits
    if tree is None:
        tree = cKDTree(sv)
    rim = np.zeros(len(sv), bool)
    if trim:
        rim[open_edges(sf).ravel()] = True
    step = max(1, int(np.ceil(len(TV) / max_points))) if max_points else 1
    sub = np.arange(0, len(TV), step)
    if without_data is not None:
        sub = sub[~np.asarray(without_data, bool)[sub]]
    energies["nearest"] = []
    nevals["nearest"] = 0
    prev = None
    rounds = range(nn_rounds)
    if progress:
        from tqdm import tqdm
        rounds = tqdm(rounds, desc="posture E_nn", leave=False)
    for _ in rounds:
        G = sk.forward_kinematics(x, prob.JT)
        posed = sk.skin(TV, TW, G)
        pn = vertex_normals(posed, TF)[sub]
        _, nn = tree.query(posed[sub])
        keep = normal_gate(pn, sn[nn], normal_angle)
        if trim:  # no data where the nearest scan vertex is on the rim of a hole or cut
            keep &= ~rim[nn]
        if keep.sum() < MIN_GATED_POINTS:
            log.warning("posture: only %d template points pass the normal gate; stopping E_nn", keep.sum())
            break
        k = sub[keep]
        terms = [(sk.SkinnedPoints(TV[k], TW[k]), sv[nn[keep]], np.full(len(k), 1.0 / len(k)))]
        if nn_landmark_weight > 0:
            terms.append((lm_term[0], lm_term[1], lm_term[2] * nn_landmark_weight))
        sol = solve(lambda xx, terms=terms: prob.energy(xx, terms), x, nn_maxeval)
        x = sol.x
        nevals["nearest"] += sol.nevals
        status["nearest"] = sol.status
        r = terms[0][0].points(sk.forward_kinematics(x, prob.JT)) - terms[0][1]
        e = float(np.mean(np.einsum("ij,ij->i", r, r)))
        energies["nearest"].append(e)
        if prev is not None and abs(prev - e) <= NN_ROUND_TOL * prev:
            break
        prev = e
    timings["nearest"] = time.perf_counter() - t0

    G = sk.forward_kinematics(x, prob.JT)
    posed = sk.skin(TV, TW, G)
    active = []
    smin, smax = scale_bounds(template, limits)
    if limits.height is not None:
        if x[sk.SCALE_INDEX] <= smin * (1 + 1e-6):
            active.append("height_min")
        if x[sk.SCALE_INDEX] >= smax * (1 - 1e-6):
            active.append("height_max")
    ang = head_angle(x)
    if limits.forbid_head_backward and ang >= limits.max_head_angle - 0.5:
        active.append("head_backward")
    timings["total"] = time.perf_counter() - t_start
    return PostureFit(params=x, vertices=posed, joints=sk.posed_joints(x, prob.JT, G), initial=init,
                      energies=energies, active_constraints=tuple(active),
                      height=float(x[sk.SCALE_INDEX] * template.height), head_angle=ang, timings=timings,
                      nevals=nevals, status=status)


def skin_template(template, params: np.ndarray) -> np.ndarray:
    """The template's vertices (n, 3) deformed by a parameter vector."""
    G = sk.forward_kinematics(params, template.joints)
    return sk.skin(template.vertices, template.weights, G)


__all__ = ["HINGE_WEIGHT", "PostureLimits", "PostureFit", "InitialSkeleton", "initial_skeleton", "fit_posture",
           "joint_regressor", "head_angle", "skin_template", "scale_bounds", "JOINT_LANDMARKS"]
