"""Canonical forms: invariant to rotation, translation and reflection; close across postures."""
import numpy as np
import pytest

from lmnet.alignment import procrustes
from lmnet.canonical import FLIPS, classical_mds
from lmnet.features import compute_features



def random_rotation(rng: np.random.Generator, reflect: bool = False) -> np.ndarray:
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    if reflect:
        q = q @ np.diag([1.0, 1.0, -1.0])
    return q


@pytest.fixture(scope="module")
def body(faust):
    item = faust["tr_reg_000"]
    scan = item.load_scan()
    return scan, item.landmarks_m


@pytest.mark.parametrize("reflect", [False, True])
def test_canonical_form_invariant_to_rigid_motion_and_reflection(body, small_params, reflect):
    scan, lm = body
    rng = np.random.default_rng(11 + reflect)
    base = compute_features(scan.vertices, scan.faces, params=small_params, query_points=lm)
    q = random_rotation(rng, reflect=reflect)
    t = rng.normal(size=3) * 2.0
    v2 = scan.vertices @ q.T + t
    f2 = scan.faces[:, ::-1] if reflect else scan.faces  # keep the mirrored surface outward-facing
    moved = compute_features(v2, f2, params=small_params, query_points=lm @ q.T + t)
    # Same sample, same canonical coordinates (axis signs are fixed by the geometry), same descriptors.
    assert np.array_equal(base.sample_vertex, moved.sample_vertex)
    assert np.allclose(base.canonical.coords, moved.canonical.coords, atol=1e-6)
    assert np.allclose(base.descriptors, moved.descriptors, atol=1e-6)
    assert np.allclose(base.query_coords, moved.query_coords, atol=1e-6)
    # The sample points themselves moved with the body.
    assert np.allclose(base.sample_points @ q.T + t, moved.sample_points, atol=1e-9)


def test_canonical_form_changes_little_across_postures(faust, small_params):
    # Two very different postures of one subject: their landmarks' canonical coordinates agree after
    # a rigid (reflection-allowed) alignment far better than their 3-D positions do.
    a, b = faust["tr_reg_000"], faust["tr_reg_009"]
    fa = compute_features(*(lambda s: (s.vertices, s.faces))(a.load_scan()), params=small_params,
                          query_points=a.landmarks_m)
    fb = compute_features(*(lambda s: (s.vertices, s.faces))(b.load_scan()), params=small_params,
                          query_points=b.landmarks_m)
    r, t = procrustes(fb.query_coords, fa.query_coords, allow_reflection=True)
    canon = np.linalg.norm(fb.query_coords @ r + t - fa.query_coords, axis=1).mean() * fa.scale
    r3, t3 = procrustes(b.landmarks_m, a.landmarks_m, allow_reflection=True)
    euclid = np.linalg.norm(b.landmarks_m @ r3 + t3 - a.landmarks_m, axis=1).mean()
    # Measured: 9 cm canonical vs 42 cm Euclidean for this pair (arms and legs move a lot).
    assert canon < 0.12
    assert canon < 0.35 * euclid


def test_mds_recovers_a_euclidean_configuration():
    rng = np.random.default_rng(0)
    x = rng.normal(size=(60, 3)) * [3.0, 2.0, 1.0]
    d = np.linalg.norm(x[:, None] - x[None], axis=2)
    c = classical_mds(d, scale=2.0)
    r, t = procrustes(c.coords * 2.0, x, allow_reflection=True)
    assert np.allclose(c.coords * 2.0 @ r + t, x, atol=1e-8)
    # Nystrom extension reproduces the sample's own coordinates and places new points right.
    assert np.allclose(c.extend(d), c.coords, atol=1e-8)
    y = rng.normal(size=(5, 3))
    dy = np.linalg.norm(x[:, None] - y[None], axis=2)
    assert np.allclose(c.extend(dy) * 2.0 @ r + t, y, atol=1e-6)
    assert len(FLIPS) == 8 and len({tuple(f) for f in FLIPS}) == 8
