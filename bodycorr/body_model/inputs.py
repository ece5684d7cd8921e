"""The training bodies of a model: result folders found, flagged ones left out, fits read and rest-posed.

A model is built from ``correspond`` / ``fit`` result folders and ``batch`` folders (every ``done`` or
``skipped`` entry of their manifest). Results the pipeline flagged as likely failures are left out
unless asked for (a collapsed or wrong fit would become a mode of its own); every result left out is
listed with its reason. All results must be fits of one template (the same vertices).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from data_schema.errors import InputError

log = logging.getLogger(__name__)

#: A model needs at least this many bodies: the mean and one mode (the difference of two bodies).
MIN_BODIES = 2
#: Result kinds (``.bodycorr-result`` marker) that hold one fit.
FIT_KINDS = ("correspond", "fit", "batch-item", "result")
#: The postures a body can be learned in: put back into the template's rest posture, or as fitted.
POSTURES = ("rest", "posed")


@dataclass(frozen=True)
class ResultItem:
    """One result folder that may become a training body."""

    id: str
    folder: Path
    flagged: bool = False
    flags: tuple = ()
    report: dict = field(default_factory=dict, compare=False, repr=False)


def _one_result(folder: Path, sid: str | None = None) -> ResultItem:
    from data_schema.result_folder import read_report

    report = read_report(folder)
    flags = tuple(str(f) for f in report.get("flags") or ())
    return ResultItem(id=sid or folder.name, folder=folder, flagged=bool(report.get("flagged") or flags),
                      flags=flags, report=report)


def collect_results(paths, include_flagged: bool = False) -> tuple[list[ResultItem], list[dict]]:
    """The results named by ``paths`` (result folders and batch folders).

    Returns
    -------
    used : the results to learn from, in the order given (a batch's in its manifest's order).
    left_out : ``{"id", "result", "reason"}`` for each result not used (flagged, failed, not finished).

    Raises
    ------
    InputError : a path that is not a bodycorr result or batch folder.
    """
    from data_schema.result_folder import MARKER, inside, marker_kind

    from ..measurements.table import is_batch_folder, manifest_entries

    used, left_out = [], []
    for p in paths:
        folder = Path(p)
        if not folder.is_dir():
            raise InputError("folder not found" if not folder.exists() else "is not a folder", path=folder,
                             hint="give result folders written by 'bodycorr correspond', 'fit' or 'batch'")
        if is_batch_folder(folder):
            for e in manifest_entries(folder):
                sid = str(e.get("id", ""))
                status = str(e.get("status", ""))
                out = inside(folder, str(e.get("out", sid)))
                where = str(out or folder / sid)
                if status not in ("done", "skipped"):
                    left_out.append({"id": sid, "result": where,
                                     "reason": f"{status}: {e.get('reason') or 'no result'}"})
                elif out is None:
                    left_out.append({"id": sid, "result": where, "reason": "its path leads out of the batch folder"})
                else:
                    used.append(_one_result(out, sid))
            continue
        kind = marker_kind(folder)
        if kind is None:
            raise InputError(f"is not a bodycorr result (no {MARKER} marker)", path=folder,
                             hint="give result folders written by 'bodycorr correspond', 'fit' or 'batch'")
        if kind not in FIT_KINDS:
            raise InputError(f"is a bodycorr {kind} folder, not a result or batch folder", path=folder)
        used.append(_one_result(folder))
    ids = [r.id for r in used]
    if len(set(ids)) != len(ids):  # two batches with the same scan names: tell them apart by folder
        used = [ResultItem(str(r.folder), r.folder, r.flagged, r.flags, r.report) for r in used]
    if not include_flagged:
        for r in used:
            if r.flagged:
                left_out.append({"id": r.id, "result": str(r.folder), "reason": "flagged: " + "; ".join(r.flags)})
        used = [r for r in used if not r.flagged]
    return used, left_out


def check_count(n: int, n_left_out: int = 0, flagged: int = 0) -> None:
    """Refuse (InputError) fewer than :data:`MIN_BODIES` training bodies, saying why."""
    if n >= MIN_BODIES:
        return
    why = f"{n} usable result{'s' if n != 1 else ''}"
    if n_left_out:
        why += f" ({n_left_out} left out"
        why += f", {flagged} of them flagged: --include-flagged uses those)" if flagged else ")"
    raise InputError(f"a body model needs at least {MIN_BODIES} fitted bodies; got {why}",
                     hint="give more result folders, or a batch folder")


@dataclass(frozen=True, eq=False)
class TrainingBodies:
    """The training bodies of a model, all in the template's topology (meters)."""

    vertices: np.ndarray        # (N, n, 3)
    ids: list
    items: list                 # the ResultItems used
    template: object            # data_schema.template.Template
    left_out: list              # {"id", "result", "reason"}
    posture: str                # "rest" or "posed"
    info: list = field(default_factory=list)   # per body: the rest-posing's info (rest posture only)


def read_bodies(items, posture: str = "rest", template=None, left_out=(), progress: bool = False) -> TrainingBodies:
    """Read the fits of ``items`` (from :func:`collect_results`), put into the rest posture (``"rest"``,
    :mod:`bodycorr.measurements.rest`) or as fitted (``"posed"``, the scan's frame, meters).

    Templates are checked first (every fit must be of one template). A fit that cannot be rest-posed is
    left out (listed with its reason).
    """
    from data_schema.result import read_result
    from data_schema.units import UNIT_SCALE, normalize_units

    from ..measurements.rest import rest_body_from_fit, template_for_report

    if posture not in POSTURES:
        raise InputError(f"posture must be one of {POSTURES}, got {posture!r}")
    left_out = list(left_out)
    items = list(items)
    # the templates, cheaply from the reports, before reading any arrays
    templates = [template_for_report(r.report, template, r.folder) for r in items]
    names = {}
    for r, t in zip(items, templates):
        names.setdefault((t.name, len(t.vertices)), []).append(r.id)
    if len(names) > 1:
        parts = ", ".join(f"{len(v)} of template {k[0]!r} ({k[1]} vertices, e.g. {v[0]})" for k, v in names.items())
        raise InputError(f"the results are fits of different templates: {parts}; a model is learned from fits of "
                         "one template", hint="build one model per template")
    flagged = sum(1 for e in left_out if str(e.get("reason", "")).startswith("flagged"))
    check_count(len(items), len(left_out), flagged)
    it = items
    if progress:
        from tqdm import tqdm
        it = tqdm(items, desc="read fits", unit="fit", leave=False)
    verts, used, info = [], [], []
    for r, tmpl in zip(it, templates):
        try:
            corr, report = read_result(r.folder)
            fitted = np.asarray(corr.fitted_vertices, float) * UNIT_SCALE[normalize_units(corr.units)]
            if len(fitted) != len(tmpl.vertices):
                raise InputError(f"the fit has {len(fitted)} vertices but its template {tmpl.name!r} has "
                                 f"{len(tmpl.vertices)}", path=r.folder)
            if posture == "rest":
                body = rest_body_from_fit(fitted, tmpl, report, r.folder)
                verts.append(body.vertices)
                info.append(body.info)
            else:
                verts.append(fitted)
            used.append(r)
        except InputError as e:
            log.warning("%s: left out: %s", r.id, e)
            left_out.append({"id": r.id, "result": str(r.folder), "reason": str(e)})
    check_count(len(used), len(left_out), flagged)
    return TrainingBodies(vertices=np.stack(verts), ids=[r.id for r in used], items=used, template=templates[0],
                          left_out=left_out, posture=posture, info=info)


__all__ = ["FIT_KINDS", "MIN_BODIES", "POSTURES", "ResultItem", "TrainingBodies", "check_count", "collect_results",
           "read_bodies"]
