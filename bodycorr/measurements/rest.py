"""The fitted body of a result in the template's rest posture, ready to be measured.

A ``correspond`` / ``fit`` result folder holds the fitted template (``correspondence.npz``:
``fitted_vertices``, in the scan's units and frame), the posture stage's 72 parameters
(``report.json`` ``params``) and, when the template has a shape space, the posture-and-shape
stage's coefficients (``report.json`` ``posture_shape.coefficients``), but not that stage's final
skeleton. So the rest body of the fit is rebuilt (the shape-space body of those coefficients, else
the template's own rest body), the skeleton that skins it best onto the fitted vertices is refitted
from the stored parameters (:func:`fitting.rest_pose.fit_skeleton`), and the fitted vertices are put
through the inverse of their skinning into the rest posture (:func:`fitting.rest_pose.rest_pose`),
the dense stage's detail included, at the body's own size.

The hip bones (pelvis -> hip joint) are rigid in a real body (one pelvis), so their fitted turn is
kept as shape: a fit that raises the hip joints to give a long-legged rest body short legs keeps
them short in the rest posture (on FAUST without this the rest body stood 7 cm taller than the
person).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from data_schema.errors import InputError
from data_schema.skeleton import BONE_NAMES

#: Bones whose fitted turn relative to their parent is shape, not posture (rigid in a real body).
RIGID_BONES = ("r_hip", "l_hip")


@dataclass(frozen=True, eq=False)
class RestBody:
    """A fitted body in the template's rest posture (meters, template frame: +y up, +z front)."""

    vertices: np.ndarray          # (n, 3)
    faces: np.ndarray             # (m, 3)
    joints: np.ndarray            # (18, 3)
    landmark_ids: np.ndarray      # (14,)
    weights: np.ndarray           # (n, 17)
    info: dict = field(default_factory=dict)
    fitted: np.ndarray | None = None   # (n, 3) the fit itself, in its posture (meters, the scan's frame)


def _rest_shape(template, coefficients):
    """The rest body and joints the fit skinned: the shape-space body of ``coefficients`` when the
    template has the shipped shape space, else the template's own."""
    from ..assets import shape_space_for

    space = shape_space_for(template) if coefficients is not None else None
    if space is None:
        return np.asarray(template.vertices, float), np.asarray(template.joints, float), "template"
    beta = np.asarray(coefficients, float)
    k = min(len(beta), len(space.vertex_components))
    V = space.mean_vertices + np.tensordot(beta[:k], space.vertex_components[:k], axes=1)
    J = space.mean_joints + np.tensordot(beta[:k], space.joint_components[:k], axes=1)
    return np.asarray(V, float), np.asarray(J, float), "shape space"


def rest_body(fitted_vertices: np.ndarray, template, params=None, coefficients=None,
              rest_vertices=None, rest_joints=None) -> RestBody:
    """A fitted template (meters) put into its rest posture.

    Parameters
    ----------
    fitted_vertices : (n, 3) the fitted template, meters (any frame).
    template : its :class:`data_schema.template.Template`.
    params : (72,) a start for the skeleton (e.g. the stored posture fit); default: the rest pose.
    coefficients : the posture-and-shape stage's shape coefficients, if any.
    rest_vertices, rest_joints : the exact rest body of the fit, when known (skips rebuilding it).
    """
    from fitting import rest_pose as rp
    from fitting.skeleton import N_PARAMS

    P = np.asarray(fitted_vertices, float)
    if len(P) != len(template.vertices):
        raise InputError(f"the fit has {len(P)} vertices but the template {template.name!r} has "
                         f"{len(template.vertices)}", hint="give the template the fit was made with (--template)")
    if rest_vertices is None:
        V, J, source = _rest_shape(template, coefficients)
    else:
        V, J, source = np.asarray(rest_vertices, float), np.asarray(rest_joints, float), "given"
    x0 = None
    if params is not None:
        x0 = np.asarray(params, float)
        if x0.shape != (N_PARAMS,) or not np.all(np.isfinite(x0)):
            x0 = None
    keep = [BONE_NAMES.index(b) for b in RIGID_BONES]
    fit = rp.fit_skeleton(P, V, J, template.weights, x0, mirror_pairs=[keep])
    try:
        verts, joints = rp.rest_pose(P, template.weights, J, fit.params, keep_bones=keep)
    except ValueError as e:
        raise InputError(f"the fit cannot be put into the rest posture ({e})") from None
    info = {"rest_body": source, "skeleton_rms_m": round(fit.rms, 5), "scale": round(float(fit.params[4]), 5),
            "kept_bones": list(RIGID_BONES)}
    return RestBody(vertices=verts, faces=np.asarray(template.faces, np.int64), joints=joints,
                    landmark_ids=np.asarray(template.landmark_ids, np.int64),
                    weights=np.asarray(template.weights, float), info=info, fitted=P)


def template_for_report(report: dict, template, folder: Path):
    """The template a result was fitted with: ``template`` (a Template or a path) if given, else the
    one its report names (the default template, or a ``*.template.npz`` path that exists)."""
    from ..assets import default_template

    if template is not None:
        if isinstance(template, (str, Path)):
            from data_schema.template import load_template
            return load_template(template)
        return template
    default = default_template()
    name = report.get("template")
    if name in (None, default.name):
        return default
    p = Path(str(name))
    if p.suffix == ".npz" and p.is_file():
        from data_schema.template import load_template
        return load_template(p)
    from ..assets import DEFAULT_TEMPLATE_FILE
    if p.name == DEFAULT_TEMPLATE_FILE:  # ``fit`` names the default template by its path, on another machine too
        return default

    raise InputError(f"the result was fitted with template {name!r}, which is not the default one", path=folder,
                     hint="give it with --template PATH")


def read_fit(folder: str | Path, template=None):
    """A ``correspond`` / ``fit`` result folder's fit: ``(fitted vertices (n, 3) in meters, the
    template, the report)``. Raises :class:`InputError` for a folder that is not such a result."""
    from data_schema.result import read_result
    from data_schema.result_folder import MARKER, marker_kind
    from data_schema.units import UNIT_SCALE, normalize_units

    folder = Path(folder)
    if not folder.is_dir():
        raise InputError("is not a folder", path=folder, hint="give a folder written by 'bodycorr correspond' or 'fit'")
    kind = marker_kind(folder)
    if kind is None:
        raise InputError(f"is not a bodycorr result (no {MARKER} marker)", path=folder,
                         hint="give a folder written by 'bodycorr correspond', 'fit' or 'batch'")
    if kind in ("batch", "batch-work"):
        raise InputError(f"is a bodycorr {kind} folder, not one scan's result", path=folder)
    corr, report = read_result(folder)
    scale = UNIT_SCALE[normalize_units(corr.units)]
    tmpl = template_for_report(report, template, folder)
    return np.asarray(corr.fitted_vertices, float) * scale, tmpl, report


def rest_body_from_folder(folder: str | Path, template=None) -> RestBody:
    """The rest body of a ``correspond`` / ``fit`` result folder (see the module docstring).

    Raises :class:`InputError` for a folder that is not such a result.
    """
    folder = Path(folder)
    fitted, tmpl, report = read_fit(folder, template)
    return rest_body_from_fit(fitted, tmpl, report, folder)


def rest_body_from_fit(fitted: np.ndarray, tmpl, report: dict, folder: str | Path = "") -> RestBody:
    """The rest body of a fit read by :func:`read_fit` (its report's posture parameters and
    shape-space coefficients rebuild the rest body; see the module docstring)."""
    ps = report.get("posture_shape")
    coefficients = ps.get("coefficients") if isinstance(ps, dict) else None
    params = report.get("params")
    try:
        params = None if params is None else np.asarray(params, float)
    except (TypeError, ValueError):
        params = None
    body = rest_body(fitted, tmpl, params=params, coefficients=coefficients)
    body.info.update({"result": str(folder), "template": tmpl.name, "scan": report.get("scan")})
    return body


def rest_body_from_pipeline(result) -> RestBody:
    """The rest body of an in-memory :class:`bodycorr.pipeline.PipelineResult` (its exact skeleton
    and rest body are known: no rebuilding needed, the skeleton is still refitted to the dense fit)."""
    best = result.best
    ps = best.posture_shape
    if ps is not None:
        body = rest_body(best.shape.vertices, result.template, params=ps.params,
                         rest_vertices=ps.rest_vertices, rest_joints=ps.rest_joints)
    else:
        body = rest_body(best.shape.vertices, result.template, params=best.posture.params)
    body.info.update({"template": result.template.name, "scan": str(result.scan.path or "")})
    return body


__all__ = ["RIGID_BONES", "RestBody", "read_fit", "rest_body", "rest_body_from_fit", "rest_body_from_folder",
           "rest_body_from_pipeline", "template_for_report"]
