"""Taking the measurements of a definitions mapping on a rest-posed body.

The definitions format is documented in :mod:`data_schema.measurements`; the tape geometry in
:mod:`bodycorr.measurements.tape`. Every function here works in the template's rest frame (+y up),
in meters.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from data_schema.landmarks import LANDMARK_INDEX
from data_schema.skeleton import BONE_NAMES, JOINT_INDEX

from . import tape
from .rest import RestBody

UP = np.array([0.0, 1.0, 0.0])
#: A vertex belongs to a ``bones`` restriction when those bones carry at least this share of its
#: skinning weight.
BONE_SHARE = 0.5
#: Plane positions tried by a ``search`` when the definition gives no ``steps``.
DEFAULT_STEPS = 12


@dataclass(frozen=True, eq=False)
class Taken:
    """One measurement: its value (meters, or None) and where it was taken (for pictures)."""

    name: str
    kind: str
    value: float | None
    polyline: np.ndarray          # (k, 3) the hull (closed) or the measured path, rest frame
    note: str = ""


def point(spec: dict, body: RestBody) -> np.ndarray:
    """The position (3,) of a point definition on the rest body."""
    if "joint" in spec:
        p = body.joints[JOINT_INDEX[spec["joint"]]]
    elif "landmark" in spec:
        p = body.vertices[body.landmark_ids[LANDMARK_INDEX[spec["landmark"]]]]
    elif "vertex" in spec:
        i = int(spec["vertex"])
        if i >= len(body.vertices):
            raise ValueError(f"vertex {i} does not exist (the template has {len(body.vertices)})")
        p = body.vertices[i]
    else:
        a, b = (point(q, body) for q in spec["between"])
        t = float(spec["t"])
        p = (1.0 - t) * a + t * b
    return np.asarray(p, float) + np.asarray(spec.get("offset", (0.0, 0.0, 0.0)), float)


def direction(spec, body: RestBody) -> np.ndarray:
    """A unit direction (3,) of a direction definition."""
    if isinstance(spec, dict):
        a, b = (point(q, body) for q in spec["along"])
        d = b - a
    else:
        d = np.asarray(spec, float)
    n = np.linalg.norm(d)
    if n < 1e-12:
        raise ValueError("the direction is zero (its two points coincide)")
    return d / n


def _faces_of_bones(body: RestBody, bones) -> np.ndarray:
    ids = [BONE_NAMES.index(b) for b in bones]
    member = body.weights[:, ids].sum(axis=1) >= BONE_SHARE
    return body.faces[np.all(member[body.faces], axis=1)]


def _circumference(name: str, d: dict, body: RestBody, meshes: dict) -> Taken:
    import trimesh

    bones = tuple(d.get("bones", ()))
    if bones not in meshes:
        faces = _faces_of_bones(body, bones) if bones else body.faces
        meshes[bones] = trimesh.Trimesh(body.vertices, faces, process=False)
    mesh = meshes[bones]
    normal = direction(d["normal"], body)
    start = point(d["at"], body)
    if "search" in d:
        end = point(d["search"]["to"], body)
        steps = int(d["search"].get("steps", DEFAULT_STEPS))
        origins = [start + t * (end - start) for t in np.linspace(0.0, 1.0, steps)]
        pick = max if d["search"]["take"] == "max" else min
    else:
        origins, pick = [start], min
    tapes = []
    for o in origins:
        t = tape.circumference(mesh.vertices, mesh.faces, o, normal, mesh=mesh)
        if t is not None and t.encloses_anchor:
            tapes.append(t)
    if not tapes:
        return Taken(name, "circumference", None, np.zeros((0, 3)),
                     note="no loop of the cut encloses the anchor point")
    best = pick(tapes, key=lambda t: t.length)
    if d.get("on", "rest") == "fit" and body.fitted is not None:
        carried = tape.carried_circumference(best, body.vertices, mesh.faces, body.fitted)
        if carried is not None:
            return Taken(name, "circumference", carried[0], np.vstack([best.hull, best.hull[:1]]))
    return Taken(name, "circumference", best.length, np.vstack([best.hull, best.hull[:1]]))


def take(name: str, d: dict, body: RestBody, meshes: dict | None = None) -> Taken:
    """One measurement of definition ``d`` on the rest body (see :mod:`data_schema.measurements`)."""
    meshes = {} if meshes is None else meshes
    kind = d["kind"]
    v = body.vertices
    if kind == "circumference":
        return _circumference(name, d, body, meshes)
    if kind == "stature":
        top, low = v[np.argmax(v @ UP)], v[np.argmin(v @ UP)]
        foot = top - ((top - low) @ UP) * UP
        return Taken(name, kind, float((top - low) @ UP), np.stack([foot, top]))
    if kind == "height":
        p = point(d["at"], body)
        floor = float(np.min(v @ UP))
        return Taken(name, kind, float(p @ UP - floor), np.stack([p - (p @ UP - floor) * UP, p]))
    pts = np.stack([point(q, body) for q in d["points"]])
    if kind == "vertical":
        a, b = pts
        return Taken(name, kind, float(abs((a - b) @ UP)), np.stack([a, a - ((a - b) @ UP) * UP]))
    # distance and path: straight segments from point to point.
    return Taken(name, kind, tape.path_length(pts), pts)


def take_all(definitions: dict, body: RestBody) -> dict[str, Taken]:
    """Every measurement of ``definitions`` (``{name: definition}``) on the body; a definition that
    cannot be evaluated (a vertex id the template lacks) gives None with a note."""
    meshes: dict = {}
    out = {}
    for name, d in definitions.items():
        try:
            out[name] = take(name, d, body, meshes)
        except ValueError as e:
            out[name] = Taken(name, d.get("kind", ""), None, np.zeros((0, 3)), note=str(e))
    return out


__all__ = ["Taken", "direction", "point", "take", "take_all"]
