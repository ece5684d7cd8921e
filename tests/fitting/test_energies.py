"""Every energy term of the fit against finite differences or a hand-computed case."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from fitting import energies as en
from fitting import skeleton as sk
from fitting.shape import ShapeSystem, _laplacian, mesh_edges


def _fd(fun, x, eps=1e-6):
    g = np.zeros_like(x)
    for i in range(x.size):
        d = np.zeros_like(x)
        d.flat[i] = eps
        g.flat[i] = (fun(x + d) - fun(x - d)) / (2 * eps)
    return g


def test_normal_gate_is_the_110_degree_test():
    a = np.array([[0.0, 0.0, 1.0]] * 3)
    ang = np.radians([100.0, 109.9, 110.1])
    b = np.stack([np.sin(ang), np.zeros(3), np.cos(ang)], axis=1)
    assert en.normal_gate(a, b).tolist() == [True, True, False]


def _posed_params(seed=0):
    rng = np.random.default_rng(seed)
    x = sk.identity_params()
    x[sk.QUAT_INDEX.ravel()] += rng.normal(0, 0.15, sk.QUAT_INDEX.size)
    x[sk.SCALE_INDEX] = 1.05
    x[sk.TRANSLATION_SLICE] = (0.1, -0.05, 0.2)
    return x


def test_E_lnd_hand_case_and_gradient(faust_template):
    t = faust_template
    x = sk.identity_params()
    # rest pose, landmarks 1 cm above the template's: E_lnd = (0.01 m)^2 exactly
    e, _ = en.E_lnd(x, t, t.landmarks + (0.0, 0.01, 0.0))
    assert e == pytest.approx(1e-4, rel=1e-9)
    x = _posed_params(1)
    target = t.landmarks + np.random.default_rng(2).normal(0, 0.02, t.landmarks.shape)
    e, g = en.E_lnd(x, t, target)
    assert np.allclose(g, _fd(lambda z: en.E_lnd(z, t, target)[0], x), rtol=1e-4, atol=1e-9)


def test_E_nn_gradient(faust_template):
    t = faust_template
    x = _posed_params(3)
    ids = np.arange(0, len(t.vertices), 97)
    target = np.asarray(t.vertices)[ids] + np.random.default_rng(4).normal(0, 0.03, (len(ids), 3))
    e, g = en.E_nn(x, t, ids, target)
    assert e > 0
    assert np.allclose(g, _fd(lambda z: en.E_nn(z, t, ids, target)[0], x), rtol=1e-4, atol=1e-9)


def _small_mesh():
    # a 4x4 grid of vertices, two triangles per cell
    xs, ys = np.meshgrid(np.arange(4.0), np.arange(4.0))
    v = np.stack([xs.ravel(), ys.ravel(), 0.1 * xs.ravel() ** 2], axis=1)
    f = []
    for i in range(3):
        for j in range(3):
            a = 4 * i + j
            f += [(a, a + 1, a + 5), (a, a + 5, a + 4)]
    return v, np.array(f)


def test_shape_terms_gradients_and_assembled_quadratic():
    v, f = _small_mesh()
    rng = np.random.default_rng(5)
    n = len(v)
    vh = np.concatenate([v, np.ones((n, 1))], axis=1)
    X = np.tile(np.vstack([np.eye(3), np.zeros((1, 3))]), (n, 1)) + rng.normal(0, 0.1, (4 * n, 3))
    edges = mesh_edges(f)
    t_data = v + rng.normal(0, 0.2, v.shape)
    w = rng.uniform(0.5, 1.5, n)
    face_ids = rng.integers(0, len(f), 7)
    bary = rng.dirichlet([1, 1, 1], 7)
    t_bary = rng.normal(0, 1, (7, 3))
    wb = rng.uniform(0.5, 1.5, 7)
    lm_ids = np.array([0, 5, 15])
    lm_t = v[lm_ids] + 0.3

    terms = [
        (lambda Z: en.E_data(Z, vh, np.arange(n), None, w, t_data)),
        (lambda Z: en.E_data(Z, vh, f[face_ids], bary, wb, t_bary)),
        (lambda Z: en.E_smooth(Z, edges)),
        (lambda Z: en.E_landmarks(Z, vh, lm_ids, lm_t, gamma=2.0)),
    ]
    for term in terms:
        e, g = term(X)
        assert np.allclose(g, _fd(lambda Z, term=term: term(Z)[0], X), rtol=1e-5, atol=1e-7)
    # E_smooth hand case: identity affines everywhere except one translated vertex
    Y = np.tile(np.vstack([np.eye(3), np.zeros((1, 3))]), (n, 1))
    Y[4 * 5 + 3] = (1.0, 0.0, 0.0)
    deg = int(np.sum(edges == 5))
    assert en.E_smooth(Y, edges)[0] == pytest.approx(deg)
    # ShapeSystem assembles exactly alpha * data terms + beta * E_smooth
    beta = 3.0
    system = ShapeSystem(vh, _laplacian(n, edges), beta,
                         [(np.arange(n), None, w, t_data), (f[face_ids], bary, wb, t_bary),
                          (lm_ids, None, np.full(3, 2.0), lm_t)])
    expected = terms[0](X)[0] + terms[1](X)[0] + beta * terms[2](X)[0] + terms[3](X)[0]
    assert system.energy(X) == pytest.approx(expected, rel=1e-10)


def test_consistency_term_is_assembled_as_documented():
    v, f = _small_mesh()
    rng = np.random.default_rng(6)
    n = len(v)
    vh = np.concatenate([v, np.ones((n, 1))], axis=1)
    X = rng.normal(0, 1, (4 * n, 3))
    edges = mesh_edges(f)
    e, g = en.E_consistency(X, vh, edges)
    assert np.allclose(g, _fd(lambda Z: en.E_consistency(Z, vh, edges)[0], X), rtol=1e-5, atol=1e-7)
    kappa = 0.7
    system = ShapeSystem(vh, _laplacian(n, edges), 0.0, [(np.arange(1), None, np.zeros(1), np.zeros((1, 3)))],
                         kappa)
    assert system.energy(X) == pytest.approx(kappa * e, rel=1e-10)
    # a single affine map for all vertices is perfectly consistent
    A = np.tile(rng.normal(0, 1, (4, 3)), (n, 1))
    assert en.E_consistency(A, vh, edges)[0] == pytest.approx(0.0, abs=1e-18)


def test_relax_beta_halves_on_stall_only():
    assert en.relax_beta(10.0, None, 5.0, 0.02) == 10.0
    assert en.relax_beta(10.0, 100.0, 99.0, 0.02) == 5.0
    assert en.relax_beta(10.0, 100.0, 90.0, 0.02) == 10.0


def _arm_frames():
    # shoulder, elbow, hand: the forearm bent 50 degrees forwards out of the upper arm's line
    b = np.radians(50.0)
    joints = np.array([[0.0, 0.0, 0.0], [0.0, -0.3, 0.0], [0.0, -0.3 - 0.25 * np.cos(b), 0.25 * np.sin(b)]])
    return en.hinge_frames(joints, [(0, 1, 2)])


def _quat(axis, degrees):
    return _wxyz(Rotation.from_rotvec(np.radians(degrees) * np.asarray(axis, float) / np.linalg.norm(axis)))


def _wxyz(r):
    x, y, z, w = r.as_quat()
    return np.array([w, x, y, z])


def _mul(a, b):
    """The rotation ``a`` after ``b`` as a (w, x, y, z) quaternion."""
    xyzw = lambda q: Rotation.from_quat([q[1], q[2], q[3], q[0]])   # noqa: E731
    return _wxyz(xyzw(a) * xyzw(b))


def test_E_hinge_frees_flexion_and_pronation_only():
    F = _arm_frames()
    f, h, a = F[0]
    assert np.allclose(h, (1.0, 0.0, 0.0)) or np.allclose(h, (-1.0, 0.0, 0.0))
    # flexion after any twist of the forearm about its own axis is free ...
    for flex, twist in ((70.0, 0.0), (-40.0, 0.0), (0.0, 90.0), (70.0, -80.0), (120.0, 60.0)):
        q = _mul(_quat(h, flex), _quat(f, twist))[None]
        assert en.E_hinge(q, F)[0] == pytest.approx(0.0, abs=1e-15)
        assert en.out_of_hinge_degrees(q, F)[0] == pytest.approx(0.0, abs=1e-6)
    # ... a swing out of the hinge is not: 30 degrees costs (sin 15 - sin(free / 2))^2, under the free angle nothing
    q = _quat(a, 30.0)[None]
    assert en.out_of_hinge_degrees(q, F)[0] == pytest.approx(30.0)
    half_free = np.radians(en.HINGE_FREE_DEGREES) / 2
    assert en.E_hinge(q, F)[0] == pytest.approx((np.sin(np.radians(15)) - np.sin(half_free)) ** 2)
    assert en.E_hinge(_quat(a, 0.9 * en.HINGE_FREE_DEGREES)[None], F)[0] == 0.0
    # the same rotation as -q or scaled, the same energy; a straight rest limb has no hinge
    assert en.E_hinge(-2.5 * q, F)[0] == pytest.approx(en.E_hinge(q, F)[0])
    straight = np.array([[0.0, 0.0, 0.0], [0.0, -0.3, 0.0], [0.0, -0.55, 0.01]])
    assert en.hinge_frames(straight, [(0, 1, 2)]).shape == (0, 3, 3)


def test_E_hinge_gradient():
    F = np.concatenate([_arm_frames()] * 3)
    q = np.stack([_mul(_quat((0.3, 1.0, 0.2), 60.0), _quat(F[0, 0], 40.0)), 1.7 * _quat((0.0, 0.2, 1.0), 75.0),
                  -_quat((1.0, 1.0, 1.0), 130.0)])
    e, g = en.E_hinge(q, F)
    assert e > 0
    assert np.allclose(g, _fd(lambda z: en.E_hinge(z, F)[0], q), rtol=1e-5, atol=1e-9)
