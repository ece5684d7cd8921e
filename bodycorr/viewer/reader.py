"""Defensive reading of ``bodycorr correspond`` / ``fit`` output folders and ``bodycorr batch`` folders.

What is read from a **result folder** (every file is optional except that there must be something to
show; what is missing or unreadable becomes a warning shown in the page, never a crash):

``report.json``
    Any JSON object (NaN / Infinity read as null). Key ``"scan"`` (or ``"scan_path"``, or ``"input"``) is
    the scan's path, used only if it lies **inside the result folder** (relative to it, or absolute):
    a result folder shared with others must not make the viewer embed files from elsewhere on the
    machine. A scan outside is shown only when named on the command line (``--scan``). ``"units"`` (or
    ``"scan_units"``), when present, is the unit of the ``.ply`` files; otherwise the scan's detected
    units are used, otherwise units are detected from the fitted mesh's extent. Every scalar (and
    nested object / list of objects, one level down) is shown in the side panel as the key figures.
``fitted.ply``
    The template moved onto the scan after shape fitting (stage "shape"), scan units and frame.
``posture.ply``
    The template after posture fitting only (stage "posture").
``landmarks.json``
    The predicted landmarks, landmark-file format ``{"units", "landmarks": {name: [x, y, z]},
    "options": [{"landmarks", "score", "flip"}, ...]}`` (see ``data_schema.landmark_io``).
``correspondence.npz``
    Its array names and shapes are listed in the panel; ``scan_to_template_face`` and
    ``scan_to_template_bary`` (each scan vertex's point on the fitted template), when present and
    as long as the scan, colour the scan by the template colour of that point (the "correspondence
    colours" layer; without them the nearest fitted vertex is used).
``fit.png``
    Not read (the static picture of ``bodycorr fit``); its presence is noted.
a scan file
    ``--scan``, else the report's path if inside the folder, else a ``scan.{ply,obj,off,stl}`` inside it.

What is read from a **batch folder**: ``manifest.json``. Each entry: ``id``,
``status`` (done / failed / skipped), ``reason``, ``out`` (the scan's result folder, relative to the
batch folder, or absolute; used only if inside the batch folder; default ``<batch>/<id>``), ``flagged``,
``flags`` (list of strings) and any key figures: the shape distance is taken from
``shape_distance_m``, else ``shape_distance_mm``, else ``shape_distance`` in the entry's ``units``
(:func:`data_schema.result_folder.shape_distance_m`), as ``bodycorr.batch`` writes them; other scalar fields become columns. All optional except ``id``. A
failed scan without a reason gets the second line of its ``<out>/error.log``. The manifest may be a
list of entries or an object whose ``"scans"`` (``bodycorr batch``) / ``"entries"`` / ``"items"`` /
``"results"`` key holds the list.

Everything returned is in **meters**, in the scan's own frame.
"""
from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from data_schema.errors import InputError, MissingFileError
from data_schema.result_folder import inside
from data_schema.result_folder import shape_distance_m as _shape_distance_m
from data_schema.units import UNIT_SCALE, detect_units, normalize_units
from data_schema.scan import SCAN_SUFFIXES

log = logging.getLogger(__name__)

#: Files of a result folder, by role.
FITTED = "fitted.ply"
POSTURE = "posture.ply"
REPORT = "report.json"
LANDMARKS = "landmarks.json"
CORRESPONDENCE = "correspondence.npz"
FIT_PNG = "fit.png"
MANIFEST = "manifest.json"

#: Stage name -> file, in the order the pipeline produces them.
STAGE_FILES = {"posture": POSTURE, "shape": FITTED}

_SCAN_KEYS = ("scan", "scan_path", "input")
_UNIT_KEYS = ("units", "scan_units")
_ENTRY_LIST_KEYS = ("scans", "entries", "items", "results")


@dataclass(frozen=True, eq=False)
class Mesh:
    """Vertices (n, 3) float64 in meters and faces (m, 3) int64."""

    vertices: np.ndarray
    faces: np.ndarray
    path: str = ""


@dataclass(frozen=True, eq=False)
class ResultData:
    """Everything the viewer shows of one result folder (meters, scan frame)."""

    folder: Path
    report: dict
    units: str
    scan: Mesh | None
    stages: dict            # stage name -> Mesh, in pipeline order
    landmarks: np.ndarray | None           # (14, 3) predicted (chosen) landmarks
    options: list           # [(label, (14, 3) points)] the alternatives in landmarks.json
    ground_truth: np.ndarray | None        # (14, 3)
    files: dict             # file name -> short description of what was found
    warnings: list = field(default_factory=list)
    correspondence: dict | None = None     # scan_to_template_face (k,), scan_to_template_bary (k, 3)

    @property
    def title(self) -> str:
        return self.folder.name or str(self.folder)


@dataclass(frozen=True, eq=False)
class BatchEntry:
    """One line of a batch manifest."""

    id: str
    status: str
    reason: str
    out: Path | None
    flagged: bool
    shape_distance: float | None   # meters
    figures: dict                  # the entry's other scalar fields


@dataclass(frozen=True, eq=False)
class BatchData:
    folder: Path
    entries: list
    manifest: object
    warnings: list = field(default_factory=list)


# ----------------------------------------------------------------------------------------------
# small readers

def _not_a_number(name: str):
    """NaN / Infinity in a report or manifest (Python writes them, JSON has none): read as null."""
    return None


def _loads(text: str):
    return json.loads(text, parse_constant=_not_a_number)


def _read_json_object(path: Path, warnings: list, what: str):
    try:
        doc = _loads(path.read_text())
    except (OSError, UnicodeDecodeError, ValueError, RecursionError) as e:
        warnings.append(f"{what} {path.name} could not be read ({type(e).__name__}: {e})")
        return None
    return doc


def _read_ply(path: Path, scale: float) -> Mesh:
    import trimesh

    m = trimesh.load(str(path), process=False, maintain_order=True, force="mesh")
    v = np.asarray(m.vertices, dtype=np.float64) * scale
    f = np.asarray(m.faces, dtype=np.int64)
    if len(v) == 0 or len(f) == 0:
        raise ValueError("no vertices or no faces")
    if not np.all(np.isfinite(v)):
        raise ValueError("non-finite vertex coordinates")
    return Mesh(v, f, str(path))


def _points_in_meters(landmarks: dict, units: str) -> np.ndarray:
    from data_schema.landmarks import as_array

    return as_array(landmarks) * UNIT_SCALE[normalize_units(units)]


def _own_file(folder: Path, name: str) -> bool:
    """True if ``folder/name`` is a file that really lies in ``folder`` (not a link to elsewhere)."""
    try:
        p = inside(folder, name)
        return p is not None and p.is_file()
    except (OSError, ValueError):
        return False


def find_scan_path(folder: Path, report: dict, scan: str | Path | None = None) -> tuple[Path | None, list]:
    """The scan file of a result folder and the candidates tried (for the warning when none exists)."""
    tried = []
    candidates = []
    if scan is not None:
        candidates.append(Path(scan))
    for key in _SCAN_KEYS:
        value = report.get(key) if isinstance(report, dict) else None
        if isinstance(value, str) and value:
            try:
                p = inside(folder, value)
            except (OSError, ValueError):  # an odd path (NUL byte, too long): not a file of the folder
                p = None
            if p is None:
                tried.append(f"{value} (outside the result folder: not read; pass --scan to show it)")
            else:
                candidates.append(p)
    for suffix in SCAN_SUFFIXES:
        own = inside(folder, f"scan{suffix}")  # a link to a file elsewhere is not the folder's
        if own is not None:
            candidates.append(own)
    for c in candidates:
        tried.append(str(c))
        try:
            if c.is_file():
                return c, tried
        except OSError:
            continue
    return None, tried


def read_ground_truth(path: str | Path, scan_file_vertices: np.ndarray | None, scan_units: str,
                      source_ids: np.ndarray | None = None) -> np.ndarray:
    """Ground-truth landmarks (14, 3) in meters from a landmark file or a vertex-id table.

    A landmark file (``{"units", "landmarks"}``) gives points. A vertex-id table (``{"vertex_ids"}``,
    as in ``../shared/data/*/landmarks.json``) gives indices of the scan file's vertices:
    ``scan_file_vertices`` (meters, indexed as loaded) and ``source_ids`` (the file index of each
    loaded vertex) turn them into points.
    """
    from data_schema.landmark_io import read_landmarks, read_vertex_id_table

    path = Path(path)
    if not path.is_file():
        raise MissingFileError("ground-truth landmark file not found", path=path)
    doc = _read_json_object(path, [], "ground truth")
    if isinstance(doc, dict) and "vertex_ids" in doc:
        ids, _ = read_vertex_id_table(path)
        if scan_file_vertices is None:
            raise InputError("holds vertex ids, but the result's scan could not be found to look them up",
                             path=path, hint="pass --scan SCAN or give landmarks as points")
        if source_ids is not None:
            lookup = {int(s): i for i, s in enumerate(source_ids)}
            missing = [int(i) for i in ids if int(i) not in lookup]
            if missing:
                raise InputError(f"vertex ids {missing} are not vertices of the scan (removed as debris?)", path=path)
            rows = np.array([lookup[int(i)] for i in ids])
        else:
            rows = ids
        if rows.max() >= len(scan_file_vertices):
            raise InputError(f"vertex id {int(rows.max())} is beyond the scan's {len(scan_file_vertices)} vertices",
                             path=path, hint="the table must belong to this scan's topology")
        return np.asarray(scan_file_vertices, dtype=float)[rows]
    points, units, _ = read_landmarks(path)
    return points * UNIT_SCALE[units]


# ----------------------------------------------------------------------------------------------
# result folders

def is_result_dir(folder: Path) -> bool:
    return any((folder / name).is_file() for name in (FITTED, POSTURE, REPORT, LANDMARKS))


def is_batch_dir(folder: Path) -> bool:
    return (folder / MANIFEST).is_file()


def read_result(folder: str | Path, ground_truth: str | Path | None = None,
                scan: str | Path | None = None) -> ResultData:
    """Read one ``correspond`` / ``fit`` output folder (see the module docstring for what is read).

    Raises :class:`~data_schema.errors.InputError` only when there is nothing at all to show
    (no scan and no fitted mesh), or when an explicitly given file (``ground_truth``, ``scan``)
    is bad; everything else missing or broken becomes an entry of ``warnings``.
    """
    from data_schema.scan import load_scan

    folder = Path(folder)
    if not folder.is_dir():
        raise MissingFileError("result folder not found", path=folder)
    warnings: list[str] = []
    files: dict[str, str] = {}

    report = {}
    if _own_file(folder, REPORT):
        doc = _read_json_object(folder / REPORT, warnings, "report")
        if isinstance(doc, dict):
            report = doc
            files[REPORT] = f"{len(doc)} keys"
        elif doc is not None:
            warnings.append(f"{REPORT} is not a JSON object; ignored")
    else:
        warnings.append(f"no {REPORT} in the folder: no key figures, and the scan is looked for as scan.ply")

    units = None
    for key in _UNIT_KEYS:
        if isinstance(report.get(key), str):
            try:
                units = normalize_units(report[key])
                break
            except InputError:
                warnings.append(f"report's {key!r} = {report[key]!r} is not a known unit; ignored")

    # the scan
    scan_mesh = None
    scan_obj = None
    scan_path, tried = find_scan_path(folder, report, scan)
    if scan_path is None:
        if scan is not None:
            raise MissingFileError("scan file not found", path=scan)
        warnings.append("scan not found (tried: " + ", ".join(tried[:4]) + "); showing the fit only")
    else:
        try:
            scan_obj = load_scan(scan_path, units=units or "auto")
        except InputError as e:
            if scan is not None:
                raise
            warnings.append(f"scan could not be loaded: {e}")
        else:
            units = units or scan_obj.units
            scan_mesh = Mesh(scan_obj.vertices, scan_obj.faces, str(scan_path))
            files[scan_path.name] = f"scan, {len(scan_obj.vertices)} vertices, {scan_obj.units}"

    # fitted stages
    stages: dict[str, Mesh] = {}
    for stage, name in STAGE_FILES.items():
        p = folder / name
        if not _own_file(folder, name):
            continue
        try:
            if units is None:  # no scan and no report units: detect from the fit's own extent
                import trimesh
                units = detect_units(np.asarray(trimesh.load(str(p), process=False, force="mesh").vertices), path=p)
                warnings.append(f"units detected from {name}'s extent: {units}")
            stages[stage] = _read_ply(p, UNIT_SCALE[units])
            files[name] = f"{stage} fit, {len(stages[stage].vertices)} vertices"
        except (InputError, ValueError, OSError) as e:
            warnings.append(f"{name} could not be read ({e})")
        except Exception as e:  # trimesh raises many types for broken files: report them the same way
            warnings.append(f"{name} could not be read ({type(e).__name__}: {e})")
    if scan_mesh is None and not stages:
        raise InputError("nothing to show: no readable scan and no fitted.ply / posture.ply", path=folder,
                         hint="give a folder written by 'bodycorr correspond' or 'bodycorr fit'")
    if "shape" not in stages:
        warnings.append(f"no readable {FITTED}: the shape stage is not shown")
    units = units or "m"

    # landmarks
    landmarks = None
    options = []
    if _own_file(folder, LANDMARKS):
        doc = _read_json_object(folder / LANDMARKS, warnings, "landmarks")
        if isinstance(doc, dict):
            try:
                lm_units = normalize_units(doc.get("units", units))
                landmarks = _points_in_meters(doc["landmarks"], lm_units)
                files[LANDMARKS] = "14 predicted landmarks"
            except (InputError, KeyError, TypeError, ValueError) as e:
                warnings.append(f"{LANDMARKS} has no usable 'landmarks' ({e})")
                lm_units = units
            for k, opt in enumerate(doc.get("options") or []):
                try:
                    pts = _points_in_meters(opt["landmarks"], lm_units)
                except (InputError, KeyError, TypeError, ValueError):
                    continue
                label = f"option {k}"
                if isinstance(opt.get("flip"), list):
                    label += " flip " + "".join("+" if s > 0 else "-" for s in opt["flip"])
                if isinstance(opt.get("score"), (int, float)):
                    label += f" (score {opt['score']:.3g})"
                options.append((label, pts))
            if options:
                files[LANDMARKS] += f", {len(options)} options"

    corr = None
    if _own_file(folder, CORRESPONDENCE):
        try:
            with np.load(folder / CORRESPONDENCE, allow_pickle=False) as z:
                files[CORRESPONDENCE] = ", ".join(f"{k} {tuple(z[k].shape)}" for k in z.files)
                if "scan_to_template_face" in z.files and "scan_to_template_bary" in z.files:
                    face = np.asarray(z["scan_to_template_face"], dtype=np.int64)
                    bary = np.asarray(z["scan_to_template_bary"], dtype=float)
                    if face.ndim == 1 and bary.shape == (len(face), 3):
                        corr = {"scan_to_template_face": face, "scan_to_template_bary": bary}
        except Exception as e:  # a broken npz must not stop the viewer
            warnings.append(f"{CORRESPONDENCE} could not be read ({type(e).__name__})")
    if (folder / FIT_PNG).is_file():
        files[FIT_PNG] = "picture of the fit"

    gt = None
    if ground_truth is not None:
        file_vertices = source_ids = None
        if scan_obj is not None:
            file_vertices, source_ids = scan_obj.vertices, scan_obj.source_ids
        gt = read_ground_truth(ground_truth, file_vertices, units, source_ids)
        files[Path(ground_truth).name] = "ground-truth landmarks"

    return ResultData(folder=folder, report=report, units=units, scan=scan_mesh, stages=stages,
                      landmarks=landmarks, options=options, ground_truth=gt, files=files, warnings=warnings,
                      correspondence=corr)


# ----------------------------------------------------------------------------------------------
# batch folders

def _as_float(x) -> float | None:
    if isinstance(x, bool):
        return None
    if isinstance(x, (int, float)) and np.isfinite(x):
        return float(x)
    return None


def read_batch(folder: str | Path) -> BatchData:
    """Read a ``bodycorr batch`` folder's ``manifest.json`` (see the module docstring)."""
    folder = Path(folder)
    path = folder / MANIFEST
    if not path.is_file():
        raise MissingFileError("no manifest.json: not a batch folder", path=folder)
    warnings: list[str] = []
    try:
        manifest = _loads(path.read_text())
    except (UnicodeDecodeError, ValueError, RecursionError) as e:
        from data_schema.errors import CorruptFileError
        raise CorruptFileError(f"not valid JSON ({e})", path=path) from None
    raw = manifest
    if isinstance(manifest, dict):
        raw = next((manifest[k] for k in _ENTRY_LIST_KEYS if isinstance(manifest.get(k), list)), None)
        if raw is None and all(isinstance(v, dict) for v in manifest.values()):
            raw = [dict(v, id=v.get("id", k)) for k, v in manifest.items()]  # {id: entry}
    if not isinstance(raw, list):
        from data_schema.errors import SchemaError
        raise SchemaError("manifest holds no list of entries", path=path,
                          hint=f"expected a list, or an object with one of {', '.join(_ENTRY_LIST_KEYS)}")
    entries = []
    for k, e in enumerate(raw):
        if not isinstance(e, dict):
            warnings.append(f"manifest entry {k} is not an object; skipped")
            continue
        eid = str(e.get("id", e.get("name", f"#{k}")))
        status = str(e.get("status", "unknown")).lower()
        out = e.get("out", e.get("output"))
        out_path = None
        try:
            if isinstance(out, str) and out:
                out_path = inside(folder, out)  # a result outside the batch folder is not read
                if out_path is None:
                    warnings.append(f"entry {eid}: its result folder {out} is outside the batch folder; not read")
            elif inside(folder, eid) is not None and (folder / eid).is_dir():
                out_path = folder / eid
            if out_path is not None and (not out_path.is_dir() or out_path == folder.resolve()):
                out_path = None
        except (OSError, ValueError):
            out_path = None
        fields = dict(e)
        if isinstance(e.get("figures"), dict):
            fields.update(e["figures"])
        sd = _shape_distance_m(fields)
        skip = ("id", "name", "status", "reason", "out", "output", "flagged", "flags", "input", "error_type",
                "shape_distance", "shape_distance_m", "shape_distance_mm")
        figures = {}
        for key, val in fields.items():
            if key in skip:
                continue
            if isinstance(val, (int, float, str, bool)):
                figures[key] = val
            elif isinstance(val, dict):  # one level of nesting, e.g. "timings": {"total_s": ...}
                figures.update({f"{key}.{k2}": v2 for k2, v2 in val.items() if isinstance(v2, (int, float, str, bool))})
        reason = str(e.get("reason") or "")
        if not reason and status == "failed" and out_path is not None and (out_path / "error.log").is_file():
            # the batch writes the input path, then the reason, into <id>/error.log
            lines = (out_path / "error.log").read_text(errors="replace").splitlines()
            reason = lines[1] if len(lines) > 1 else (lines[0] if lines else "")
        flags = fields.get("flags")
        if isinstance(flags, list) and flags:
            figures["flags"] = "; ".join(str(x) for x in flags)
        elif isinstance(flags, str) and flags:
            figures["flags"] = flags
        entries.append(BatchEntry(id=eid, status=status, reason=reason, out=out_path,
                                  flagged=bool(fields.get("flagged", False)), shape_distance=sd, figures=figures))
    return BatchData(folder=folder, entries=entries, manifest=manifest, warnings=warnings)
