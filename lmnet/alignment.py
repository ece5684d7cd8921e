"""Rigid alignment: orthogonal Procrustes (with or without reflection, optionally with a uniform scale),
generalised Procrustes, trimmed ICP."""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


def procrustes(src: np.ndarray, dst: np.ndarray, allow_reflection: bool = False,
               weights: np.ndarray | None = None, scale: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Rotation ``R`` (3, 3) and translation ``t`` minimising ``sum w |src @ R + t - dst|^2``.

    With ``allow_reflection`` the best orthogonal matrix (det +-1) is returned. With ``scale`` the
    best similarity: ``R`` is then ``s`` times an orthogonal matrix (``s > 0``, the uniform scale
    ``trace(S) / sum w |src - c_src|^2`` of Umeyama's solution, S the singular values kept).
    """
    src = np.asarray(src, float)
    dst = np.asarray(dst, float)
    w = np.ones(len(src)) if weights is None else np.asarray(weights, float)
    w = w / w.sum()
    cs = w @ src
    cd = w @ dst
    h = (src - cs).T @ ((dst - cd) * w[:, None])
    u, sv, vt = np.linalg.svd(h)
    r = u @ vt
    if not allow_reflection and np.linalg.det(r) < 0:
        u[:, -1] *= -1
        sv = sv * np.array([1.0, 1.0, -1.0])
        r = u @ vt
    if scale:
        spread = float(w @ np.sum((src - cs) ** 2, axis=1))
        r = r * (float(sv.sum()) / spread if spread > 0 else 1.0)
    return r, cd - cs @ r


def icp(points: np.ndarray, tree: cKDTree, reference: np.ndarray, iterations: int = 20,
        keep: float = 0.9, tol: float = 1e-6) -> tuple[np.ndarray, np.ndarray, float]:
    """Trimmed rigid ICP (proper rotations only) of ``points`` onto a reference cloud.

    Returns ``(R, t, rms)`` with ``points @ R + t`` aligned; ``keep`` is the fraction of closest
    pairs used each round (robust to missing or extra parts).
    """
    r_tot = np.eye(3)
    t_tot = np.zeros(3)
    x = np.asarray(points, float).copy()
    prev = np.inf
    rms = np.inf
    for _ in range(iterations):
        d, idx = tree.query(x)
        cut = np.quantile(d, keep)
        m = d <= cut
        rms = float(np.sqrt(np.mean(d[m] ** 2)))
        r, t = procrustes(x[m], reference[idx[m]])
        x = x @ r + t
        r_tot = r_tot @ r
        t_tot = t_tot @ r + t
        if prev - rms < tol:
            break
        prev = rms
    return r_tot, t_tot, rms


def generalized_procrustes(shapes: np.ndarray, allow_reflection: bool = True, iterations: int = 8,
                           tol: float = 1e-7, scale: bool = False
                           ) -> tuple[np.ndarray, list[tuple[np.ndarray, np.ndarray]], np.ndarray]:
    """Generalised Procrustes: align every shape to their common mean, iterated (rigid, or with a
    uniform scale per shape).

    Parameters
    ----------
    shapes : (M, L, 3) M corresponding point sets.
    allow_reflection : also allow improper rotations (det -1).
    iterations : at most this many rounds; tol : stop when the mean moves less than this.
    scale : also a uniform scale per shape (``R_m`` is then a scaled rotation). The mean is kept at
        the shapes' average centroid size after each round, so the aligned shapes keep their units
        (without that the mean of scaled shapes shrinks round after round).

    Returns
    -------
    aligned : (M, L, 3) ``shapes[m] @ R_m + t_m``.
    transforms : the M pairs ``(R_m (3, 3), t_m (3,))``.
    reference : (L, 3) the mean the last round aligned to (the first shape to start with).
    """
    shapes = np.asarray(shapes, float)
    ref = shapes[0]
    aligned = shapes.copy()
    transforms = [(np.eye(3), np.zeros(3))] * len(shapes)
    size = float(np.mean([_centroid_size(s) for s in shapes])) if scale else 0.0
    for _ in range(iterations):
        transforms = [procrustes(s, ref, allow_reflection=allow_reflection, scale=scale) for s in shapes]
        aligned = np.stack([s @ r + t for s, (r, t) in zip(shapes, transforms)])
        new = aligned.mean(axis=0)
        if scale:
            c = new.mean(axis=0)
            new = c + (new - c) * (size / max(_centroid_size(new), 1e-300))
        if np.abs(new - ref).max() < tol:
            break
        ref = new
    return aligned, transforms, ref


def _centroid_size(points: np.ndarray) -> float:
    """Root of the summed squared distances of the points to their centroid."""
    return float(np.sqrt(np.sum((points - points.mean(axis=0)) ** 2)))
