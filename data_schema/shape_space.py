"""The shape space of a template: a linear model of its rest-pose bodies (mean + principal components).

A body of the space is ``mean + sum_c beta_c * components[c]``, for the template's vertices and its
18 joints together (the skeleton follows the shape). Coefficients are in units of each component's
standard deviation in the population it was learned from, so ``|beta_c| <= 3`` is the usual range.

On disk: one compressed NPZ (``*.shapespace.npz``) with a JSON ``header``
``{"format": "bodycorr-shape-space", "version": 1, "template", "n_vertices", "n_components",
"explained_variance_ratio", "source"}`` and the arrays

=======================  ==================  ===========================================
array                    dtype, shape        meaning
=======================  ==================  ===========================================
``mean_vertices``        float64 (n, 3)      mean rest body, meters
``mean_joints``          float64 (18, 3)     its joints
``vertex_components``    float32 (k, n, 3)   one standard deviation of each component
``joint_components``     float32 (k, 18, 3)  the same for the joints
=======================  ==================  ===========================================
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import SchemaError
from .npz_files import reading_npz, write_npz
from .skeleton import N_JOINTS

SHAPE_SPACE_FORMAT = "bodycorr-shape-space"
SHAPE_SPACE_VERSION = 1


@dataclass(frozen=True, eq=False)
class ShapeSpace:
    """Mean body and components (each one standard deviation long) of a template's shape space."""

    mean_vertices: np.ndarray        # (n, 3)
    mean_joints: np.ndarray          # (18, 3)
    vertex_components: np.ndarray    # (k, n, 3)
    joint_components: np.ndarray     # (k, 18, 3)
    template: str = "template"
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        mv = np.asarray(self.mean_vertices, np.float64)
        mj = np.asarray(self.mean_joints, np.float64)
        vc = np.asarray(self.vertex_components, np.float64)
        jc = np.asarray(self.joint_components, np.float64)
        n = len(mv)
        if mv.ndim != 2 or mv.shape[1] != 3 or mj.shape != (N_JOINTS, 3) or vc.ndim != 3 \
                or vc.shape[1:] != (n, 3) or jc.shape != (len(vc), N_JOINTS, 3):
            raise SchemaError(f"invalid shape space arrays: mean {mv.shape}, joints {mj.shape}, "
                              f"components {vc.shape}, joint components {jc.shape}", path=self.meta.get("path"))
        if not all(np.all(np.isfinite(a)) for a in (mv, mj, vc, jc)):
            raise SchemaError("shape space arrays must be finite", path=self.meta.get("path"))
        for name, a in (("mean_vertices", mv), ("mean_joints", mj), ("vertex_components", vc),
                        ("joint_components", jc)):
            a.setflags(write=False)
            object.__setattr__(self, name, a)

    @property
    def n_components(self) -> int:
        return len(self.vertex_components)

    def body(self, coefficients: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Rest vertices (n, 3) and joints (18, 3) of the coefficients (k,) (fewer: the rest are 0)."""
        b = np.asarray(coefficients, float)
        k = len(b)
        return (self.mean_vertices + np.tensordot(b, self.vertex_components[:k], axes=1),
                self.mean_joints + np.tensordot(b, self.joint_components[:k], axes=1))

    def project(self, vertices: np.ndarray) -> np.ndarray:
        """Least-squares coefficients (k,) of a rest body (n, 3) in this space."""
        A = self.vertex_components.reshape(self.n_components, -1).T
        coef, *_ = np.linalg.lstsq(A, (np.asarray(vertices, float) - self.mean_vertices).ravel(), rcond=None)
        return coef

    def header(self) -> dict:
        return {"format": SHAPE_SPACE_FORMAT, "version": SHAPE_SPACE_VERSION, "template": self.template,
                "n_vertices": int(len(self.mean_vertices)), "n_components": self.n_components,
                **{k: v for k, v in self.meta.items() if k != "path"}}


def save_shape_space(space: ShapeSpace, path: str | Path) -> Path:
    """Write a shape space to one compressed NPZ file (atomically)."""
    return write_npz(path, space.header(), mean_vertices=space.mean_vertices, mean_joints=space.mean_joints,
                     vertex_components=space.vertex_components.astype(np.float32),
                     joint_components=space.joint_components.astype(np.float32))


def load_shape_space(path: str | Path) -> ShapeSpace:
    """Read a shape space written by :func:`save_shape_space`."""
    path = Path(path)
    with reading_npz(path, "shape space",
                     hint="give a *.shapespace.npz written by bodycorr (tools/build_shape_space.py)") as z:
        header = json.loads(str(z["header"]))
        arrays = {k: z[k] for k in ("mean_vertices", "mean_joints", "vertex_components", "joint_components")}
    if not isinstance(header, dict) or header.get("format") != SHAPE_SPACE_FORMAT:
        raise SchemaError("not a bodycorr shape space file (wrong format name)", path=path)
    if header.get("version") != SHAPE_SPACE_VERSION:
        raise SchemaError(f"shape space version {header.get('version')} is not supported", path=path)
    meta = {k: v for k, v in header.items() if k not in ("format", "version", "template", "n_vertices", "n_components")}
    meta["path"] = str(path)
    return ShapeSpace(template=str(header.get("template", "template")), meta=meta, **arrays)


__all__ = ["ShapeSpace", "save_shape_space", "load_shape_space", "SHAPE_SPACE_FORMAT", "SHAPE_SPACE_VERSION"]
