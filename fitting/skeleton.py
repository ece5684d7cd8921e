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
#: (17,) the head joint of each bone (the joint it rotates about).
HEAD_JOINTS = np.array([h for h, _ in BONE_JOINTS])


def quat_slice(bone: int) -> slice:
    """The slice of the parameter vector holding bone ``bone``'s quaternion."""
    if bone == 0:
        return slice(0, 4)
    return slice(8 + 4 * (bone - 1), 8 + 4 * bone)


#: Index array (17, 4) of each bone's quaternion in the parameter vector.
QUAT_INDEX = np.array([np.arange(N_PARAMS)[quat_slice(b)] for b in range(N_BONES)])


def _param_subtree() -> tuple[np.ndarray, np.ndarray]:
    """Per parameter, the bone it belongs to (72,) (scale and translation: the root) and the bones its
    change moves (72, 17) as 0/1: that bone and all its descendants."""
    owner = np.zeros(N_PARAMS, np.int64)
    owner[QUAT_INDEX] = np.arange(N_BONES)[:, None]
    moves = np.zeros((N_BONES, N_BONES))
    for b in range(N_BONES):
        a = b
        while a >= 0:
            moves[a, b] = 1.0
            a = BONE_PARENTS[a]
    return owner, moves[owner]


_PARAM_BONE, _PARAM_SUBTREE = _param_subtree()


def _depth_levels() -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    """The non-root bones grouped by depth below the root, each group with its parents."""
    depth = [0] * N_BONES
    for b in range(1, N_BONES):       # bones are listed parents first
        depth[b] = depth[BONE_PARENTS[b]] + 1
    levels = []
    for d in range(1, max(depth) + 1):
        bones = np.array([b for b in range(N_BONES) if depth[b] == d])
        levels.append((bones, np.array([BONE_PARENTS[b] for b in bones])))
    return tuple(levels)


_DEPTH_LEVELS = _depth_levels()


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


def _rotation_form() -> np.ndarray:
    """The symmetric tensor ``F (4, 4, 3, 3)`` with ``sum_kl q_k q_l F[k, l] = |q|^2 R(q)``.

    Each entry of the (unnormalised) rotation matrix of ``q = (w, x, y, z)`` is a quadratic form in
    ``q``; holding the forms as one tensor turns the matrices and their derivatives for all bones into
    two small matrix products.
    """
    F = np.zeros((4, 4, 3, 3))
    w, x, y, z = range(4)
    diagonal = {0: ((w, 1), (x, 1), (y, -1), (z, -1)), 1: ((w, 1), (x, -1), (y, 1), (z, -1)),
                2: ((w, 1), (x, -1), (y, -1), (z, 1))}
    for i, terms in diagonal.items():
        for k, sign in terms:
            F[k, k, i, i] = sign
    # off-diagonal entries: 2 (a b +- c d)
    off = {(0, 1): ((x, y, 1), (w, z, -1)), (0, 2): ((x, z, 1), (w, y, 1)),
           (1, 0): ((x, y, 1), (w, z, 1)), (1, 2): ((y, z, 1), (w, x, -1)),
           (2, 0): ((x, z, 1), (w, y, -1)), (2, 1): ((y, z, 1), (w, x, 1))}
    for (i, j), terms in off.items():
        for a, b, sign in terms:
            F[a, b, i, j] = F[b, a, i, j] = sign
    return F


#: ``dU/dq (4, 36)``: the derivative of ``|q|^2 R(q)`` is ``2 F q``, linear in ``q``.
_DU = (2.0 * _rotation_form()).reshape(4, 4 * 9)


def quat_to_matrix_grad(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rotation matrices of ``q / |q|`` and their derivatives w.r.t. the raw ``q``.

    Returns ``R (..., 3, 3)`` and ``dR (..., 4, 3, 3)`` with ``dR[..., k] = dR / dq_k``.
    Uses ``R = U(q) / |q|^2`` with ``U`` the homogeneous quadratic form of the rotation matrix
    (:func:`_rotation_form`), so ``dU/dq_k`` is linear in ``q`` and ``U = q . dU / 2``.
    """
    q = np.asarray(q, dtype=float)
    n2 = np.einsum("...k,...k->...", q, q)
    if np.any(n2 <= 1e-300):
        raise ValueError("zero quaternion")
    dU = (q @ _DU).reshape(q.shape[:-1] + (4, 3, 3))
    U = 0.5 * np.einsum("...k,...kij->...ij", q, dU)
    R = U / n2[..., None, None]
    dR = (dU - 2 * q[..., :, None, None] * R[..., None, :, :]) / n2[..., None, None, None]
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
    heads = J[HEAD_JOINTS]                                # (17,3)
    # Local transforms L_b = [R_b | j_b - R_b j_b] (bone 0: the scaled root transform).
    L = _homogeneous(R, heads - np.einsum("bij,bj->bi", R, heads))
    L[0, :3, :3] = s * R[0]
    L[0, :3, 3] = c + t - s * R[0] @ c
    G = np.empty((N_BONES, 4, 4))
    G[0] = L[0]
    for bones, parents in _DEPTH_LEVELS:                  # a level's bones at once: their parents are done
        G[bones] = G[parents] @ L[bones]
    if not jacobian:
        return G[:, :3, :]
    # A parameter k of bone a moves every bone b of a's subtree alike: G_b = G_p(a) L_a (G_a^-1 G_b),
    # so dG_b/dk = S_k G_b with the spatial derivative S_k = G_p(a) dL_a/dk G_a^-1. One batched
    # product over (parameter, bone) pairs replaces carrying the derivatives down the chain bone by
    # bone (a Python loop of 16 small products per evaluation, the posture fit's largest cost).
    dL = np.zeros((N_PARAMS, 4, 4))                       # derivative of the owner bone's local transform
    dL[QUAT_INDEX, :3, :3] = dR
    dL[QUAT_INDEX, :3, 3] = -np.einsum("bkij,bj->bki", dR, heads)
    dL[QUAT_INDEX[0], :3, :3] = s * dR[0]
    dL[QUAT_INDEX[0], :3, 3] = -s * np.einsum("kij,j->ki", dR[0], c)
    dL[SCALE_INDEX, :3, :3] = R[0]
    dL[SCALE_INDEX, :3, 3] = -R[0] @ c
    for k in range(3):
        dL[TRANSLATION_SLICE.start + k, k, 3] = 1.0
    parent_G = np.concatenate([np.eye(4)[None], G[list(BONE_PARENTS[1:])]])    # G_p(a), identity above the root
    # G_a = [s Q | t] with Q a rotation (the root's scale s carried down), so G_a^-1 = [Q^T/s | -Q^T t/s]
    G_inv = np.zeros_like(G)
    A_inv = G[:, :3, :3].transpose(0, 2, 1) / (s * s)
    G_inv[:, :3, :3] = A_inv
    G_inv[:, :3, 3] = -np.einsum("bij,bj->bi", A_inv, G[:, :3, 3])
    G_inv[:, 3, 3] = 1.0
    owner = _PARAM_BONE
    S = parent_G[owner, :3, :] @ dL @ G_inv[owner]        # (72, 3, 4): its last row is zero
    # all (parameter, bone) products as one matrix product: (72 * 3, 4) @ (4, 17 * 4)
    dG = (S.reshape(-1, 4) @ G.transpose(1, 0, 2).reshape(4, -1)).reshape(N_PARAMS, 3, N_BONES, 4)
    # (72, 17, 3, 4) in C order: the gradients flatten it without a copy
    dG = np.multiply(dG.transpose(0, 2, 1, 3), _PARAM_SUBTREE[:, :, None, None],
                     out=np.empty((N_PARAMS, N_BONES, 3, 4)))
    return G[:, :3, :], dG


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


class SkinnedPoints:
    """Fixed rest points and skinning weights, prepared once for many skinnings.

    The solvers skin the same points (a subsample of the template, its landmarks) hundreds of times
    with changing bone transforms. Skinning is linear in the transforms:
    ``v'_i = sum_(b,j) W_ib [v_i; 1]_j G_b[:, j]``, so the products ``W_ib [v_i; 1]_j`` are kept as a
    sparse ``(n, 17 * 4)`` matrix (at most a few bones weigh on each point) and each skinning, and each
    energy gradient, is one sparse product (about a tenth of the dense einsum's time).

    Parameters
    ----------
    vertices : (n, 3) rest positions.
    weights : (n, 17) skinning weights.
    """

    def __init__(self, vertices: np.ndarray, weights: np.ndarray):
        from scipy.sparse import csr_matrix

        v = np.asarray(vertices, dtype=float)
        w = np.asarray(weights, dtype=float)
        vh = np.concatenate([v, np.ones((len(v), 1))], axis=1)
        self.basis_ = csr_matrix((w[:, :, None] * vh[:, None, :]).reshape(len(v), N_BONES * 4))
        self.basis_t_ = self.basis_.T.tocsr()

    def __len__(self) -> int:
        return self.basis_.shape[0]

    def points(self, G: np.ndarray) -> np.ndarray:
        """Skinned points (n, 3) for global transforms G (17, 3, 4); equals :func:`skin`."""
        return self.basis_ @ np.asarray(G).transpose(0, 2, 1).reshape(N_BONES * 4, 3)

    def energy_gradient(self, dG: np.ndarray, residuals: np.ndarray) -> np.ndarray:
        """Gradient (72,) of ``sum_i |r_i|^2`` for residuals (n, 3); equals :func:`skin_energy_gradient`."""
        M = (self.basis_t_ @ np.asarray(residuals, float)).reshape(N_BONES, 4, 3).transpose(0, 2, 1)
        return 2.0 * np.asarray(dG).reshape(len(dG), -1) @ M.ravel()


def posed_joints(params: np.ndarray, joints: np.ndarray, G: np.ndarray | None = None) -> np.ndarray:
    """(18, 3) joint positions after the deformation (each joint moves with the bone it heads,
    or, for end joints, with the bone it ends)."""
    J = np.asarray(joints, dtype=float)
    if G is None:
        G = forward_kinematics(params, J)
    out = np.empty_like(J)
    owner = {}
    for b, (h, _) in enumerate(BONE_JOINTS):
        owner.setdefault(h, b)
    for b, (_, t) in enumerate(BONE_JOINTS):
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
    "forward_kinematics", "skin", "skin_jacobian", "skin_energy_gradient", "SkinnedPoints", "posed_joints",
    "global_rotations", "JOINT_PARENTS",
]
