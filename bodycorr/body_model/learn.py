"""Learning a body model: bodies aligned by generalised Procrustes, then a scikit-learn PCA; projection.

* :func:`align_bodies` -- generalised Procrustes of bodies in one topology (proper rotations, with or
  without a uniform scale per body; :func:`lmnet.alignment.generalized_procrustes`);
* :func:`learn_model` -- the :class:`data_schema.body_model.BodyModel` of aligned bodies (PCA);
* :func:`align_to_model` / :func:`project` -- one body aligned to a model's mean and described by its
  coefficients, with the residual the kept modes do not explain.

Alignment without scale keeps a body's size as shape (stature is the first thing anthropometry
measures); with scale the model holds proportions only.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from data_schema.body_model import BodyModel

#: Rounds of generalised Procrustes (bodies in one topology converge in a few).
GPA_ITERATIONS = 20
#: Stop when the mean body moves less than this (meters).
GPA_TOLERANCE = 1e-7
#: Default share of the training variance the kept modes explain.
DEFAULT_VARIANCE = 0.98


def align_bodies(bodies: np.ndarray, scale: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """Generalised Procrustes of (N, n, 3) bodies: every body rotated and moved (and with ``scale``
    uniformly scaled) onto their common mean, iterated; no reflections (a mirrored body is another
    body). Returns the aligned bodies (N, n, 3) and their mean (n, 3)."""
    from lmnet.alignment import generalized_procrustes

    aligned, _, _ = generalized_procrustes(np.asarray(bodies, float), allow_reflection=False,
                                           iterations=GPA_ITERATIONS, tol=GPA_TOLERANCE, scale=scale)
    return aligned, aligned.mean(axis=0)


def _n_kept(ratio: np.ndarray, n_components: int | None, variance: float | None) -> int:
    if n_components is not None:
        return int(min(max(int(n_components), 0), len(ratio)))
    v = DEFAULT_VARIANCE if variance is None else float(variance)
    cum = np.cumsum(ratio)
    return int(min(np.searchsorted(cum, v - 1e-12) + 1, len(ratio)))


def learn_model(aligned: np.ndarray, faces: np.ndarray, *, n_components: int | None = None,
                variance: float | None = None, template: str = "template", meta: dict | None = None) -> BodyModel:
    """A body model of aligned bodies (scikit-learn PCA, exact SVD).

    Parameters
    ----------
    aligned : (N, n, 3) bodies aligned to each other (:func:`align_bodies`), N >= 2.
    faces : (m, 3) their triangles.
    n_components : keep this many modes (at most N - 1); or
    variance : keep the fewest modes that explain this share of the variance (default
        :data:`DEFAULT_VARIANCE`).
    template, meta : recorded in the model.
    """
    from sklearn.decomposition import PCA

    X = np.asarray(aligned, float)
    N, n, _ = X.shape
    if N < 2:
        raise ValueError("a model needs at least 2 bodies")
    flat = X.reshape(N, -1)
    pca = PCA(n_components=N - 1, svd_solver="full").fit(flat)
    total = float(np.sum(np.var(flat, axis=0, ddof=1)))
    ratio = pca.explained_variance_ / total if total > 0 else np.zeros(N - 1)
    k = _n_kept(ratio, n_components, variance)
    var = pca.explained_variance_[:k]
    sd = np.sqrt(var)
    coefficients = pca.transform(flat)[:, :k] / np.where(sd > 0, sd, 1.0)
    return BodyModel(mean=pca.mean_.reshape(n, 3), components=pca.components_[:k].reshape(k, n, 3),
                     explained_variance=var, faces=faces, total_variance=total, template=template,
                     training_coefficients=coefficients, meta=dict(meta or {}))


def model_scale(model: BodyModel) -> bool:
    """Whether the model's bodies were aligned with a scale (its header's ``alignment.scale``)."""
    a = model.meta.get("alignment")
    return bool(a.get("scale")) if isinstance(a, dict) else False


def align_to_model(model: BodyModel, vertices: np.ndarray, scale: bool | None = None) -> np.ndarray:
    """A body (n, 3) rigidly aligned (with ``scale``, default the model's setting, also scaled) to the
    model's mean."""
    from lmnet.alignment import procrustes

    V = np.asarray(vertices, float)
    r, t = procrustes(V, model.mean, allow_reflection=False, scale=model_scale(model) if scale is None else scale)
    return V @ r + t


@dataclass(frozen=True, eq=False)
class Projection:
    """One body described by a model."""

    coefficients: np.ndarray     # (k,) standard deviations
    residual_m: float            # root mean square vertex distance, aligned body -> its reconstruction
    aligned: np.ndarray          # (n, 3) the body aligned to the model's mean
    reconstruction: np.ndarray   # (n, 3) the model's body of those coefficients


def project(model: BodyModel, vertices: np.ndarray, n_components: int | None = None) -> Projection:
    """The coefficients of a body (n, 3, the model's topology, meters) in the model, after aligning it
    to the mean as the training bodies were; ``n_components``: use only the first modes."""
    V = np.asarray(vertices, float)
    if V.shape != model.mean.shape:
        raise ValueError(f"the body has {len(V)} vertices, the model {model.n_vertices}")
    aligned = align_to_model(model, V)
    coef = model.coefficients(aligned, n_components)
    rec = model.body(coef)
    res = float(np.sqrt(np.mean(np.sum((aligned - rec) ** 2, axis=1))))
    return Projection(coefficients=coef, residual_m=res, aligned=aligned, reconstruction=rec)


__all__ = ["DEFAULT_VARIANCE", "Projection", "align_bodies", "align_to_model", "learn_model", "model_scale",
           "project"]
