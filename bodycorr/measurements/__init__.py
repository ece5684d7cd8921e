"""Body measurements from any posture: the fitted body put back into the template's rest posture
and measured there, as a tape measure would on a person standing still.

::

    import bodycorr
    doc = bodycorr.measure("result/")          # a correspond / fit result folder, or a PipelineResult
    doc["measurements"]["waist_circumference"]  # meters

* :mod:`.rest` -- a result's fitted body in the rest posture (skeleton refitted, skinning inverted);
* :mod:`.take` -- the definitions (``data_schema.measurements``) evaluated on it;
* :mod:`.tape` -- planar cuts and convex-hull perimeters;
* :mod:`.table` -- a batch folder's results as one CSV table;
* :mod:`.picture` -- where each measurement was taken, as a PNG.

The shipped definitions (``bodycorr/assets/measurements.json``) name joints and landmarks only, so
they hold for every template, including those written by ``bodycorr template``.
"""
from __future__ import annotations

import functools
from pathlib import Path

DEFAULT_DEFINITIONS_FILE = "measurements.json"


def default_definitions_path() -> Path:
    """The shipped definitions file."""
    from bodycorr.assets import asset_path

    return asset_path(DEFAULT_DEFINITIONS_FILE)


@functools.lru_cache(maxsize=1)
def _default_definitions() -> dict:
    from data_schema.measurements import read_definitions

    return read_definitions(default_definitions_path())


def definitions(extra=None) -> dict:
    """The shipped definitions merged with ``extra`` (a path to a definitions file, or a mapping
    ``{name: definition or None}``)."""
    from data_schema.measurements import merge_definitions, read_definitions

    if isinstance(extra, (str, Path)):
        extra = read_definitions(extra)
    return merge_definitions(dict(_default_definitions()), extra)


def rest_body_of(result, template=None):
    """The rest body of a result: a folder path, or a :class:`bodycorr.pipeline.PipelineResult`."""
    from .rest import rest_body_from_folder, rest_body_from_pipeline

    if isinstance(result, (str, Path)):
        return rest_body_from_folder(result, template=template)
    return rest_body_from_pipeline(result)


def document(taken: dict, body) -> dict:
    """The measurements document (format ``bodycorr-measurements``) of taken measurements."""
    from data_schema.measurements import MEASUREMENTS_FORMAT, VERSION

    notes = {n: t.note for n, t in taken.items() if t.note}
    doc = {"format": MEASUREMENTS_FORMAT, "version": VERSION, "units": "m", "posture": "rest",
           "measurements": {n: (None if t.value is None else round(float(t.value), 5)) for n, t in taken.items()},
           "rest_pose": dict(body.info)}
    if notes:
        doc["notes"] = notes
    return doc


def measure(result, definitions_file=None, template=None, return_body: bool = False):
    """Measure a fitted body in the template's rest posture.

    Parameters
    ----------
    result : a ``correspond`` / ``fit`` result folder (path) or a ``PipelineResult``.
    definitions_file : a definitions file (or mapping) merged over the shipped definitions.
    template : the template the fit was made with, when it is not the default one (path or Template).
    return_body : also return the rest body and the taken measurements (for pictures).

    Returns
    -------
    dict ``{"format": "bodycorr-measurements", "version": 1, "units": "m", "posture": "rest",
    "measurements": {name: meters}, "rest_pose": {...}}``; with ``return_body`` a tuple
    ``(doc, body, taken)``.
    """
    from .take import take_all

    defs = definitions(definitions_file)
    body = rest_body_of(result, template=template)
    taken = take_all(defs, body)
    doc = document(taken, body)
    return (doc, body, taken) if return_body else doc


__all__ = ["default_definitions_path", "definitions", "document", "measure", "rest_body_of"]
