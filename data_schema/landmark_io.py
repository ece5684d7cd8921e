"""Landmark files: JSON points ``{"units": "m", "landmarks": {"head": [x, y, z], ...}}``.

Points are in the scan's own frame and units. Extra keys are allowed and kept (``options``
for the 8 predicted alternatives, ``meta``...). The schema is ``schemas/landmarks.schema.json``.
Also reads vertex-id tables ``{"units", "order", "vertex_ids": {name: id}}`` such as
``../shared/data/*/landmarks.json``.
"""
from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from .atomic import write_json
from .json_files import read_json_file
from .errors import LandmarkError
from .landmarks import LANDMARK_NAMES, N_LANDMARKS, as_array, as_dict
from .schemas import validate
from .units import normalize_units

#: Landmark files are a few kB; a file far larger is not one (and is not read into memory whole).
MAX_LANDMARK_FILE_BYTES = 16 * 2**20


def _read_json(path: Path) -> object:
    return read_json_file(path, "landmark file", MAX_LANDMARK_FILE_BYTES)


class LandmarkFile(NamedTuple):
    """A landmark file as read: still a ``(points, units, document)`` tuple for unpacking."""

    #: (14, 3) float, in the file's units, in :data:`~data_schema.landmarks.LANDMARK_NAMES` order.
    points: np.ndarray
    #: the file's units (``m``, ``cm``, ``mm``, ``in``).
    units: str
    #: the whole JSON document (``options``, ``meta`` and any other key kept).
    document: dict


def read_landmarks(path: str | Path) -> LandmarkFile:
    """Read a landmark file: its points (14, 3) in the file's units, the units and the document."""
    path = Path(path)
    doc = _read_json(path)
    validate(doc, "landmarks", path=path)
    try:
        points = as_array(doc["landmarks"])
    except LandmarkError as e:
        raise LandmarkError(e.problem, path=path, hint=e.hint) from None
    except (OverflowError, TypeError, ValueError) as e:  # a 401-digit number overflows float64
        raise LandmarkError(f"coordinates are not usable numbers ({str(e)[:120]})", path=path) from None
    if not np.all(np.isfinite(points)):
        raise LandmarkError("coordinates must be finite numbers", path=path)
    return LandmarkFile(points, normalize_units(doc["units"]), doc)


#: A landmark lies on the body's surface; a median distance beyond this (meters) from the scan's
#: vertices means the file is in other units or another frame. (Predicted landmarks are on the
#: surface; careful manual ones within a few cm.)
MAX_LANDMARK_OFFSET_M = 0.10
#: A single landmark this far (meters) from the surface is reported (a typo in one coordinate).
FLAG_LANDMARK_OFFSET_M = 0.05


def check_landmarks_on_scan(points: np.ndarray, units: str, scan_vertices_m: np.ndarray,
                            path: object | None = None) -> list[str]:
    """Check that landmarks (``points`` in ``units``) lie on a scan (vertices in meters).

    Raises
    ------
    LandmarkError when their median distance to the scan exceeds :data:`MAX_LANDMARK_OFFSET_M`,
    naming the units that would fit if there are any (meters labelled "cm" and the like).

    Returns
    -------
    Warnings (one line each) for single landmarks farther than :data:`FLAG_LANDMARK_OFFSET_M`.
    """
    from scipy.spatial import cKDTree

    from .units import UNIT_SCALE

    tree = cKDTree(np.asarray(scan_vertices_m, float))
    units = normalize_units(units)

    def offsets(scale: float) -> np.ndarray:
        return tree.query(np.asarray(points, float) * scale)[0]

    d = offsets(UNIT_SCALE[units])
    median = float(np.median(d))
    if median > MAX_LANDMARK_OFFSET_M:
        fits = [u for u, sc in UNIT_SCALE.items() if u != units and np.median(offsets(sc)) <= MAX_LANDMARK_OFFSET_M / 2]
        hint = (f"in {fits[0]!r} they would lie on the scan: fix the file's \"units\"" if fits
                else "give them in the scan's own frame and units")
        raise LandmarkError(f"read as {units!r}, the landmarks lie {median:.3g} m (median) from the scan's surface",
                            path=path, hint=hint)
    return [f"landmark {name} lies {1000 * x:.0f} mm from the scan's surface"
            for name, x in zip(LANDMARK_NAMES, d) if x > FLAG_LANDMARK_OFFSET_M]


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
    if not isinstance(table, dict):
        raise LandmarkError("'vertex_ids' must be an object {name: vertex id}", path=path)
    missing = [n for n in LANDMARK_NAMES if n not in table]
    if missing:
        raise LandmarkError(f"missing landmarks: {', '.join(missing)}", path=path)
    bad = [n for n in LANDMARK_NAMES if isinstance(table[n], bool) or not isinstance(table[n], int)
           or not 0 <= table[n] < 2**62]
    if bad:
        raise LandmarkError(f"vertex ids must be non-negative integers ({bad[0]}: {str(table[bad[0]])[:40]})",
                            path=path)
    ids = np.array([int(table[n]) for n in LANDMARK_NAMES], dtype=np.int64)
    assert ids.shape == (N_LANDMARKS,)
    units = doc.get("units", "m")
    if not isinstance(units, str):
        raise LandmarkError("'units' must be a string", path=path)
    return ids, normalize_units(units)
