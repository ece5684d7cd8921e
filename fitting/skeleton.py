"""The 72-parameter skeleton deformation: forward kinematics, linear blend skinning, gradients.

Pure, batched numpy functions in the style of smplx's ``lbs.py``.

Parameters (``N_PARAMS = 72``), after the reference paper (8 + 4 * 16):

=========  ==========================================================================
slice      meaning
=========  ==========================================================================
``0:4``    root quaternion ``(w, x, y, z)`` of bone 0 (pelvis -> spine)
``4``      uniform scale ``s``
``5:8``    translation ``t`` (meters) of the root joint (the pelvis)
``8+4(b-1) : 8+4b``  quaternion of bone ``b`` (1..16) relative to its parent bone
=========  ==========================================================================

Quaternions are normalised inside (``q / |q|``), so any non-zero 4-vector is a rotation and
gradients are taken through the normalisation. Bone ``b`` rotates about its head joint
``BONE_JOINTS[b][0]`` (rest position). The global 3x4 transform of each bone maps rest points to
posed points:

* root: ``G_0 x = s R_0 (x - c) + c + t`` with ``c`` the rest pelvis joint;
* bone b with parent p: ``G_b x = G_p (j_b + R_b (x - j_b))`` with ``j_b`` its rest head joint.

With identity quaternions, ``s = 1`` and ``t = 0`` every ``G_b`` is exactly the identity, so the
rest mesh is reproduced exactly. Skinned points are ``v'_i = sum_b W_ib G_b [v_i; 1]``.
"""
from __future__ import annotations

import numpy as np

from data_schema.skeleton import BONE_JOINTS, BONE_PARENTS, JOINT_PARENTS, N_BONES, N_JOINTS

N_PARAMS = 8 + 4 * (N_BONES - 1)
SCALE_INDEX = 4
TRANSLATION_SLICE = slice(5, 8)
ROOT_JOINT = BONE_JOINTS[0][0]


def quat_slice(bone: int) -> slice:
    """The slice of the parameter vector holding bone ``bone``'s quaternion."""
    if bone == 0:
        return slice(0, 4)
    return slice(8 + 4 * (bone - 1), 8 + 4 * bone)


#: Index array (17, 4) of each bone's quaternion in the parameter vector.
QUAT_INDEX = np.array([np.arange(N_PARAMS)[quat_slice(b)] for b in range(N_BONES)])


def identity_params() -> np.ndarray:
    """The parameters of the rest pose (identity quaternions, scale 1, no translation)."""
    x = np.zeros(N_PARAMS)
    x[QUAT_INDEX[:, 0]] = 1.0
    x[SCALE_INDEX] = 1.0
    return x


def quaternions(params: np.ndarray) -> np.ndarray:
    """(17, 4) raw (not normalised) quaternions of the bones."""
    return np.asarray(params, dtype=float)[QUAT_INDEX]


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of quaternions (..., 4) ``(w, x, y, z)``, normalised inside."""
    return quat_to_matrix_grad(q)[0]


def quat_to_matrix_grad(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation matrices of ``q / |q|`` and their derivatives w.r.t. the raw ``q``.

    Returns ``R (..., 3, 3)`` and ``dR (..., 4, 3, 3)`` with ``dR[..., k] = dR / dq_k``.
    Uses ``R = U(q) / |q|^2`` with ``U`` the homogeneous quadratic form of the rotation matrix.
    """
    q = np.asarray(q, dtype=float)
    w, x, y, z = np.moveaxis(q, -1, 0)
    n2 = w * w + x * x + y * y + z * z
    if np.any(n2 <= 1e-300):
        raise ValueError("zero quaternion")
    U = np.stack([
        np.stack([w * w + x * x - y * y - z * z, 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), w * w - x * x + y * y - z * z, 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z], -1),
    ], -2)
    dU = 2 * np.stack([
        np.stack([np.stack([w, -z, y], -1), np.stack([z, w, -x], -1), np.stack([-y, x, w], -1)], -2),
        np.stack([np.stack([x, y, z], -1), np.stack([y, -x, -w], -1), np.stack([z, w, -x], -1)], -2),
        np.stack([np.stack([-y, x, w], -1), np.stack([x, y, z], -1), np.stack([-w, z, -y], -1)], -2),
        np.stack([np.stack([-z, -w, x], -1), np.stack([w, -z, y], -1), np.stack([x, y, z], -1)], -2),
    ], -3)
    n2e = n2[..., None, None]
    R = U / n2e
    dR = (dU - 2 * q[..., :, None, None] * R[..., None, :, :]) / n2e[..., None, :, :]
    return R, dR


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternion ``(w, x, y, z)`` (w >= 0) of a rotation matrix (3, 3)."""
    R = np.asarray(R, dtype=float)
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = np.array([0.25 * s, (R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s])
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(max(1.0 + R[i, i] - R[j, j] - R[k, k], 1e-300))
        q = np.empty(4)
        q[1 + i] = 0.25 * s
        q[0] = (R[k, j] - R[j, k]) / s
        q[1 + j] = (R[j, i] + R[i, j]) / s
        q[1 + k] = (R[k, i] + R[i, k]) / s
    q /= np.linalg.norm(q)
    return q if q[0] >= 0 else -q


def rotation_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """The smallest rotation (3, 3) turning direction ``a`` onto direction ``b``."""
    a = np.asarray(a, float) / max(np.linalg.norm(a), 1e-300)
    b = np.asarray(b, float) / max(np.linalg.norm(b), 1e-300)
    v = np.cross(a, b)
    c = float(np.dot(a, b))
    if c < -1 + 1e-12:  # opposite: turn half way round any axis perpendicular to a
        axis = np.cross(a, [1.0, 0, 0])
        if np.linalg.norm(axis) < 1e-6:
            axis = np.cross(a, [0, 1.0, 0])
        axis /= np.linalg.norm(axis)
        return 2 * np.outer(axis, axis) - np.eye(3)
    vx = np.array([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])
    return np.eye(3) + vx + vx @ vx / (1.0 + c)


def _homogeneous(R: np.ndarray, t: np.ndarray) -> np.ndarray:
    T = np.zeros(R.shape[:-2] + (4, 4))
    T[..., :3, :3] = R
    T[..., :3, 3] = t
    T[..., 3, 3] = 1.0
    return T


def forward_kinematics(params: np.ndarray, joints: np.ndarray, jacobian: bool = False):
    """Global bone transforms of a parameter vector.

    Parameters
    ----------
    params : (72,) deformation parameters.
    joints : (18, 3) rest joint positions of the template.
    jacobian : also return the derivatives of the transforms w.r.t. the parameters.

    Returns
    -------
    G : (17, 3, 4) global transforms (rest -> posed) of the bones.
    dG : (72, 17, 3, 4), only if ``jacobian``: ``dG[k, b] = dG_b / dparams_k``.
    """
    x = np.asarray(params, dtype=float)
    J = np.asarray(joints, dtype=float)
    R, dR = quat_to_matrix_grad(quaternions(x))          # (17,3,3), (17,4,3,3)
    s = x[SCALE_INDEX]
    t = x[TRANSLATION_SLICE]
    c = J[ROOT_JOINT]
    heads = J[[h for h, _ in BONE_JOINTS]]                # (17,3)
    # Local transforms L_b = [R_b | j_b - R_b j_b] (bone 0: the scaled root transform).
    L = _homogeneous(R, heads - np.einsum("bij,bj->bi", R, heads))
    L[0, :3, :3] = s * R[0]
    L[0, :3, 3] = c + t - s * R[0] @ c
    G = np.empty((N_BONES, 4, 4))
    G[0] = L[0]
    for b in range(1, N_BONES):
        G[b] = G[BONE_PARENTS[b]] @ L[b]
    if not jacobian:
        return G[:, :3, :]
    # dL: derivative of each bone's local transform w.r.t. its own parameters.
    dG = np.zeros((N_PARAMS, N_BONES, 4, 4))
    dL_own = np.zeros((N_BONES, 4, 4, 4))                 # per bone, per quaternion component
    dL_own[:, :, :3, :3] = dR
    dL_own[:, :, :3, 3] = -np.einsum("bkij,bj->bki", dR, heads)
    dL_own[0, :, :3, :3] = s * dR[0]
    dL_own[0, :, :3, 3] = -s * np.einsum("kij,j->ki", dR[0], c)
    for k in range(4):
        dG[QUAT_INDEX[0, k], 0] = dL_own[0, k]
    dG[SCALE_INDEX, 0, :3, :3] = R[0]
    dG[SCALE_INDEX, 0, :3, 3] = -R[0] @ c
    for k in range(3):
        dG[TRANSLATION_SLICE.start + k, 0, k, 3] = 1.0
    for b in range(1, N_BONES):
        p = BONE_PARENTS[b]
        dG[:, b] = dG[:, p] @ L[b]                          # parent's parameters, carried down
        for k in range(4):
            dG[QUAT_INDEX[b, k], b] += G[p] @ dL_own[b, k]  # the bone's own quaternion
    return G[:, :3, :], dG[:, :, :3, :]


def skin(vertices: np.ndarray, weights: np.ndarray, G: np.ndarray) -> np.ndarray:
    """Linear blend skinning: ``v'_i = sum_b W_ib G_b [v_i; 1]``.

    vertices (n, 3), weights (n, 17), G (17, 3, 4) -> (n, 3).
    """
    v = np.asarray(vertices, dtype=float)
    A = np.einsum("nb,bij->nij", weights, G)              # per-vertex blended 3x4
    return np.einsum("nij,nj->ni", A[:, :, :3], v) + A[:, :, 3]


def skin_jacobian(vertices: np.ndarray, weights: np.ndarray, dG: np.ndarray) -> np.ndarray:
    """Derivatives of the skinned points w.r.t. the 72 parameters: (n, 3, 72)."""
    v = np.asarray(vertices, dtype=float)
    vh = np.concatenate([v, np.ones((len(v), 1))], axis=1)
    return np.einsum("nb,kbij,nj->nik", weights, dG, vh, optimize=True)


def skin_energy_gradient(vertices: np.ndarray, weights: np.ndarray, dG: np.ndarray,
                         residuals: np.ndarray) -> np.ndarray:
    """Gradient of ``sum_i |r_i|^2`` for residuals ``r_i = v'_i - target_i`` (targets fixed).

    Uses ``dE/dx_k = 2 sum_b <dG_b/dx_k, M_b>`` with ``M_b = sum_i W_ib r_i [v_i; 1]^T``, so the
    cost is linear in the number of vertices and no (n, 3, 72) Jacobian is formed. For a weighted
    energy ``sum_i c_i |r_i|^2`` pass ``c_i * r_i`` as the residuals.
    """
    v = np.asarray(vertices, dtype=float)
    vh = np.concatenate([v, np.ones((len(v), 1))], axis=1)
    M = np.einsum("nb,ni,nj->bij", weights, residuals, vh, optimize=True)   # (17,3,4)
    return 2.0 * np.einsum("kbij,bij->k", dG, M, optimize=True)


def posed_joints(params: np.ndarray, joints: np.ndarray, G: np.ndarray | None = None) -> np.ndarray:
    """(18, 3) joint positions after the deformation (each joint moves with the bone it heads,
    or, for end joints, with the bone it ends)."""
    J = np.asarray(joints, dtype=float)
    if G is None:
        G = forward_kinematics(params, J)
    out = np.empty_like(J)
    owner = {}
    for b, (h, t) in enumerate(BONE_JOINTS):
        owner.setdefault(h, b)
    for b, (h, t) in enumerate(BONE_JOINTS):
        owner.setdefault(t, b)
    for j in range(N_JOINTS):
        b = owner[j]
        out[j] = G[b, :, :3] @ J[j] + G[b, :, 3]
    return out


def global_rotations(params: np.ndarray) -> np.ndarray:
    """(17, 3, 3) global rotation of each bone (scale removed)."""
    R = quat_to_matrix(quaternions(params))
    out = np.empty_like(R)
    out[0] = R[0]
    for b in range(1, N_BONES):
        out[b] = out[BONE_PARENTS[b]] @ R[b]
    return out


__all__ = [
    "N_PARAMS", "SCALE_INDEX", "TRANSLATION_SLICE", "QUAT_INDEX", "quat_slice", "identity_params",
    "quaternions", "quat_to_matrix", "quat_to_matrix_grad", "matrix_to_quat", "rotation_between",
    "forward_kinematics", "skin", "skin_jacobian", "skin_energy_gradient", "posed_joints",
    "global_rotations", "JOINT_PARENTS",
]
