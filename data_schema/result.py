"""The correspondence result: ``correspondence.npz`` + ``report.json`` in one output folder.

``correspondence.npz`` (compressed, no pickles) holds the arrays below and a ``header`` JSON string
``{"format": "bodycorr-correspondence", "version": 1, "units": ..., "template": ..., "scan": ...}``.
Lengths are in the scan's own units (``header["units"]``) and frame, like the scan file.

==============================  ===============  ================================================
array                           dtype, shape     meaning
==============================  ===============  ================================================
``fitted_vertices``             float64 (n, 3)   the template's vertices moved onto the scan
``template_faces``              int64 (m, 3)     the template's triangles (topology of fitted.ply)
``template_to_scan_point``      float64 (n, 3)   for each template vertex, the closest point on
                                                 the scan's surface
``template_to_scan_face``       int64 (n,)       the scan face holding that point
``template_to_scan_distance``   float64 (n,)     distance from the fitted vertex to that point
``scan_to_template_face``       int64 (k,)       for each scan vertex, the template face holding
                                                 the closest point of the fitted template
``scan_to_template_bary``       float64 (k, 3)   its barycentric weights in that face (sum to 1)
``scan_to_template_distance``   float64 (k,)     distance from the scan vertex to that point
``scan_source_ids``             int64 (k,)       index of each scan vertex in the file as read
                                                 (scans are cleaned on load; see ``Scan``)
==============================  ===============  ================================================

``n`` is the number of template vertices, ``k`` the number of (cleaned) scan vertices.

``report.json`` is a JSON object; keys written by ``bodycorr fit``:

* ``format`` (``"bodycorr-fit-report"``), ``version`` (1),
* ``scan`` (path), ``template`` (name or path), ``units`` (of the scan and of all lengths below),
* ``energies``: ``{stage: [values per round]}`` with stages ``landmarks``, ``nearest`` (posture,
  mean squared distance, m^2) and ``shape`` (E_shape in the solver's units),
* ``active_constraints``: list of limit names active at the end (``height_min``, ``height_max``,
  ``head_backward``),
* ``height_m``: the fitted standing height in meters, ``head_angle_deg``,
* ``shape_distance``: the symmetric mean nearest-neighbour distance fitted template <-> scan (units),
* ``posture_distance`` (units) and ``posture_distance_m``: the same distance after posture fitting only,
* ``timings``: ``{stage: seconds}`` (``timings_s``: the same, for older readers),
* ``flags`` (list of strings) and ``flagged`` (any flag), as in ``correspond`` reports,
* ``params``: the 72 posture parameters, ``status``: NLopt results per stage, and any extra keys.

:func:`write_result` writes both atomically; :func:`read_result` reads and validates both.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .atomic import write_json
from .errors import MissingFileError, SchemaError
from .npz_files import reading_npz, write_npz
from .units import normalize_units

RESULT_FORMAT = "bodycorr-correspondence"
REPORT_FORMAT = "bodycorr-fit-report"
RESULT_VERSION = 1

_ARRAYS = {  # name: (dtype kind, trailing shape, length key)
    "fitted_vertices": ("f", (3,), "n"),
    "template_faces": ("i", (3,), "m"),
    "template_to_scan_point": ("f", (3,), "n"),
    "template_to_scan_face": ("i", (), "n"),
    "template_to_scan_distance": ("f", (), "n"),
    "scan_to_template_face": ("i", (), "k"),
    "scan_to_template_bary": ("f", (3,), "k"),
    "scan_to_template_distance": ("f", (), "k"),
    "scan_source_ids": ("i", (), "k"),
}


@dataclass(frozen=True, eq=False)
class Correspondence:
    """Dense correspondence between a fitted template and a scan (see the module docstring)."""

    fitted_vertices: np.ndarray
    template_faces: np.ndarray
    template_to_scan_point: np.ndarray
    template_to_scan_face: np.ndarray
    template_to_scan_distance: np.ndarray
    scan_to_template_face: np.ndarray
    scan_to_template_bary: np.ndarray
    scan_to_template_distance: np.ndarray
    scan_source_ids: np.ndarray
    units: str = "m"
    meta: dict = field(default_factory=dict)

    def __post_init__(self):
        arrays = {}
        for name, (kind, _, _) in _ARRAYS.items():
            a = np.ascontiguousarray(getattr(self, name), dtype=np.float64 if kind == "f" else np.int64)
            a.setflags(write=False)
            arrays[name] = a
            object.__setattr__(self, name, a)
        problems = _check(arrays)
        if problems:
            raise SchemaError("invalid correspondence: " + "; ".join(problems), path=self.meta.get("path"))
        object.__setattr__(self, "units", normalize_units(self.units))

    def scan_points_on_template(self, vertices: np.ndarray | None = None) -> np.ndarray:
        """Each scan vertex's corresponding point on the (fitted, or given) template surface."""
        v = self.fitted_vertices if vertices is None else np.asarray(vertices, float)
        tri = v[self.template_faces[self.scan_to_template_face]]
        return np.einsum("kj,kjc->kc", self.scan_to_template_bary, tri)


def _check(a: dict) -> list[str]:
    problems = []
    sizes = {"n": len(a["fitted_vertices"]), "m": len(a["template_faces"]), "k": len(a["scan_to_template_face"])}
    for name, (_, shape, key) in _ARRAYS.items():
        want = (sizes[key],) + shape
        if a[name].shape != want:
            problems.append(f"{name} must have shape {want}, got {a[name].shape}")
    if problems:
        return problems
    for name, (kind, _, _) in _ARRAYS.items():
        if kind == "f" and not np.all(np.isfinite(a[name])):
            problems.append(f"{name} has non-finite values")
    if sizes["m"] and (a["template_faces"].min() < 0 or a["template_faces"].max() >= sizes["n"]):
        problems.append("template_faces index vertices that do not exist")
    if sizes["k"] and (a["scan_to_template_face"].min() < 0 or a["scan_to_template_face"].max() >= sizes["m"]):
        problems.append("scan_to_template_face indexes faces that do not exist")
    if sizes["n"] and a["template_to_scan_face"].min() < 0:
        problems.append("template_to_scan_face has negative ids")
    b = a["scan_to_template_bary"]
    if len(b) and (b.min() < -1e-6 or not np.allclose(b.sum(axis=1), 1.0, atol=1e-6)):
        problems.append("scan_to_template_bary rows must be non-negative and sum to 1")
    for name in ("template_to_scan_distance", "scan_to_template_distance"):
        if len(a[name]) and a[name].min() < 0:
            problems.append(f"{name} must be non-negative")
    return problems


def write_result(out_dir: str | Path, corr: Correspondence, report: dict) -> tuple[Path, Path]:
    """Write ``correspondence.npz`` and ``report.json`` into ``out_dir`` (created if needed)."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    header = {"format": RESULT_FORMAT, "version": RESULT_VERSION, "units": corr.units,
              **{k: v for k, v in corr.meta.items() if k != "path"}}
    npz = write_npz(out / "correspondence.npz", header, **{name: getattr(corr, name) for name in _ARRAYS})
    rep = {"format": REPORT_FORMAT, "version": RESULT_VERSION, "units": corr.units, **report}
    rj = out / "report.json"
    write_json(rj, jsonable(rep))
    return npz, rj


def jsonable(o):
    """``o`` with numpy arrays and scalars as lists and numbers, non-finite floats as None and any
    other object as its ``str`` (for JSON reports and manifests)."""
    if isinstance(o, dict):
        return {str(k): jsonable(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return jsonable(o.tolist())
    if isinstance(o, np.generic):
        return jsonable(o.item())
    if isinstance(o, float) and not np.isfinite(o):
        return None
    if o is None or isinstance(o, (str, int, float, bool)):
        return o
    return str(o)


def read_result(out_dir: str | Path) -> tuple[Correspondence, dict]:
    """Read and validate ``correspondence.npz`` and ``report.json`` from a folder."""
    out = Path(out_dir)
    npz, rj = out / "correspondence.npz", out / "report.json"
    for p in (npz, rj):
        if not p.is_file():
            raise MissingFileError("file not found", path=p, hint="run 'bodycorr fit' to produce it")
    with reading_npz(npz, "correspondence") as z:
        header = json.loads(str(z["header"]))
        arrays = {name: z[name] for name in _ARRAYS}
    if not isinstance(header, dict) or header.get("format") != RESULT_FORMAT:
        raise SchemaError(f"header format is not {RESULT_FORMAT!r}", path=npz)
    if header.get("version") != RESULT_VERSION:
        raise SchemaError(f"version {header.get('version')} is not supported (expected {RESULT_VERSION})", path=npz)
    from .result_folder import read_report

    report = read_report(out)  # parsed and checked against schemas/report.schema.json
    meta = {k: v for k, v in header.items() if k not in ("format", "version", "units")}
    meta["path"] = str(npz)
    corr = Correspondence(units=header.get("units", "m"), meta=meta, **arrays)
    return corr, report


__all__ = ["Correspondence", "jsonable", "write_result", "read_result", "RESULT_FORMAT", "REPORT_FORMAT"]
