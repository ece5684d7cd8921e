"""The statistical body model: a mean body and principal modes of a population in the template's topology.

A body of the model is ``mean + sum_c beta_c sqrt(var_c) components[c]``: ``components`` are unit
vectors (orthonormal when flattened to ``3 n``), ``explained_variance`` their variances (m^2, summed
over the coordinates of a body), and the coefficients ``beta`` are in standard deviations, so
``|beta_c| <= 3`` is the usual range and ``beta ~ N(0, I)`` samples the population.

On disk: one compressed NPZ (``*.npz``, no pickles) with a JSON ``header`` (schema
``body_model_header.schema.json``)::

    {"format": "bodycorr-body-model", "version": 1, "units": "m", "template": "makehuman-default",
     "n_vertices": 13380, "n_components": 12, "posture": "rest" | "posed",
     "alignment": {"method": "generalised-procrustes", "scale": false, "reflection": false},
     "explained_variance": [...], "explained_variance_ratio": [...], "total_variance": 0.61,
     "n_training": 50, "training": [{"id": "tr_reg_000", "result": "/abs/path", "flagged": false}],
     "left_out": [{"id": ..., "result": ..., "reason": "flagged: ..."}], "created": "...", "source": "..."}

and the arrays

==========================  ==================  ==============================================
array                       dtype, shape        meaning
==========================  ==================  ==============================================
``mean``                    float64 (n, 3)      mean body, meters, template frame
``components``              float64 (k, n, 3)   unit principal directions
``explained_variance``      float64 (k,)        variance of each direction, m^2
``faces``                   int64 (m, 3)        the template's triangles
``training_coefficients``   float64 (N, k)      the training bodies' coefficients (std. dev.)
==========================  ==================  ==============================================

``explained_variance_ratio`` is each mode's share of the training bodies' total variance
(``total_variance``, m^2), so the ratios of the kept modes sum to at most 1.

This module holds the record and its linear maths (body of coefficients, coefficients of an aligned
body, samples); aligning a body to the model before projecting it is the application's
(``bodycorr.body_model``).
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .errors import InputError, SchemaError
from .npz_files import reading_npz, write_npz
from .schemas import validate

BODY_MODEL_FORMAT = "bodycorr-body-model"
BODY_MODEL_VERSION = 1
#: Header keys the record itself sets (the others are kept in ``meta``).
_OWN_KEYS = ("format", "version", "units", "template", "n_vertices", "n_components", "explained_variance",
             "explained_variance_ratio", "total_variance")
#: Header JSON larger than this is not a body model header (a header lists its training bodies:
#: a few hundred bytes each).
MAX_HEADER_BYTES = 64 * 2**20


@dataclass(frozen=True, eq=False)
class BodyModel:
    """A mean body and unit principal directions with their variances (see the module docstring)."""

    mean: np.ndarray                    # (n, 3)
    components: np.ndarray              # (k, n, 3) unit directions
    explained_variance: np.ndarray      # (k,) m^2
    faces: np.ndarray                   # (m, 3)
    total_variance: float = 0.0         # m^2, of the training bodies (0: unknown)
    template: str = "template"
    training_coefficients: np.ndarray | None = None   # (N, k)
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        mean = np.asarray(self.mean, np.float64)
        comps = np.asarray(self.components, np.float64)
        var = np.asarray(self.explained_variance, np.float64).reshape(-1)
        faces = np.asarray(self.faces, np.int64)
        where = self.meta.get("path")
        n = len(mean)
        if mean.ndim != 2 or mean.shape[1] != 3 or n < 3 or comps.ndim != 3 or comps.shape[1:] != (n, 3) \
                or var.shape != (len(comps),):
            raise SchemaError(f"invalid body model arrays: mean {mean.shape}, components {comps.shape}, "
                              f"variances {var.shape}", path=where)
        if faces.ndim != 2 or faces.shape[1] != 3 or (faces.size and (faces.min() < 0 or faces.max() >= n)):
            raise SchemaError(f"invalid body model faces {faces.shape} for {n} vertices", path=where)
        if not all(np.all(np.isfinite(a)) for a in (mean, comps, var)) or np.any(var < 0):
            raise SchemaError("body model arrays must be finite and the variances not negative", path=where)
        arrays = {"mean": mean, "components": comps, "explained_variance": var, "faces": faces}
        if self.training_coefficients is not None:
            tc = np.asarray(self.training_coefficients, np.float64)
            if tc.ndim != 2 or tc.shape[1] != len(comps) or not np.all(np.isfinite(tc)):
                raise SchemaError(f"invalid training coefficients {tc.shape} for {len(comps)} modes", path=where)
            arrays["training_coefficients"] = tc
        for name, a in arrays.items():
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        object.__setattr__(self, "total_variance", float(self.total_variance))

    @property
    def n_components(self) -> int:
        return len(self.components)

    @property
    def n_vertices(self) -> int:
        return len(self.mean)

    @property
    def standard_deviations(self) -> np.ndarray:
        """(k,) standard deviation of each mode, meters."""
        return np.sqrt(self.explained_variance)

    @property
    def explained_variance_ratio(self) -> np.ndarray:
        """(k,) each mode's share of the training bodies' total variance (NaN if unknown)."""
        if self.total_variance <= 0:
            return np.full(self.n_components, np.nan)
        return self.explained_variance / self.total_variance

    def body(self, coefficients: np.ndarray) -> np.ndarray:
        """Vertices (n, 3) of the coefficients (k',) in standard deviations, k' <= k (the rest 0);
        or (N, n, 3) of (N, k') coefficients."""
        b = np.asarray(coefficients, float)
        k = b.shape[-1]
        if k > self.n_components:
            raise ValueError(f"{k} coefficients for a model of {self.n_components} modes")
        scaled = b * self.standard_deviations[:k]
        return self.mean + np.tensordot(scaled, self.components[:k], axes=1)

    def coefficients(self, aligned: np.ndarray, n_components: int | None = None) -> np.ndarray:
        """Coefficients (k,) in standard deviations of a body (n, 3) already aligned to the mean;
        (N, k) for (N, n, 3). The orthogonal projection onto the first ``n_components`` modes."""
        k = self.n_components if n_components is None else int(n_components)
        d = np.asarray(aligned, float) - self.mean
        flat = d.reshape(*d.shape[:-2], -1)
        proj = flat @ self.components[:k].reshape(k, -1).T
        sd = self.standard_deviations[:k]
        return np.divide(proj, sd, out=np.zeros_like(proj), where=sd > 0)

    def sample(self, n: int, rng: np.random.Generator,
               n_components: int | None = None) -> tuple[np.ndarray, np.ndarray]:
        """``n`` random bodies (n, nv, 3) of the first ``n_components`` modes (default all), with their
        coefficients (n, k) drawn from N(0, 1)."""
        k = self.n_components if n_components is None else int(n_components)
        beta = rng.standard_normal((int(n), k))
        return self.body(beta), beta

    def header(self) -> dict:
        ratio = self.explained_variance_ratio
        return {"format": BODY_MODEL_FORMAT, "version": BODY_MODEL_VERSION, "units": "m", "template": self.template,
                "n_vertices": self.n_vertices, "n_components": self.n_components,
                "explained_variance": [float(v) for v in self.explained_variance],
                "explained_variance_ratio": [None if not np.isfinite(r) else float(r) for r in ratio],
                "total_variance": self.total_variance,
                **{k: v for k, v in self.meta.items() if k != "path"}}


def save_body_model(model: BodyModel, path: str | Path) -> Path:
    """Write a body model to one compressed NPZ file (atomically, with the user's umask)."""
    path = Path(path)
    header = model.header()
    validate(header, "body_model_header", path=path)
    arrays = {"mean": model.mean, "components": model.components, "explained_variance": model.explained_variance,
              "faces": model.faces}
    if model.training_coefficients is not None:
        arrays["training_coefficients"] = model.training_coefficients
    return write_npz(path, header, **arrays)


def is_body_model_file(path: str | Path) -> bool:
    """True if ``path`` is a file whose header names the body model format (any version)."""
    try:
        with reading_npz(path, "body model") as z:
            header = json.loads(str(z["header"]))
    except InputError:  # missing, not a file, or not a readable NPZ with a JSON header: not a body model
        return False
    return isinstance(header, dict) and header.get("format") == BODY_MODEL_FORMAT


def load_body_model(path: str | Path) -> BodyModel:
    """Read a body model written by :func:`save_body_model` (SchemaError / MissingFileError otherwise)."""
    path = Path(path)
    with reading_npz(path, "body model", hint="give a model written by 'bodycorr model build'") as z:
        text = str(z["header"])
        if len(text) > MAX_HEADER_BYTES:
            raise ValueError("header too large")
        header = json.loads(text)
        arrays = {k: z[k] for k in ("mean", "components", "explained_variance", "faces")}
        tc = z["training_coefficients"] if "training_coefficients" in z.files else None
    if not isinstance(header, dict) or header.get("format") != BODY_MODEL_FORMAT:
        raise SchemaError("not a bodycorr body model file (wrong format name)", path=path,
                          hint="give a model written by 'bodycorr model build'")
    if header.get("version") != BODY_MODEL_VERSION:
        raise SchemaError(f"body model version {header.get('version')} is not supported (this bodycorr reads "
                          f"version {BODY_MODEL_VERSION})", path=path)
    validate(header, "body_model_header", path=path)
    if header["n_vertices"] != len(arrays["mean"]) or header["n_components"] != len(arrays["components"]):
        raise SchemaError("the body model's header does not match its arrays", path=path)
    meta = {k: v for k, v in header.items() if k not in _OWN_KEYS}
    meta["path"] = str(path)
    return BodyModel(template=str(header["template"]), total_variance=float(header.get("total_variance") or 0.0),
                     training_coefficients=tc, meta=meta, **arrays)


__all__ = ["BODY_MODEL_FORMAT", "BODY_MODEL_VERSION", "BodyModel", "is_body_model_file", "load_body_model",
           "save_body_model"]
