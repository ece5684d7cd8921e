"""Landmark files: JSON points ``{"units": "m", "landmarks": {"head": [x, y, z], ...}}``.

Points are in the scan's own frame and units. Extra keys are allowed and kept (``options``
for the 8 predicted alternatives, ``meta``...). The schema is ``schemas/landmarks.schema.json``.
Also reads vertex-id tables ``{"units", "order", "vertex_ids": {name: id}}`` such as
``../shared/data/*/landmarks.json``.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .atomic import write_json
from .errors import CorruptFileError, LandmarkError, MissingFileError
from .landmarks import LANDMARK_NAMES, N_LANDMARKS, as_array, as_dict
from .schemas import validate
from .units import normalize_units


def _read_json(path: Path) -> object:
    if not path.is_file():
        raise MissingFileError("file not found", path=path)
    try:
        return json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise CorruptFileError(f"not valid JSON ({e})", path=path) from None


def read_landmarks(path: str | Path) -> tuple[np.ndarray, str, dict]:
    """Read a landmark file. Returns ``(points (14, 3), units, document)`` in the file's units."""
    path = Path(path)
    doc = _read_json(path)
    validate(doc, "landmarks", path=path)
    try:
        points = as_array(doc["landmarks"])
    except LandmarkError as e:
        raise LandmarkError(e.problem, path=path, hint=e.hint) from None
    return points, normalize_units(doc["units"]), doc


def landmarks_document(points: np.ndarray, units: str, **extra) -> dict:
    """The landmark-file document for ``points`` (14, 3) in ``units``; ``extra`` keys are added."""
    doc = {"units": normalize_units(units), "landmarks": as_dict(points)}
    doc.update(extra)
    return doc


def write_landmarks(path: str | Path, points: np.ndarray, units: str, **extra) -> Path:
    """Write a landmark file (atomically); ``extra`` keys such as ``options`` are stored too."""
    path = Path(path)
    doc = landmarks_document(points, units, **extra)
    validate(doc, "landmarks", path=path)
    return write_json(path, doc)


def read_vertex_id_table(path: str | Path) -> tuple[np.ndarray, str]:
    """Read ``{"units", "order", "vertex_ids": {name: id}}``; returns ``(ids (14,), units)``."""
    path = Path(path)
    doc = _read_json(path)
    if not isinstance(doc, dict) or "vertex_ids" not in doc:
        raise LandmarkError("not a landmark vertex-id table (no 'vertex_ids')", path=path)
    table = doc["vertex_ids"]
    missing = [n for n in LANDMARK_NAMES if n not in table]
    if missing:
        raise LandmarkError(f"missing landmarks: {', '.join(missing)}", path=path)
    ids = np.array([int(table[n]) for n in LANDMARK_NAMES], dtype=np.int64)
    assert ids.shape == (N_LANDMARKS,)
    return ids, normalize_units(doc.get("units", "m"))
