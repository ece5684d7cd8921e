"""The quality measures of a statistical shape model, and posture leakage.

The three standard measures (Styner et al. 2003, "Evaluation of 3D correspondence methods for model
building"; Davies' thesis): **compactness** (the share of the training variance the first k modes
explain), **generalisation** (how well a model learned without a body reconstructs it with k modes:
here leave-one-subject-out, so a person's other postures never help), **specificity** (how close
random bodies of the k-mode model lie to the nearest training body: a model that makes impossible
bodies scores badly). Distances between bodies are the mean over vertices of the distance between
corresponding vertices (meters), as in those papers.

Ours, **posture leakage**: for each mode, how much a subject's coefficient moves across its postures
(the pooled within-subject standard deviation) against the spread between subjects (the standard
deviation of the subjects' mean coefficients). A posture-free model keeps this small: a person is
one point of the shape space, whatever the posture. :func:`subject_direction_leakage` measures the same
along the directions of the subjects' mean bodies instead of the model's modes.

And for bodies with known generating parameters (``bodycorr synth``), :func:`parameters_explained`:
how much of each parameter the first k coefficients predict (cross-validated R^2 of a linear map).
"""
from __future__ import annotations

import numpy as np

from data_schema.body_model import BodyModel

from .learn import align_bodies, learn_model

#: Random bodies drawn per number of modes for specificity.
SPECIFICITY_SAMPLES = 200
#: Folds of the cross-validation in :func:`parameters_explained`.
R2_FOLDS = 5
#: :func:`subject_direction_leakage` keeps the directions of the subjects' means whose singular value is
#: at least this share of the first (G subjects' means span at most G - 1 directions; the last is zero
#: up to rounding).
SUBJECT_RANK_TOLERANCE = 1e-6


def body_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Mean distance between corresponding vertices of bodies ``a`` (..., n, 3) and ``b`` (..., n, 3)."""
    return np.mean(np.linalg.norm(np.asarray(a, float) - np.asarray(b, float), axis=-1), axis=-1)


def compactness(model: BodyModel) -> np.ndarray:
    """(k,) the share of the training variance explained by the first 1..k modes."""
    return np.cumsum(model.explained_variance_ratio)


def _reconstruct(model: BodyModel, aligned: np.ndarray, k: int) -> np.ndarray:
    return model.body(model.coefficients(aligned, k)) if k > 0 else np.broadcast_to(model.mean, aligned.shape)


def generalisation(bodies: np.ndarray, groups, ks, scale: bool = False) -> dict:
    """Leave-one-group-out reconstruction error against the number of modes.

    For each group (subject): a model of the other groups' bodies (Procrustes + PCA, as
    :func:`bodycorr.body_model.build_model`), the group's bodies aligned to its mean and reconstructed
    with the first k modes; the error of a body is :func:`body_distance` to its reconstruction.

    Parameters
    ----------
    bodies : (N, n, 3) bodies (not yet aligned).
    groups : (N,) the subject of each body (at least 2 different).
    ks : numbers of modes (those above a training set's N - 1 use all its modes).
    scale : align with a uniform scale.

    Returns
    -------
    ``{"k": [...], "mean_m": [...], "sd_m": [...], "per_group_m": {group: [...]}}``: the mean (and
    standard deviation) over all held-out bodies of their error, for each k.
    """
    from lmnet.alignment import procrustes

    X = np.asarray(bodies, float)
    g = np.asarray(groups)
    ks = [int(k) for k in ks]
    labels = list(dict.fromkeys(g.tolist()))
    if len(labels) < 2:
        raise ValueError("generalisation needs bodies of at least 2 subjects")
    errors = np.zeros((len(X), len(ks)))
    per_group = {}
    for lab in labels:
        test = g == lab
        aligned, _ = align_bodies(X[~test], scale=scale)
        model = learn_model(aligned, np.zeros((0, 3), np.int64), n_components=len(aligned) - 1)
        for i in np.flatnonzero(test):
            r, t = procrustes(X[i], model.mean, allow_reflection=False, scale=scale)
            body = X[i] @ r + t
            errors[i] = [body_distance(body, _reconstruct(model, body, min(k, model.n_components))) for k in ks]
        per_group[str(lab)] = [float(e) for e in errors[test].mean(axis=0)]
    return {"k": ks, "mean_m": [float(e) for e in errors.mean(axis=0)],
            "sd_m": [float(e) for e in errors.std(axis=0)], "per_group_m": per_group}


def specificity(model: BodyModel, training: np.ndarray, ks, rng: np.random.Generator,
                n_samples: int = SPECIFICITY_SAMPLES) -> dict:
    """Distance of random bodies of the first k modes to the nearest training body, against k.

    Parameters
    ----------
    model : the model.
    training : (N, n, 3) its training bodies, aligned as they were for learning it.
    ks : numbers of modes (at most the model's).
    rng : the random generator of the samples.

    Returns
    -------
    ``{"k": [...], "mean_m": [...], "sd_m": [...]}`` over the samples.
    """
    T = np.asarray(training, float)
    out = {"k": [], "mean_m": [], "sd_m": []}
    for k in ks:
        k = int(min(k, model.n_components))
        samples, _ = model.sample(n_samples, rng, k)
        nearest = np.array([body_distance(s[None], T).min() for s in samples])
        out["k"].append(k)
        out["mean_m"].append(float(nearest.mean()))
        out["sd_m"].append(float(nearest.std()))
    return out


def posture_leakage(coefficients: np.ndarray, groups, n_modes: int = 5) -> dict:
    """Within-subject against between-subject spread of each of the first modes' coefficients.

    Parameters
    ----------
    coefficients : (N, k) the bodies' coefficients (any unit: the ratio does not depend on it).
    groups : (N,) the subject of each body; subjects with one body add nothing to the within spread.
    n_modes : the first modes measured.

    Returns
    -------
    ``{"within_sd": [...], "between_sd": [...], "ratio": [...], "ratio_all": r}`` per mode: the pooled
    within-subject standard deviation (across each subject's postures), the standard deviation of the
    subjects' mean coefficients, their ratio; ``ratio_all``: the same over the modes together (square
    root of the summed within variances over the summed between variances).
    """
    C = np.asarray(coefficients, float)
    g = np.asarray(groups)
    m = min(int(n_modes), C.shape[1])
    C = C[:, :m]
    labels = list(dict.fromkeys(g.tolist()))
    if len(labels) < 2:
        raise ValueError("posture leakage needs bodies of at least 2 subjects")
    means = np.array([C[g == lab].mean(axis=0) for lab in labels])
    dev = np.concatenate([C[g == lab] - C[g == lab].mean(axis=0) for lab in labels])
    dof = max(len(C) - len(labels), 1)
    within_var = np.sum(dev ** 2, axis=0) / dof
    between_var = means.var(axis=0, ddof=1)
    ratio = np.sqrt(within_var / np.where(between_var > 0, between_var, np.nan))
    total = between_var.sum()
    return {"within_sd": [float(x) for x in np.sqrt(within_var)],
            "between_sd": [float(x) for x in np.sqrt(between_var)], "ratio": [float(x) for x in ratio],
            "ratio_all": float(np.sqrt(within_var.sum() / total)) if total > 0 else float("nan")}


def subject_direction_leakage(aligned: np.ndarray, groups, rank_tolerance: float = SUBJECT_RANK_TOLERANCE) -> dict:
    """Posture leakage along the directions that separate the subjects' mean bodies, whatever the model.

    PCA modes beyond the first (subjects - 1) cannot be between-subject directions (the subjects' means
    span at most that many; RESULTS.md, issue 18), so the leakage of a model's modes mixes what the
    bodies do with how many subjects there are. Here the directions are the principal axes of the
    subjects' mean bodies themselves (an SVD of the centred means), the best a model of these bodies
    could give the subjects; every body is projected onto them and :func:`posture_leakage` compares
    the within-subject and between-subject spread of those projections.

    Parameters
    ----------
    aligned : (N, n, 3) bodies aligned to each other (:func:`bodycorr.body_model.learn.align_bodies`).
    groups : (N,) the subject of each body (at least 2 different).
    rank_tolerance : directions whose singular value is below this share of the first are left out
        (the means' span has fewer dimensions than subjects - 1).

    Returns
    -------
    :func:`posture_leakage`'s dict over the directions, plus ``"singular_values"`` (meters, over all
    coordinates of the centred subject means).
    """
    X = np.asarray(aligned, float).reshape(len(aligned), -1)
    g = np.asarray(groups)
    labels = list(dict.fromkeys(g.tolist()))
    if len(labels) < 2:
        raise ValueError("subject direction leakage needs bodies of at least 2 subjects")
    means = np.array([X[g == lab].mean(axis=0) for lab in labels])
    centre = means.mean(axis=0)
    _, sv, vt = np.linalg.svd(means - centre, full_matrices=False)
    keep = sv > rank_tolerance * sv[0]
    coefficients = (X - centre) @ vt[keep].T                       # (N, directions)
    out = posture_leakage(coefficients, g, int(keep.sum()))
    out["singular_values"] = [float(s) for s in sv]
    return out


def parameters_explained(coefficients: np.ndarray, parameters: np.ndarray, ks, folds: int = R2_FOLDS) -> np.ndarray:
    """Cross-validated R^2 of each known parameter predicted linearly from the first k coefficients.

    Parameters
    ----------
    coefficients : (N, k_max) the bodies' coefficients.
    parameters : (N, p) the parameters that generated them.
    ks : numbers of modes.

    Returns
    -------
    (len(ks), p) R^2 (scikit-learn ``LinearRegression``, ``cross_val_predict`` over ``folds`` folds).
    """
    from sklearn.linear_model import LinearRegression
    from sklearn.metrics import r2_score
    from sklearn.model_selection import KFold, cross_val_predict

    C = np.asarray(coefficients, float)
    P = np.asarray(parameters, float)
    cv = KFold(folds, shuffle=True, random_state=0)
    out = np.zeros((len(ks), P.shape[1]))
    for i, k in enumerate(ks):
        pred = cross_val_predict(LinearRegression(), C[:, :int(k)], P, cv=cv)
        out[i] = r2_score(P, pred, multioutput="raw_values")
    return out


__all__ = ["SPECIFICITY_SAMPLES", "body_distance", "compactness", "generalisation", "parameters_explained",
           "posture_leakage", "specificity", "subject_direction_leakage"]
