"""The rigged template record: mesh, 14 landmark vertex ids, 17-bone skeleton, skinning weights.

On disk a template is one compressed NPZ file (``*.template.npz``) holding the arrays below and a
``header`` JSON string with ``{"format": "bodycorr-template", "version": 1, ...}``. The schema of the
header is ``schemas/template_header.schema.json``; array shapes are checked on load.

========================  ===============  ==========================================
array                     dtype, shape     meaning
========================  ===============  ==========================================
``vertices``              float64 (n, 3)   rest mesh, meters, upright +y, facing +z,
                                           subject's left at +x
``faces``                 int64 (m, 3)     triangles, outward (counter-clockwise)
``landmark_ids``          int64 (14,)      vertex id of each landmark, canonical order
``joints``                float64 (18, 3)  rest joint positions (see ``skeleton``)
``weights``               float64 (n, 17)  skinning weights, rows sum to 1
``source_vertex_ids``     int64 (n,)       optional: vertex id in the source mesh the
                                           template was built from (MakeHuman base.obj
                                           for the default template), to apply its targets
``interior``              bool (n,)        optional: vertices no scan has, lining a cavity
                                           (the default template's mouth behind the
                                           lips): the dense fit gives them no data term
========================  ===============  ==========================================
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import skeleton as sk
from .errors import SchemaError
from .landmarks import N_LANDMARKS
from .npz_files import reading_npz, write_npz
from .schemas import validate

TEMPLATE_FORMAT = "bodycorr-template"
TEMPLATE_VERSION = 1


@dataclass(frozen=True, eq=False)
class Template:
    """A rigged human template. Arrays are read-only views; build a new record to change one."""

    vertices: np.ndarray
    faces: np.ndarray
    landmark_ids: np.ndarray
    joints: np.ndarray
    weights: np.ndarray
    name: str = "template"
    meta: dict = field(default_factory=dict)
    source_vertex_ids: np.ndarray | None = None
    interior: np.ndarray | None = None

    def __post_init__(self):
        v = np.ascontiguousarray(self.vertices, dtype=np.float64)
        f = np.ascontiguousarray(self.faces, dtype=np.int64)
        lm = np.ascontiguousarray(self.landmark_ids, dtype=np.int64)
        j = np.ascontiguousarray(self.joints, dtype=np.float64)
        w = np.ascontiguousarray(self.weights, dtype=np.float64)
        problems = []
        if v.ndim != 2 or v.shape[1] != 3 or len(v) == 0:
            problems.append(f"vertices must be (n, 3), got {v.shape}")
        if f.ndim != 2 or f.shape[1] != 3 or len(f) == 0:
            problems.append(f"faces must be (m, 3), got {f.shape}")
        elif len(v) and (f.min() < 0 or f.max() >= len(v)):
            problems.append("faces index vertices that do not exist")
        if lm.shape != (N_LANDMARKS,):
            problems.append(f"landmark_ids must be ({N_LANDMARKS},), got {lm.shape}")
        elif len(v) and (lm.min() < 0 or lm.max() >= len(v)):
            problems.append("landmark_ids index vertices that do not exist")
        if j.shape != (sk.N_JOINTS, 3):
            problems.append(f"joints must be ({sk.N_JOINTS}, 3), got {j.shape}")
        if w.shape != (len(v), sk.N_BONES):
            problems.append(f"weights must be ({len(v)}, {sk.N_BONES}), got {w.shape}")
        else:
            if w.min() < 0:
                problems.append("weights must be non-negative")
            if not np.allclose(w.sum(axis=1), 1.0, atol=1e-6):
                problems.append("weight rows must sum to 1")
        for a in (v, j, w):
            if not np.all(np.isfinite(a)):
                problems.append("arrays must be finite")
                break
        src = None
        if self.source_vertex_ids is not None:
            src = np.ascontiguousarray(self.source_vertex_ids, dtype=np.int64)
            if src.shape != (len(v),):
                problems.append(f"source_vertex_ids must be ({len(v)},), got {src.shape}")
            elif len(src) and src.min() < 0:
                problems.append("source_vertex_ids must be non-negative")
        inside = None
        if self.interior is not None:
            inside = np.asarray(self.interior)
            if inside.shape != (len(v),) or inside.dtype != bool:
                problems.append(f"interior must be a ({len(v)},) bool mask, got {inside.dtype} {inside.shape}")
            inside = np.ascontiguousarray(inside, dtype=bool)
        if problems:
            raise SchemaError("invalid template: " + "; ".join(problems), path=self.meta.get("path"))
        if inside is not None:
            inside.setflags(write=False)
            object.__setattr__(self, "interior", inside)
        if src is not None:
            src.setflags(write=False)
            object.__setattr__(self, "source_vertex_ids", src)
        for name, a in (("vertices", v), ("faces", f), ("landmark_ids", lm), ("joints", j), ("weights", w)):
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def landmarks(self) -> np.ndarray:
        """(14, 3) rest positions of the landmarks."""
        return self.vertices[self.landmark_ids]

    @property
    def height(self) -> float:
        """Standing height (extent along +y) in meters."""
        return float(np.ptp(self.vertices[:, 1]))

    @property
    def dominant_bone(self) -> np.ndarray:
        """Index of the bone with the largest weight, per vertex."""
        return np.argmax(self.weights, axis=1)

    def header(self) -> dict:
        return {
            "format": TEMPLATE_FORMAT,
            "version": TEMPLATE_VERSION,
            "name": self.name,
            "units": "m",
            "frame": {"up": "+y", "front": "+z", "left": "+x"},
            "joint_names": list(sk.JOINT_NAMES),
            "joint_parents": list(sk.JOINT_PARENTS),
            "bone_names": list(sk.BONE_NAMES),
            "bone_joints": [list(b) for b in sk.BONE_JOINTS],
            "meta": {k: v for k, v in self.meta.items() if k != "path"},
        }


def save_template(template: Template, path: str | Path) -> Path:
    """Write a template to one compressed NPZ file (atomically)."""
    optional = {k: a for k, a in (("source_vertex_ids", template.source_vertex_ids), ("interior", template.interior))
                if a is not None}
    return write_npz(path, template.header(), vertices=template.vertices, faces=template.faces,
                     landmark_ids=template.landmark_ids, joints=template.joints, weights=template.weights,
                     **optional)


def load_template(path: str | Path) -> Template:
    """Read a template written by :func:`save_template`; checks its schema and arrays."""
    path = Path(path)
    with reading_npz(path, "template",
                     hint="give a *.template.npz written by bodycorr, or omit --template for the default") as z:
        header = json.loads(str(z["header"]))
        arrays = {k: z[k] for k in ("vertices", "faces", "landmark_ids", "joints", "weights")}
        for k in ("source_vertex_ids", "interior"):
            if k in z.files:
                arrays[k] = z[k]
    validate(header, "template_header", path=path)
    if header["version"] != TEMPLATE_VERSION:
        raise SchemaError(f"template version {header['version']} is not supported (expected {TEMPLATE_VERSION})",
                          path=path)
    if tuple(header["joint_names"]) != sk.JOINT_NAMES or tuple(header["bone_names"]) != sk.BONE_NAMES:
        raise SchemaError("template skeleton differs from bodycorr's 17-bone skeleton", path=path)
    meta = dict(header.get("meta", {}))
    meta["path"] = str(path)
    return Template(name=header.get("name", path.stem), meta=meta, **arrays)
