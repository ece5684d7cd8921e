"""Rest-posing: a fitted body put back into its template's rest posture by inverting the skinning.

Pure numpy/scipy functions in the style of smplx's ``lbs.py``, on the skeleton of
:mod:`fitting.skeleton` (72 parameters, 17 bones, linear blend skinning ``v'_i = A_i [v_i; 1]``
with the per-vertex blended transform ``A_i = sum_b W_ib G_b``).

A fitted template (``fitted.ply`` of a result) is the skinned rest body plus what the dense stage
added beyond the skinned posture. Rest-posing every vertex through the inverse of its own blended
transform, ``v_i = A_i^-1 (v'_i)``, undoes the posture and keeps the shape, dense detail included:
the same person gives the same rest body in every posture (up to the fit's errors).

* :func:`blended_transforms` -- ``A_i`` (n, 3, 4) from weights and bone transforms;
* :func:`unpose` -- the inverse skinning of given points (the exact inverse of
  :func:`fitting.skeleton.skin` for the same transforms);
* :func:`fit_skeleton` -- the 72 parameters that best skin a rest body onto a posed one (least
  squares), for results whose final skeleton is not stored;
* :func:`rest_params` -- the rest posture of a fitted posture: the root's rotation and translation
  and the bones' turns removed, the root's uniform scale (the body's size) and, optionally, the
  turns of bones that are rigid in a real body kept;
* :func:`rest_pose` -- a posed body through the inverse of its skinning into that rest posture.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import least_squares

from . import skeleton as sk

#: Weight of the unit-norm residual of each quaternion beside the vertex residuals (meters): the
#: norm of a quaternion does not change its rotation, so without it the least-squares problem has
#: 17 flat directions.
QUATERNION_NORM_WEIGHT = 1.0
#: Weight (meters of root-mean-square vertex distance per unit of quaternion distance) pulling each bone's
#: rotation relative to its parent towards none. Several skeletons skin a body almost equally well (a
#: hip bone turned 45 degrees about its own axis with the thigh turned back leaves the leg where it
#: was); the least-turned one is chosen, because rest-posing through a strongly turned blend inflates
#: the surface it blends.
ROTATION_REGULARIZER = 0.0005
#: Vertices (an even subsample) the skeleton is fitted to.
MAX_POINTS = 3000
_IDENTITY_QUATERNION = np.array([1.0, 0.0, 0.0, 0.0])
#: Weight of the tie between mirror bones' turns (see :func:`fit_skeleton`), like
#: :data:`ROTATION_REGULARIZER`. Strong enough to make the tie nearly exact (a larger weight changes
#: nothing): a raised knee pulls its hip bone's turn, and a looser tie lets the two hip joints sit
#: differently, which varies the rest body's stature across postures (benchmarks/RESULTS.md).
MIRROR_WEIGHT = 0.5
#: The mirror image across x = 0 of the rotation of quaternion (w, x, y, z) is (w, x, -y, -z).
_MIRROR = np.array([1.0, 1.0, -1.0, -1.0])
#: A blended transform whose determinant is below this (relative to ``s^3``) is not inverted:
#: linear blending of two bones turned by nearly 180 degrees relative to each other can collapse it.
MIN_RELATIVE_DETERMINANT = 1e-6


def blended_transforms(weights: np.ndarray, G: np.ndarray) -> np.ndarray:
    """Per-vertex blended transforms ``A_i = sum_b W_ib G_b``.

    Parameters
    ----------
    weights : (n, 17) skinning weights (rows sum to 1).
    G : (17, 3, 4) global bone transforms (rest -> posed), :func:`fitting.skeleton.forward_kinematics`.

    Returns
    -------
    (n, 3, 4) affine transforms.
    """
    return np.einsum("nb,bij->nij", np.asarray(weights, float), np.asarray(G, float))


def unpose(points: np.ndarray, weights: np.ndarray, G: np.ndarray) -> np.ndarray:
    """Inverse linear blend skinning: each point through the inverse of its blended transform.

    Parameters
    ----------
    points : (n, 3) posed points (e.g. a fitted template's vertices), meters.
    weights : (n, 17) the skinning weights of those points.
    G : (17, 3, 4) the bone transforms that posed them.

    Returns
    -------
    (n, 3) points in the rest posture (the template's rest frame, at the root's scale 1).

    Raises
    ------
    ValueError : if a blended transform is (nearly) singular.
    """
    A = blended_transforms(weights, G)
    M, t = A[:, :, :3], A[:, :, 3]
    det = np.linalg.det(M)
    scale3 = np.abs(np.linalg.det(np.asarray(G, float)[0, :, :3]))
    if np.any(det <= MIN_RELATIVE_DETERMINANT * scale3):
        raise ValueError(f"{int(np.sum(det <= MIN_RELATIVE_DETERMINANT * scale3))} blended transforms are singular")
    return np.linalg.solve(M, (np.asarray(points, float) - t)[:, :, None])[:, :, 0]


@dataclass(frozen=True, eq=False)
class SkeletonFit:
    """Result of :func:`fit_skeleton`."""

    params: np.ndarray   # (72,) skeleton parameters, quaternions normalised
    rms: float           # root mean square distance skinned rest body -> posed body, meters
    nfev: int            # residual evaluations


def _normalised(params: np.ndarray) -> np.ndarray:
    x = np.array(params, float)
    q = x[sk.QUAT_INDEX]
    x[sk.QUAT_INDEX] = q / np.linalg.norm(q, axis=1, keepdims=True)
    return x


def fit_skeleton(posed: np.ndarray, rest_vertices: np.ndarray, rest_joints: np.ndarray, weights: np.ndarray,
                 params0: np.ndarray | None = None, max_nfev: int = 50,
                 regularizer: float = ROTATION_REGULARIZER, max_points: int | None = MAX_POINTS,
                 mirror_pairs=(), mirror_weight: float = MIRROR_WEIGHT) -> SkeletonFit:
    """The skeleton parameters that skin ``rest_vertices`` closest to ``posed`` (least squares).

    Minimises ``mean_i |skin(v_i, W_i, FK(x, J)) - p_i|^2 + lambda^2 sum_b |q_b - 1|^2`` over the 72
    parameters ``x`` (trust-region least squares, scipy ``least_squares``, exact Jacobian from
    :func:`fitting.skeleton.skin_jacobian`), plus ``|q_b|^2 - 1`` for every quaternion (their norm is
    free otherwise); ``q_b - 1``: each non-root bone's quaternion minus the identity.

    Parameters
    ----------
    posed : (n, 3) the posed body in the template's topology, meters.
    rest_vertices : (n, 3) its rest body (the template's, or a shape-space body).
    rest_joints : (18, 3) the joints of that rest body.
    weights : (n, 17) skinning weights.
    params0 : (72,) start (e.g. a stored posture fit); default: the rest pose at the posed body's
        centroid.
    max_nfev : most residual evaluations.
    regularizer : weight of the pull of each bone's turn towards none (:data:`ROTATION_REGULARIZER`).
    mirror_pairs : pairs of bones (right, left) whose turns are tied to be mirror images of each
        other (across the template's x = 0 plane), for bones that are symmetric in a real body and do
        not move by themselves (the pelvis's hip bones).
    mirror_weight : weight of that tie, like ``regularizer``.
    max_points : fit an even subsample of at most this many vertices (None: all); the reported
        ``rms`` is over all vertices.

    Returns
    -------
    :class:`SkeletonFit`.
    """
    P = np.asarray(posed, float)
    V = np.asarray(rest_vertices, float)
    J = np.asarray(rest_joints, float)
    W = np.asarray(weights, float)
    if params0 is None:
        params0 = sk.identity_params()
        params0[sk.TRANSLATION_SLICE] = P.mean(0) - V.mean(0)
    x0 = _normalised(params0)
    # The full body is evaluated only at the end: 72 parameters are fixed by a few thousand points.
    ids = np.arange(len(P)) if max_points is None or len(P) <= max_points else \
        np.linspace(0, len(P) - 1, int(max_points)).round().astype(np.int64)
    Pf, Vf, Wf = P[ids], V[ids], W[ids]
    pairs = [(int(a), int(b)) for a, b in mirror_pairs]
    root_n = np.sqrt(len(ids))  # vertex residuals as a root mean square, whatever the subsample

    def residuals(x):
        G = sk.forward_kinematics(x, J)
        r = (sk.skin(Vf, Wf, G) - Pf) / root_n
        q = x[sk.QUAT_INDEX]
        tie = [mirror_weight * (q[a] - _MIRROR * q[b]) for a, b in pairs]
        return np.concatenate([r.ravel(), QUATERNION_NORM_WEIGHT * (np.sum(q * q, axis=1) - 1.0),
                               regularizer * (q[1:] - _IDENTITY_QUATERNION).ravel(), *tie])

    def jacobian(x):
        _, dG = sk.forward_kinematics(x, J, jacobian=True)
        Jv = sk.skin_jacobian(Vf, Wf, dG).reshape(-1, sk.N_PARAMS) / root_n
        Jq = np.zeros((sk.N_BONES, sk.N_PARAMS))
        rows = np.repeat(np.arange(sk.N_BONES), 4)
        Jq[rows, sk.QUAT_INDEX.ravel()] = 2.0 * QUATERNION_NORM_WEIGHT * x[sk.QUAT_INDEX].ravel()
        Jr = np.zeros((4 * (sk.N_BONES - 1), sk.N_PARAMS))
        Jr[np.arange(len(Jr)), sk.QUAT_INDEX[1:].ravel()] = regularizer
        Jm = np.zeros((4 * len(pairs), sk.N_PARAMS))
        for k, (a, b) in enumerate(pairs):
            Jm[4 * k + np.arange(4), sk.QUAT_INDEX[a]] = mirror_weight
            Jm[4 * k + np.arange(4), sk.QUAT_INDEX[b]] = -mirror_weight * _MIRROR
        return np.vstack([Jv, Jq, Jr, Jm])

    sol = least_squares(residuals, x0, jac=jacobian, method="trf", x_scale="jac", max_nfev=max_nfev)
    x = _normalised(sol.x)
    rms = float(np.sqrt(np.mean(np.sum((sk.skin(V, W, sk.forward_kinematics(x, J)) - P) ** 2, axis=1))))
    return SkeletonFit(params=x, rms=rms, nfev=int(sol.nfev))


def rest_params(params: np.ndarray, keep_bones=(), keep_scale: bool = True) -> np.ndarray:
    """The parameters of the rest posture that corresponds to a fitted posture.

    Every bone turned back to its rest direction, the root's rotation and translation removed, except
    the bones in ``keep_bones``: they keep their fitted turn relative to their parent (for bones that
    are rigid in a real body, e.g. the pelvis's hip bones, whose fitted turn is shape, not posture),
    and their children still point in their rest directions.

    Parameters
    ----------
    params : (72,) fitted parameters.
    keep_bones : bone indices (1..16) whose turn relative to their parent is kept.
    keep_scale : keep the root's uniform scale (the body at its own size), else scale 1.

    Returns
    -------
    (72,) parameters.
    """
    from data_schema.skeleton import BONE_PARENTS

    x = _normalised(params)
    keep = {int(b) for b in keep_bones}
    if 0 in keep:
        raise ValueError("the root bone's turn is the posture's; it cannot be kept")
    R = sk.quat_to_matrix(sk.quaternions(x))
    glob = np.empty_like(R)
    glob[0] = np.eye(3)
    out = sk.identity_params()
    out[sk.SCALE_INDEX] = x[sk.SCALE_INDEX] if keep_scale else 1.0
    for b in range(1, sk.N_BONES):
        parent = glob[BONE_PARENTS[b]]
        glob[b] = parent @ R[b] if b in keep else np.eye(3)
        out[sk.QUAT_INDEX[b]] = sk.matrix_to_quat(parent.T @ glob[b])
    return out


def rest_pose(posed: np.ndarray, weights: np.ndarray, rest_joints: np.ndarray, params: np.ndarray,
              keep_bones=(), keep_scale: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """A posed body (template topology) put back into the template's rest posture.

    Each vertex goes through the inverse of its blended posing transform and then through its
    blended transform of the rest posture (:func:`rest_params`): ``v_i = A^rest_i A_i^-1 p_i``. For
    a body that is exactly a skinned rest body this gives that body skinned in the rest posture
    (the rest body itself when nothing is kept and the scale is 1); what the dense stage added
    beyond the skinned posture is carried along.

    Parameters
    ----------
    posed : (n, 3) posed vertices (a fitted template, dense detail included), meters.
    weights : (n, 17) the template's skinning weights.
    rest_joints : (18, 3) the rest joints the parameters act on.
    params : (72,) the skeleton parameters that posed the body.
    keep_bones : bones whose fitted turn relative to their parent is kept (see :func:`rest_params`).
    keep_scale : keep the root's uniform scale ``s`` (the body at its own size, scaled about the
        rest pelvis joint); else the body at the template's scale.

    Returns
    -------
    vertices : (n, 3) the body in the rest posture, in the template's rest frame (pelvis on the rest
        pelvis joint), meters.
    joints : (18, 3) the joints of that posture.
    """
    J = np.asarray(rest_joints, float)
    unposed = unpose(posed, weights, sk.forward_kinematics(params, J))
    target = rest_params(params, keep_bones, keep_scale)
    G = sk.forward_kinematics(target, J)
    return sk.skin(unposed, weights, G), sk.posed_joints(target, J, G)


__all__ = ["SkeletonFit", "blended_transforms", "fit_skeleton", "rest_params", "rest_pose", "unpose"]
