"""Canonical forms: classical MDS of geodesic distances, principal axes, the 8 axis flips.

The canonical form of a body is an embedding of its sample points in R^3 whose Euclidean distances
approximate the geodesic ones; it does not change when the body bends (up to the non-isometric part
of the deformation), rotates, translates or is mirrored. Classical MDS (top-3 eigenvectors of the
double-centred squared-distance matrix) yields it already centred and along its principal axes,
ordered by decreasing variance. The sign of each axis is fixed by a deterministic rule (positive
third moment), which makes the result a function of the geometry only; the 8 sign combinations
("flips") are the options the landmark model considers.

Coordinates are divided by ``sqrt(surface area)`` so that canonical forms of bodies of different
sizes are comparable.
"""
from __future__ import annotations

from dataclasses import dataclass
from itertools import product

import numpy as np
from scipy.linalg import eigh

#: The 8 axis flips, as rows of +-1 (identity first).
FLIPS: np.ndarray = np.array([[sx, sy, sz] for sx, sy, sz in product((1, -1), repeat=3)], dtype=float)


@dataclass(frozen=True, eq=False)
class CanonicalForm:
    """Classical-MDS embedding of a farthest-point sample, with what is needed to extend it.

    Attributes
    ----------
    coords : (N, 3) normalised canonical coordinates of the sample points (principal axes).
    eigvals : (3,) the top eigenvalues of the double-centred matrix (normalised units^2).
    eigvecs : (N, 3) their eigenvectors (sign-fixed like ``coords``).
    sq_mean : (N,) column means of the squared normalised distance matrix (for Nystrom extension).
    scale : the normalising length, sqrt(surface area) in meters.
    """

    coords: np.ndarray
    eigvals: np.ndarray
    eigvecs: np.ndarray
    sq_mean: np.ndarray
    scale: float

    def extend(self, dist_to_sample: np.ndarray) -> np.ndarray:
        """Canonical coordinates of other points from their geodesic distances (meters) to the sample.

        Landmark-MDS (Nystrom) extension: ``y = -1/2 diag(lambda)^-1/2 U^T (delta^2 - mean)``, where
        ``delta`` are the point's distances to the N sample points. ``dist_to_sample``: (N,) or (N, m).
        """
        d = np.asarray(dist_to_sample, dtype=float) / self.scale
        sq = d ** 2
        if sq.ndim == 1:
            sq = sq[:, None]
        y = -0.5 * (self.eigvecs.T @ (sq - self.sq_mean[:, None])) / np.sqrt(self.eigvals)[:, None]
        out = y.T
        return out[0] if np.ndim(dist_to_sample) == 1 else out


def classical_mds(dist: np.ndarray, scale: float = 1.0) -> CanonicalForm:
    """Classical MDS of a symmetric (N, N) distance matrix (meters) into 3-D.

    Parameters
    ----------
    dist : symmetric geodesic distances among the sample points.
    scale : length to divide the distances by (use sqrt of the surface area).
    """
    d = np.asarray(dist, dtype=float) / scale
    sq = d ** 2
    n = len(sq)
    sq_mean = sq.mean(axis=0)
    b = -0.5 * (sq - sq_mean[None, :] - sq_mean[:, None] + sq_mean.mean())
    b = 0.5 * (b + b.T)
    w, u = eigh(b, subset_by_index=(n - 3, n - 1))
    order = np.argsort(w)[::-1]
    w = np.maximum(w[order], 1e-12)
    u = u[:, order]
    y = u * np.sqrt(w)[None, :]
    # Deterministic sign: positive third moment along each axis.
    sign = np.sign(np.sum(y ** 3, axis=0))
    sign[sign == 0] = 1.0
    y = y * sign
    u = u * sign
    return CanonicalForm(coords=y, eigvals=w, eigvecs=u, sq_mean=sq_mean, scale=float(scale))
