"""The energy terms of the fit, one function each, as in the reference paper (Wuhrer, Shu, Xi).

Posture (skeleton parameters ``x``, 72 values, :mod:`fitting.skeleton`):

* :func:`E_lnd`: mean squared distance of the skinned template landmarks to the scan's landmarks;
* :func:`E_nn`: mean squared distance of skinned template vertices to their targets on the scan,
  over the pairs that pass the normal gate;
* :func:`normal_gate`: the paper's 110-degree test on the normals of a pair;
* :func:`E_hinge` (ours): a hinge joint's (the elbow's) rotation out of its hinge plane, beyond a
  free angle; :func:`hinge_frames` gives each hinge's axes from the rest skeleton.

Shape (a 3x4 affine ``A_i`` per template vertex, stored as ``X (4n, 3)`` with ``X[4i:4i+4, r]`` the
``r``-th row of ``A_i``; ``v~_i`` the homogeneous posed vertex, ``vh (n, 4)``):

* :func:`E_data`: ``sum_k w_k |sum_a b_ka A_(i_ka) v~_(i_ka) - t_k|^2``: points of the deformed
  template (a vertex, ``b = (1)``, or a point inside a face with barycentric weights ``b``) pulled to
  targets. It is the paper's data term (template vertex -> scan), our scan -> template term (a point of
  the template's surface -> scan vertex) and the landmark term (:func:`E_landmarks`) alike;
* :func:`E_smooth`: ``sum_(i,j) in edges |A_i - A_j|_F^2``;
* :func:`E_consistency` (ours): neighbouring affines agree on the displacement of their shared
  vertices, which keeps the template's triangles from flipping or collapsing;
* :func:`relax_beta`: the paper's schedule: ``beta`` halved whenever the energy stalls.

Each returns ``(energy, gradient)``; ``tests/fitting/test_energies.py`` checks every gradient against
finite differences. :class:`fitting.shape.ShapeSystem` assembles the same terms into one sparse
quadratic per round and is checked to give the same energy.
"""
from __future__ import annotations

import numpy as np

from . import skeleton as sk

#: The paper's normal gate: a pair counts when its normals differ by at most this (degrees).
NORMAL_GATE_DEGREES = 110.0


def normal_gate(normals_a: np.ndarray, normals_b: np.ndarray, max_angle: float = NORMAL_GATE_DEGREES) -> np.ndarray:
    """True where unit normals (k, 3) differ by at most ``max_angle`` degrees."""
    return np.einsum("ij,ij->i", normals_a, normals_b) >= np.cos(np.radians(max_angle))


def skinned_points_energy(x: np.ndarray, joints: np.ndarray, points: sk.SkinnedPoints, targets: np.ndarray,
                          point_weights: np.ndarray, G_dG=None) -> tuple[float, np.ndarray]:
    """``sum_i c_i |skin(v_i; x) - t_i|^2`` and its gradient (72,) w.r.t. the skeleton parameters.

    points: the rest positions and skinning weights (:class:`fitting.skeleton.SkinnedPoints`), targets
    (k, 3), point_weights (k,) ``c_i``. ``G_dG``: forward kinematics ``(G, dG)`` of ``x`` if already computed.
    """
    G, dG = G_dG if G_dG is not None else sk.forward_kinematics(x, joints, jacobian=True)
    r = points.points(G) - targets
    c = np.asarray(point_weights, float)
    e = float(np.sum(c * np.einsum("ij,ij->i", r, r)))
    return e, points.energy_gradient(dG, r * c[:, None])


def E_lnd(x: np.ndarray, template, landmarks: np.ndarray, G_dG=None) -> tuple[float, np.ndarray]:
    """The landmark energy: mean over the 14 landmarks of ``|skinned landmark vertex - landmark|^2``."""
    lid = np.asarray(template.landmark_ids)
    k = len(lid)
    pts = sk.SkinnedPoints(np.asarray(template.vertices)[lid], np.asarray(template.weights)[lid])
    return skinned_points_energy(x, template.joints, pts, landmarks, np.full(k, 1.0 / k), G_dG)


def E_nn(x: np.ndarray, template, vertex_ids: np.ndarray, targets: np.ndarray, G_dG=None) -> tuple[float, np.ndarray]:
    """The nearest-neighbour energy: mean of ``|skinned vertex - target|^2`` over the gated pairs.

    ``vertex_ids`` (k,) are the template vertices that passed :func:`normal_gate`, ``targets`` (k, 3)
    their points on the scan (fixed during one solver round).
    """
    ids = np.asarray(vertex_ids)
    k = max(len(ids), 1)
    pts = sk.SkinnedPoints(np.asarray(template.vertices)[ids], np.asarray(template.weights)[ids])
    return skinned_points_energy(x, template.joints, pts, targets, np.full(len(ids), 1.0 / k), G_dG)


def deformed_points(X: np.ndarray, vh: np.ndarray, ids: np.ndarray, bary: np.ndarray | None = None) -> np.ndarray:
    """Points of the deformed template: ``sum_a b_a A_(i_a) v~_(i_a)`` (k, 3).

    ids (k,) or (k, c) vertex ids, bary None or (k, c) weights."""
    Xn = X.reshape(-1, 4, 3)
    ids = np.asarray(ids)
    if ids.ndim == 1:
        return np.einsum("kj,kjr->kr", vh[ids], Xn[ids])
    return np.einsum("kc,kcj,kcjr->kr", bary, vh[ids], Xn[ids])


def E_data(X: np.ndarray, vh: np.ndarray, ids: np.ndarray, bary: np.ndarray | None, weights: np.ndarray,
           targets: np.ndarray) -> tuple[float, np.ndarray]:
    """``sum_k w_k |p_k(X) - t_k|^2`` with ``p_k`` from :func:`deformed_points`; gradient (4n, 3)."""
    r = deformed_points(X, vh, ids, bary) - targets
    w = np.asarray(weights, float)
    e = float(np.sum(w * np.einsum("ij,ij->i", r, r)))
    grad = np.zeros((len(vh), 4, 3))
    ids = np.asarray(ids)
    if ids.ndim == 1:
        np.add.at(grad, ids, 2 * np.einsum("k,kj,kr->kjr", w, vh[ids], r))
    else:
        np.add.at(grad, ids.ravel(),
                  2 * np.einsum("k,kc,kcj,kr->kcjr", w, bary, vh[ids], r).reshape(-1, 4, 3))
    return e, grad.reshape(-1, 3)


def E_landmarks(X: np.ndarray, vh: np.ndarray, landmark_ids: np.ndarray, landmarks: np.ndarray,
                gamma: float = 1.0) -> tuple[float, np.ndarray]:
    """The landmark term of E_shape: ``gamma * sum_l |A_l v~_l - landmark_l|^2``."""
    return E_data(X, vh, landmark_ids, None, np.full(len(landmark_ids), float(gamma)), landmarks)


def E_smooth(X: np.ndarray, edges: np.ndarray) -> tuple[float, np.ndarray]:
    """The smoothness term: ``sum_(i,j) |A_i - A_j|_F^2`` over mesh edges (e, 2); gradient (4n, 3)."""
    Xn = X.reshape(-1, 4, 3)
    d = Xn[edges[:, 0]] - Xn[edges[:, 1]]
    grad = np.zeros_like(Xn)
    np.add.at(grad, edges[:, 0], 2 * d)
    np.add.at(grad, edges[:, 1], -2 * d)
    return float(np.sum(d * d)), grad.reshape(-1, 3)


def E_consistency(X: np.ndarray, vh: np.ndarray, edges: np.ndarray) -> tuple[float, np.ndarray]:
    """Ours, beyond the paper: ``sum_(i,j) |A_i v~_j - A_j v~_j|^2`` over both directions of every edge.

    Neighbouring affines must agree *where they act*: vertex ``j`` moved by its neighbour's transform
    lands where its own puts it (the regulariser of embedded deformation, Sumner et al. 2007). The
    paper's :func:`E_smooth` compares the 12 numbers of the affines, whose linear part acts on
    coordinates up to a metre from the centre: a tiny difference there moves a vertex by millimetres,
    enough to turn over the template's 1-mm triangles (face, fingers). This term measures exactly
    those displacements, so it keeps triangles from flipping and collapsing.
    """
    Xn = X.reshape(-1, 4, 3)
    i = np.concatenate([edges[:, 0], edges[:, 1]])
    j = np.concatenate([edges[:, 1], edges[:, 0]])
    d = np.einsum("ej,ejr->er", vh[j], Xn[i] - Xn[j])
    grad = np.zeros_like(Xn)
    gj = 2 * np.einsum("ej,er->ejr", vh[j], d)
    np.add.at(grad, i, gj)
    np.add.at(grad, j, -gj)
    return float(np.sum(d * d)), grad.reshape(-1, 3)


def relax_beta(beta: float, previous_energy: float | None, energy: float, stall: float,
               factor: float = 0.5) -> float:
    """The paper's relaxation: ``beta * factor`` when the energy changed by at most ``stall`` (relative)."""
    if previous_energy is not None and abs(previous_energy - energy) <= stall * abs(previous_energy):
        return beta * factor
    return beta


#: :func:`E_hinge`: the elbow's rotation out of its hinge plane is free up to this angle (degrees): the
#: carrying angle (10-15 degrees) and the template's rest bend only approximate the joint's axis (FAUST
#: at 5 / 10 / 15: inter / intra 1.527 / 1.850, 1.520 / 1.844, 1.513 / 1.840 cm, benchmarks/RESULTS.md).
HINGE_FREE_DEGREES = 15.0


#: ... and a hinge is only known from a rest bend of at least this (degrees): a straight rest limb
#: (a T-pose) does not say about which axis it bends.
HINGE_MIN_REST_BEND_DEGREES = 15.0


def hinge_frames(joints: np.ndarray, hinges) -> np.ndarray:
    """Per hinge ``(parent joint, joint, child joint)`` the rest frame ``(f, h, a)`` (k, 3, 3): ``f`` the
    distal segment's direction (its twist axis), ``h`` the hinge axis (normal to the plane of the rest
    bend), ``a = h x f`` the axis it may not swing about. Hinges whose rest bend is under
    :data:`HINGE_MIN_REST_BEND_DEGREES` are left out: (m, 3, 3), m <= k."""
    J = np.asarray(joints, float)
    out = []
    for p, j, c in hinges:
        u, f = J[j] - J[p], J[c] - J[j]
        u, f = u / np.linalg.norm(u), f / np.linalg.norm(f)
        h = np.cross(u, f)
        if np.linalg.norm(h) < np.sin(np.radians(HINGE_MIN_REST_BEND_DEGREES)):
            continue
        h = h / np.linalg.norm(h)
        out.append((f, h, np.cross(h, f)))
    return np.asarray(out).reshape(-1, 3, 3)


def _out_of_hinge(qn: np.ndarray, frames: np.ndarray):
    """``s`` of :func:`E_hinge` for unit quaternions (k, 4), with its intermediate values."""
    w, v = qn[:, 0], qn[:, 1:]
    tau, va, vh = (np.einsum("ki,ki->k", v, frames[:, i]) for i in (0, 2, 1))
    d = np.sqrt(np.maximum(w * w + tau * tau, 1e-12))
    n = w * va - tau * vh
    return n / d, (tau, va, vh, d, n)


def out_of_hinge_degrees(q: np.ndarray, frames: np.ndarray) -> np.ndarray:
    """How far (degrees, k) each rotation (k, 4) swings out of its hinge (:func:`E_hinge`)."""
    q = np.asarray(q, float)
    s, _ = _out_of_hinge(q / np.linalg.norm(q, axis=1, keepdims=True), frames)
    return np.degrees(2 * np.arcsin(np.clip(np.abs(s), 0.0, 1.0)))


def E_hinge(q: np.ndarray, frames: np.ndarray, free_degrees: float = HINGE_FREE_DEGREES) -> tuple[float, np.ndarray]:
    """Ours: a hinge joint's rotation out of its hinge, ``sum_k max(0, |s_k| - sin(free / 2))^2``.

    A bone's local rotation ``q`` (k, 4; ``(w, x, y, z)``, any length: normalised inside) splits into
    a twist about its rest direction ``f`` and a swing after it, ``q = swing * twist``. A hinge (the
    elbow: flexion, with the forearm's pronation as its twist) swings only about ``h``; ``s`` is the
    swing's quaternion component about ``a = h x f``, ``sin`` of half the angle it swings out of the
    hinge: ``s = (w (v . a) - (v . f)(v . h)) / sqrt(w^2 + (v . f)^2)`` for ``q = (w, v)``. Without it
    the skeleton fits a bent arm by bending the elbow sideways as well as turning the upper arm (the
    two are alike to the surface terms), and the skin around the elbow follows the wrong one.

    Returns the energy and its gradient (k, 4) w.r.t. the raw quaternions.
    """
    q = np.asarray(q, float)
    norm = np.linalg.norm(q, axis=1, keepdims=True)
    qn = q / norm
    w = qn[:, 0]
    f, h, a = frames[:, 0], frames[:, 1], frames[:, 2]
    s, (tau, va, vh, d, n) = _out_of_hinge(qn, frames)
    s0 = np.sin(np.radians(free_degrees) / 2)
    excess = np.maximum(np.abs(s) - s0, 0.0)
    e = float(np.sum(excess ** 2))
    # ds / d(w, v) by the quotient rule, then through the normalisation q / |q|
    dn_dw, dn_dv = va, w[:, None] * a - vh[:, None] * f - tau[:, None] * h
    dd_dw, dd_dv = w / d, (tau / d)[:, None] * f
    ds = np.concatenate([((dn_dw * d - n * dd_dw) / d ** 2)[:, None],
                         (dn_dv * d[:, None] - n[:, None] * dd_dv) / (d ** 2)[:, None]], axis=1)
    g_qn = (2 * excess * np.sign(s))[:, None] * ds
    g = (g_qn - np.einsum("ki,ki->k", g_qn, qn)[:, None] * qn) / norm
    return e, g


__all__ = ["NORMAL_GATE_DEGREES", "normal_gate", "skinned_points_energy", "E_lnd", "E_nn", "deformed_points",
           "E_data", "E_landmarks", "E_smooth", "E_consistency", "relax_beta",
           "HINGE_FREE_DEGREES", "HINGE_MIN_REST_BEND_DEGREES", "hinge_frames", "out_of_hinge_degrees",
           "E_hinge"]
