"""Body-measurement formats: the definitions file (where each measurement is taken) and the output.

**Definitions** (``*.json``, schema ``measurement_definitions.schema.json``)::

    {"format": "bodycorr-measurement-definitions", "version": 1,
     "measurements": {
        "waist_circumference": {"kind": "circumference",
                                "at": {"between": [{"joint": "spine"}, {"joint": "neck"}], "t": 0.1},
                                "normal": [0, 1, 0],
                                "search": {"to": {...}, "take": "min", "steps": 12}},
        "shoulder_breadth": {"kind": "distance", "points": [{"landmark": "r_shoulder"}, {"landmark": "l_shoulder"}]},
        ...}}

Everything is read on the fitted body in the template's rest posture, in the template's frame (+y
up, +z front, +x the subject's left), in meters. A **point** is ``{"joint": name}`` (one of the 18
joints), ``{"landmark": name}`` (one of the 14 landmarks: the template's landmark vertex),
``{"vertex": id}`` (a vertex of the template; only for templates of that topology) or
``{"between": [point, point], "t": f}`` (``(1 - t) a + t b``), each with an optional ``"offset"``
``[dx, dy, dz]`` in meters. A **direction** is ``[x, y, z]`` or ``{"along": [point, point]}``.

Kinds:

* ``circumference``: a tape measure around the cut of the plane through ``at`` with ``normal``: the
  convex-hull perimeter of the cut's loop that encloses ``at``; ``bones`` (optional) restricts the cut
  to the faces whose vertices all move mostly with those bones; ``search`` (optional) slides the
  plane from ``at`` to ``to`` in ``steps`` positions and keeps the ``min`` or ``max``; ``"on": "fit"``
  measures the same loop (the material points where the rest plane crosses the mesh's edges) on the
  fit in its own posture instead (hull in their least-squares plane; default ``"rest"``);
* ``stature``: the body's extent along +y (the top of the head above the soles);
* ``height``: the height of ``at`` above the soles (the body's lowest point), along +y;
* ``vertical``: the distance along +y between two ``points``;
* ``distance``: the straight distance between two ``points``;
* ``path``: the length of the polyline through ``points`` (a tape pulled taut from point to point).

A user's file is merged over the shipped one (:func:`merge_definitions`): each name maps to a new
definition, or to ``null`` to drop that measurement.

**Measurements** (output, schema ``measurements.schema.json``)::

    {"format": "bodycorr-measurements", "version": 1, "units": "m", "posture": "rest",
     "measurements": {"stature": 1.776, ...}, ...}

A measurement that could not be taken (the plane missed the body) is ``null``, and says why under
``"notes"``.
"""
from __future__ import annotations

from pathlib import Path

from .atomic import write_json
from .errors import CorruptFileError, MissingFileError, SchemaError
from .json_files import read_json_file
from .landmarks import LANDMARK_NAMES
from .schemas import validate
from .skeleton import BONE_NAMES, JOINT_NAMES

DEFINITIONS_FORMAT = "bodycorr-measurement-definitions"
MEASUREMENTS_FORMAT = "bodycorr-measurements"
VERSION = 1
#: A definitions file is a few kilobytes; refuse anything much larger before reading it.
MAX_DEFINITIONS_BYTES = 4 * 2**20


def _check_point(p: dict, where: str, problems: list) -> None:
    if "joint" in p and p["joint"] not in JOINT_NAMES:
        problems.append(f"{where}: unknown joint {p['joint']!r} (joints: {', '.join(JOINT_NAMES)})")
    if "landmark" in p and p["landmark"] not in LANDMARK_NAMES:
        problems.append(f"{where}: unknown landmark {p['landmark']!r} (landmarks: {', '.join(LANDMARK_NAMES)})")
    for k, q in enumerate(p.get("between", ())):
        _check_point(q, f"{where}/between/{k}", problems)


def check_definitions(doc: object, path: object | None = None) -> dict:
    """Validate a definitions document (schema, then joint / landmark / bone names); returns its
    ``measurements`` mapping. Raises :class:`SchemaError` naming the first problem."""
    validate(doc, "measurement_definitions", path=path)
    problems: list[str] = []
    for name, d in doc["measurements"].items():
        if d is None:
            continue
        for key in ("at",):
            if key in d:
                _check_point(d[key], f"{name}/{key}", problems)
        for k, p in enumerate(d.get("points", ())):
            _check_point(p, f"{name}/points/{k}", problems)
        if isinstance(d.get("normal"), dict):
            for k, p in enumerate(d["normal"]["along"]):
                _check_point(p, f"{name}/normal/along/{k}", problems)
        elif isinstance(d.get("normal"), list) and not any(d["normal"]):
            problems.append(f"{name}/normal: the zero vector is no direction")
        if "search" in d:
            _check_point(d["search"]["to"], f"{name}/search/to", problems)
        for b in d.get("bones", ()):
            if b not in BONE_NAMES:
                problems.append(f"{name}/bones: unknown bone {b!r} (bones: {', '.join(BONE_NAMES)})")
    if problems:
        raise SchemaError(f"bad measurement definition: {problems[0]}", path=path)
    return dict(doc["measurements"])


def read_definitions(path: str | Path) -> dict:
    """A definitions file read and checked; returns ``{name: definition or None}``."""
    doc = read_json_file(path, "measurement definitions file", MAX_DEFINITIONS_BYTES)
    return check_definitions(doc, path=path)


def merge_definitions(base: dict, extra: dict | None) -> dict:
    """``base`` with ``extra``'s definitions added or replacing, and its ``null`` names dropped."""
    out = {k: v for k, v in base.items() if v is not None}
    for name, d in (extra or {}).items():
        if d is None:
            out.pop(name, None)
        else:
            out[name] = d
    return out


def check_measurements(doc: object, path: object | None = None) -> dict:
    """Validate a measurements document; returns it."""
    validate(doc, "measurements", path=path)
    return doc


def write_measurements(path: str | Path, doc: dict) -> Path:
    """Write a measurements document (checked first) atomically."""
    check_measurements(doc, path=path)
    return write_json(path, doc)


def read_measurements(path: str | Path) -> dict:
    """A measurements file read and checked."""
    return check_measurements(read_json_file(path, "measurements file", MAX_DEFINITIONS_BYTES), path=path)


def is_measurements_file(path: str | Path) -> bool:
    """True if ``path`` is a measurements file bodycorr wrote (so it may be replaced)."""
    try:
        read_measurements(path)
        return True
    except (SchemaError, MissingFileError, CorruptFileError):
        return False


__all__ = ["DEFINITIONS_FORMAT", "MEASUREMENTS_FORMAT", "VERSION", "check_definitions", "check_measurements",
           "is_measurements_file", "merge_definitions", "read_definitions", "read_measurements",
           "write_measurements"]
