"""From fitted scans to a posture-free statistical body model (``bodycorr model``).

::

    from bodycorr.body_model import build_model, project_result
    model, report = build_model(["batch_out/"])             # rest-posed, Procrustes-aligned, PCA
    save_body_model(model, "bodies.npz")                     # data_schema.body_model
    p = project_result("batch_out/tr_reg_007", model)       # p.coefficients, p.residual_m

Every fitted body is put back into the template's rest posture (:mod:`bodycorr.measurements.rest`:
the skeleton refitted to the fit, the skinning inverted), so the model learns shape, not posture;
``posture="posed"`` learns from the fits as they are, for comparison.

* :mod:`.inputs` -- result and batch folders, flagged results left out, fits read and rest-posed;
* :mod:`.learn` -- generalised Procrustes, scikit-learn PCA, projection;
* :mod:`.quality` -- compactness, generalisation, specificity, posture leakage;
* :mod:`.picture` -- the mean and the first modes at -3 / +3 standard deviations.
The model file format is :mod:`data_schema.body_model`.
"""
from __future__ import annotations

import datetime

import numpy as np

from data_schema.body_model import BodyModel, load_body_model, save_body_model

from .inputs import MIN_BODIES, TrainingBodies, collect_results, read_bodies
from .learn import Projection, align_bodies, align_to_model, learn_model, project
from .quality import (compactness, generalisation, parameters_explained, posture_leakage, specificity,
                      subject_direction_leakage)

#: What the model's header says made it.
SOURCE = "bodycorr model build"


def model_from_bodies(bodies: TrainingBodies, *, scale: bool = False, n_components: int | None = None,
                      variance: float | None = None) -> tuple[BodyModel, np.ndarray]:
    """A model of training bodies (:func:`bodycorr.body_model.inputs.read_bodies`). Returns the model and
    the aligned training bodies (N, n, 3)."""
    aligned, _ = align_bodies(bodies.vertices, scale=scale)
    flagged = {r.id: r.flagged for r in bodies.items}
    meta = {"posture": bodies.posture,
            "alignment": {"method": "generalised-procrustes", "scale": bool(scale), "reflection": False},
            "n_training": len(bodies.ids),
            "training": [{"id": i, "result": str(r.folder), "flagged": flagged[i]}
                         for i, r in zip(bodies.ids, bodies.items)],
            "left_out": [{k: str(v) for k, v in e.items()} for e in bodies.left_out],
            "created": datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds"),
            "source": SOURCE}
    model = learn_model(aligned, bodies.template.faces, n_components=n_components, variance=variance,
                        template=bodies.template.name, meta=meta)
    return model, aligned


def build_model(results, *, posture: str = "rest", scale: bool = False, n_components: int | None = None,
                variance: float | None = None, include_flagged: bool = False, template=None,
                progress: bool = False) -> tuple[BodyModel, TrainingBodies]:
    """The body model of result / batch folders (see the module docstring).

    Parameters
    ----------
    results : paths of ``correspond`` / ``fit`` result folders and ``batch`` folders.
    posture : ``"rest"`` (each fit put into the template's rest posture) or ``"posed"``.
    scale : generalised Procrustes with a uniform scale per body (the model then holds proportions only).
    n_components, variance : the modes kept (:func:`bodycorr.body_model.learn.learn_model`).
    include_flagged : also learn from results the pipeline flagged.
    template : the template of the fits, if not the default one (a path or a Template).

    Returns
    -------
    The model and its training bodies (ids, results used and left out, rest-posing info).

    Raises
    ------
    InputError : no results, fewer than 2 usable ones, fits of different templates.
    """
    items, left_out = collect_results(results, include_flagged=include_flagged)
    bodies = read_bodies(items, posture=posture, template=template, left_out=left_out, progress=progress)
    model, _ = model_from_bodies(bodies, scale=scale, n_components=n_components, variance=variance)
    return model, bodies


def project_result(result, model: BodyModel, template=None, n_components: int | None = None) -> Projection:
    """The coefficients of one result folder's fitted body in ``model``, the body in the model's
    posture (rest-posed for a rest model); InputError for a fit of another template."""
    from data_schema.errors import InputError

    from ..measurements.rest import read_fit, rest_body_from_fit

    fitted, tmpl, report = read_fit(result, template)
    if tmpl.name != model.template or len(fitted) != model.n_vertices:
        raise InputError(f"the result is a fit of template {tmpl.name!r} ({len(fitted)} vertices) but the model is "
                         f"of {model.template!r} ({model.n_vertices} vertices)", path=result)
    if model.meta.get("posture", "rest") == "rest":
        fitted = rest_body_from_fit(fitted, tmpl, report, result).vertices
    return project(model, fitted, n_components)


__all__ = ["MIN_BODIES", "BodyModel", "Projection", "TrainingBodies", "align_bodies", "align_to_model",
           "build_model", "collect_results", "compactness", "generalisation", "learn_model", "load_body_model",
           "model_from_bodies", "parameters_explained", "posture_leakage", "project", "project_result",
           "read_bodies", "save_body_model", "specificity", "subject_direction_leakage"]
