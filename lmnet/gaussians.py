"""The Gaussians of the landmark model: log-densities, the conditional normal Gaussian, covariance estimators.

:class:`Gaussian` and :class:`ConditionalGaussian` are what :class:`lmnet.model.LandmarkModel` learns per
landmark and per edge; :func:`estimate_covariance` is the one place where a covariance is estimated
(:data:`COVARIANCES`: our fixed shrinkage, or scikit-learn's Ledoit-Wolf / OAS).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True, eq=False)
class Gaussian:
    """A multivariate Gaussian, evaluated as a log-density on the last axis."""

    mean: np.ndarray
    cov: np.ndarray

    def __post_init__(self):
        c = np.linalg.cholesky(self.cov)
        # Whitening: |d @ W|^2 = d^T cov^-1 d with W = (c^-1)^T (c lower-triangular, cov = c c^T);
        # one small matrix product per call, faster than an einsum with the precision matrix.
        object.__setattr__(self, "_white", np.linalg.inv(c).T)
        object.__setattr__(self, "_norm", -np.sum(np.log(np.diag(c))) - 0.5 * len(self.mean) * np.log(2 * np.pi))

    def logpdf(self, x: np.ndarray) -> np.ndarray:
        z = (np.asarray(x, float) - self.mean) @ self._white
        return self._norm - 0.5 * np.sum(z * z, axis=-1)


#: Added to the limb direction's covariance before it is inverted for the gain (unit vectors):
#: a limb that hardly turns across the training bodies does not give a wild gain.
DIRECTION_RIDGE = 1e-3


@dataclass(frozen=True, eq=False)
class ConditionalGaussian:
    """A Gaussian on a normal ``n`` conditioned on a direction ``d``, from their joint Gaussian:
    ``n | d ~ N(mean_n + gain (d - mean_d), cov)``."""

    mean_n: np.ndarray
    mean_d: np.ndarray
    gain: np.ndarray
    cov: np.ndarray

    @classmethod
    def fit(cls, n: np.ndarray, d: np.ndarray, floor: float, covariance: str = "fixed") -> ConditionalGaussian:
        z = np.c_[n, d]
        s = estimate_covariance(z, covariance)
        snn, snd, sdd = s[:3, :3], s[:3, 3:], s[3:, 3:] + DIRECTION_RIDGE * np.eye(3)
        gain = snd @ np.linalg.inv(sdd)
        return cls(z[:, :3].mean(axis=0), z[:, 3:].mean(axis=0), gain, snn - gain @ snd.T + floor * np.eye(3))

    def given(self, d: np.ndarray) -> Gaussian:
        return Gaussian(self.mean_n + self.gain @ (np.asarray(d, float) - self.mean_d), self.cov)


#: Covariance estimators of the model's Gaussians (``LandmarkModel.covariance``): ``fixed`` keeps
#: the sample covariance with its off-diagonal part shrunk by ``FIXED_SHRINK``; ``ledoit_wolf``
#: and ``oas`` shrink it towards the same target (its diagonal) by an amount scikit-learn's
#: estimators choose from the data.
COVARIANCES = ("fixed", "ledoit_wolf", "oas")
FIXED_SHRINK = 0.1


def estimate_covariance(x: np.ndarray, method: str = "fixed") -> np.ndarray:
    """(D, D) covariance of the rows of ``x`` (N, D) by ``method`` (:data:`COVARIANCES`; zeros for one row)."""
    x = np.asarray(x, float)
    if len(x) < 2:
        return np.zeros((x.shape[1], x.shape[1]))
    if method == "fixed":
        cov = np.cov(x, rowvar=False)
        return (1 - FIXED_SHRINK) * cov + FIXED_SHRINK * np.diag(np.diag(cov))
    from sklearn.covariance import OAS, LedoitWolf

    # On standardised columns, so the shrinkage target (a scaled identity of the correlations) is
    # the covariance's own diagonal, as for ``fixed``: the coordinates, descriptor radii and normal
    # components have variances that differ by orders of magnitude, and a scaled identity of the
    # raw covariance would erase them.
    sd = x.std(axis=0)
    sd = np.where(sd > 0, sd, 1.0)
    corr = {"ledoit_wolf": LedoitWolf, "oas": OAS}[method]().fit((x - x.mean(axis=0)) / sd).covariance_
    return corr * np.outer(sd, sd)


def fit_gaussian(x: np.ndarray, floor: float, covariance: str = "fixed") -> Gaussian:
    x = np.asarray(x, float)
    return Gaussian(x.mean(axis=0), estimate_covariance(x, covariance) + floor * np.eye(x.shape[1]))


__all__ = ["Gaussian", "ConditionalGaussian", "COVARIANCES", "FIXED_SHRINK", "estimate_covariance",
           "fit_gaussian"]
