"""Forward kinematics, skinning and their analytic gradients."""
import numpy as np
import pytest

from fitting import skeleton as sk
from fitting.posture import _head_cos


def _random_params(rng, spread=0.3):
    x = sk.identity_params() + rng.normal(0, spread, sk.N_PARAMS)
    x[sk.SCALE_INDEX] = 1.2
    x[sk.TRANSLATION_SLICE] = (0.1, -0.3, 0.5)
    return x


def test_identity_reproduces_rest_mesh(faust_template):
    T = faust_template
    G = sk.forward_kinematics(sk.identity_params(), T.joints)
    assert np.array_equal(G[:, :, :3], np.broadcast_to(np.eye(3), (17, 3, 3)))
    assert np.array_equal(G[:, :, 3], np.zeros((17, 3)))
    v = sk.skin(T.vertices, T.weights, G)
    assert np.max(np.abs(v - T.vertices)) < 1e-12
    assert np.allclose(sk.posed_joints(sk.identity_params(), T.joints), T.joints, atol=1e-14)


def test_quaternions_are_normalised_inside(faust_template):
    rng = np.random.default_rng(1)
    x = _random_params(rng)
    y = x.copy()
    y[sk.QUAT_INDEX[5]] *= 3.7        # same rotation, other length
    a = sk.forward_kinematics(x, faust_template.joints)
    b = sk.forward_kinematics(y, faust_template.joints)
    assert np.allclose(a, b, atol=1e-12)
    R = sk.quat_to_matrix(x[sk.QUAT_INDEX])
    assert np.allclose(R @ np.swapaxes(R, 1, 2), np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(R), 1.0)


def test_skin_jacobian_matches_finite_differences(faust_template):
    T = faust_template
    rng = np.random.default_rng(2)
    x = _random_params(rng)
    v, w = T.vertices[::97], T.weights[::97]
    _, dG = sk.forward_kinematics(x, T.joints, jacobian=True)
    J = sk.skin_jacobian(v, w, dG)
    eps = 1e-6
    num = np.empty_like(J)
    for k in range(sk.N_PARAMS):
        xp, xm = x.copy(), x.copy()
        xp[k] += eps
        xm[k] -= eps
        num[:, :, k] = (sk.skin(v, w, sk.forward_kinematics(xp, T.joints))
                        - sk.skin(v, w, sk.forward_kinematics(xm, T.joints))) / (2 * eps)
    assert np.abs(num).max() > 0.1                      # the test moves things
    assert np.max(np.abs(J - num)) < 1e-7


def test_energy_gradient_matches_finite_differences(faust_template):
    T = faust_template
    rng = np.random.default_rng(3)
    x = _random_params(rng)
    v, w = T.vertices[::31], T.weights[::31]
    target = v + rng.normal(0, 0.05, v.shape)
    c = rng.uniform(0.5, 2.0, len(v))

    def energy(xx):
        r = sk.skin(v, w, sk.forward_kinematics(xx, T.joints)) - target
        return float(np.sum(c * np.sum(r * r, axis=1)))

    G, dG = sk.forward_kinematics(x, T.joints, jacobian=True)
    r = sk.skin(v, w, G) - target
    g = sk.skin_energy_gradient(v, w, dG, r * c[:, None])
    eps = 1e-6
    num = np.array([(energy(x + eps * e) - energy(x - eps * e)) / (2 * eps) for e in np.eye(sk.N_PARAMS)])
    assert np.allclose(g, num, rtol=1e-5, atol=1e-6 * np.abs(num).max())


def test_head_constraint_gradient():
    rng = np.random.default_rng(4)
    x = _random_params(rng, 0.5)
    c, g = _head_cos(x)
    eps = 1e-6
    num = np.array([(_head_cos(x + eps * e)[0] - _head_cos(x - eps * e)[0]) / (2 * eps) for e in np.eye(sk.N_PARAMS)])
    assert np.allclose(g, num, atol=1e-8)
    assert -1 <= c <= 1


@pytest.mark.parametrize("seed", range(3))
def test_matrix_quaternion_round_trip(seed):
    rng = np.random.default_rng(seed)
    q = rng.normal(size=4)
    R = sk.quat_to_matrix(q)
    assert np.allclose(sk.quat_to_matrix(sk.matrix_to_quat(R)), R, atol=1e-12)
    a, b = rng.normal(size=3), rng.normal(size=3)
    Rb = sk.rotation_between(a, b)
    assert np.allclose(Rb @ (a / np.linalg.norm(a)), b / np.linalg.norm(b), atol=1e-12)
    assert np.allclose(sk.rotation_between(a, -a) @ a, -a, atol=1e-12)
