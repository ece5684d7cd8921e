"""Rigid alignment: generalised Procrustes recovers shapes moved by unknown rigid motions; the
covariance estimators of the model's Gaussians keep the variances and shrink the correlations."""
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from lmnet.alignment import generalized_procrustes
from lmnet.gaussians import COVARIANCES, estimate_covariance
from lmnet.model import LandmarkModel


def _moved_copies(base, n, noise, rng, reflect_every=0):
    shapes, motions = [], []
    for k in range(n):
        r = Rotation.random(random_state=rng).as_matrix()
        if reflect_every and k % reflect_every == 1:
            r = r @ np.diag([-1.0, 1.0, 1.0])
        t = rng.normal(size=3)
        shapes.append(base @ r + t + noise * rng.normal(size=base.shape))
        motions.append((r, t))
    return np.stack(shapes), motions


@pytest.mark.parametrize("reflect_every", [0, 3])
def test_generalized_procrustes_brings_moved_copies_together(reflect_every):
    rng = np.random.default_rng(4)
    base = rng.normal(size=(14, 3))
    shapes, _ = _moved_copies(base, 12, 0.005, rng, reflect_every)
    aligned, transforms, ref = generalized_procrustes(shapes, allow_reflection=True)
    spread = np.linalg.norm(aligned - aligned.mean(axis=0), axis=2)
    before = np.linalg.norm(shapes - shapes.mean(axis=0), axis=2)
    assert spread.max() < 0.03 < before.min()           # together within the noise, far apart before
    assert np.allclose(aligned[3], shapes[3] @ transforms[3][0] + transforms[3][1])
    assert all(abs(abs(np.linalg.det(r)) - 1) < 1e-9 for r, _ in transforms)
    # the mean shape is the base up to one rigid motion (pairwise distances agree)
    def d(x):
        return np.linalg.norm(x[:, None] - x[None], axis=2)

    assert np.abs(d(ref) - d(base)).max() < 0.02


def test_generalized_procrustes_without_reflection_cannot_undo_a_mirror():
    rng = np.random.default_rng(5)
    base = rng.normal(size=(14, 3))
    shapes, _ = _moved_copies(base, 8, 0.0, rng, reflect_every=2)
    proper, _, _ = generalized_procrustes(shapes, allow_reflection=False)
    improper, _, _ = generalized_procrustes(shapes, allow_reflection=True)
    assert np.linalg.norm(improper - improper.mean(0), axis=2).max() < 1e-6
    assert np.linalg.norm(proper - proper.mean(0), axis=2).max() > 0.1


@pytest.mark.parametrize("method", COVARIANCES)
def test_covariance_estimators_keep_variances_and_shrink_correlations(method):
    rng = np.random.default_rng(6)
    x = rng.normal(size=(40, 4)) * np.array([0.01, 1.0, 10.0, 100.0])
    x[:, 1] += 500 * x[:, 0]                             # one strong correlation (about 0.98)
    sample = np.cov(x, rowvar=False)
    cov = estimate_covariance(x, method)
    assert np.allclose(cov, cov.T) and np.all(np.linalg.eigvalsh(cov) > 0)
    # variances kept (the 1/n vs 1/(n-1) normalisation aside), spanning four orders of magnitude
    assert np.allclose(np.diag(cov), np.diag(sample), rtol=0.05)
    corr = cov / np.sqrt(np.outer(np.diag(cov), np.diag(cov)))
    sc = sample / np.sqrt(np.outer(np.diag(sample), np.diag(sample)))
    off = ~np.eye(4, dtype=bool)
    assert np.all(np.abs(corr[off]) <= np.abs(sc[off]) + 1e-12)   # shrunk towards the diagonal
    assert corr[0, 1] > 0.5                                       # the real correlation survives


def test_unknown_covariance_estimator_is_refused():
    from data_schema.errors import InputError

    with pytest.raises(InputError, match="covariance"):
        LandmarkModel(covariance="empirical")


def test_generalized_procrustes_with_scale_undoes_sizes_and_keeps_the_units():
    rng = np.random.default_rng(6)
    base = rng.normal(size=(30, 3))
    shapes, _ = _moved_copies(base, 10, 0.0, rng)
    sizes = rng.uniform(0.5, 2.0, size=10)
    scaled = shapes * sizes[:, None, None]
    rigid, _, _ = generalized_procrustes(scaled, allow_reflection=False)
    similar, transforms, ref = generalized_procrustes(scaled, allow_reflection=False, scale=True, iterations=30)
    assert np.linalg.norm(similar - similar.mean(0), axis=2).max() < 1e-6
    assert np.linalg.norm(rigid - rigid.mean(0), axis=2).max() > 0.1      # sizes differ without the scale
    # the mean keeps the shapes' average size (not shrunk), and each R is a scaled rotation
    def size(x):
        return np.sqrt(np.sum((x - x.mean(0)) ** 2))
    assert np.isclose(size(ref), np.mean([size(s) for s in scaled]), rtol=1e-6)
    s0 = np.cbrt(np.linalg.det(transforms[0][0]))
    assert s0 > 0 and np.allclose(transforms[0][0] @ transforms[0][0].T / s0 ** 2, np.eye(3))
