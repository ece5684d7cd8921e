"""Result folders: the one place that writes, replaces, reads and recognises bodycorr's output folders.

A result folder (``bodycorr correspond`` / ``fit`` output, one scan of a batch, a batch folder) is
written into a temporary sibling folder ``<out>.tmp-<random>/`` that carries the marker file
``.bodycorr-result`` (a small JSON naming bodycorr and the kind of result), and renamed to ``<out>``
when complete, so a killed run never leaves a half-written folder that looks finished.

The rule that keeps users' files safe: **bodycorr deletes or replaces only folders that carry its
marker.** Before any work, :func:`check_output_folder` refuses

* an ``--out`` that is a file, or lies under a file;
* an existing non-empty folder without the marker (whatever ``overwrite`` says);
* an existing bodycorr result unless ``overwrite`` is given.

An empty existing folder is used as if it did not exist.

Reading: :func:`read_report` parses ``report.json`` and validates it against
``schemas/report.schema.json``, which fixes the types of the keys readers rely on and leaves the
document open to any other key (new measures are added to reports over time).
:func:`shape_distance_m` reads the shape distance of a report or a batch manifest entry in meters
(``shape_distance`` itself is in the scan's units).
"""
from __future__ import annotations

import contextlib
import datetime
import json
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

from .atomic import apply_umask, write_json
from .errors import CorruptFileError, InputError, MissingFileError
from .schemas import validate
from .units import UNIT_SCALE, normalize_units

#: The marker file inside every folder bodycorr writes (and may therefore delete or replace).
MARKER = ".bodycorr-result"
MARKER_FORMAT = "bodycorr-result-folder"
MARKER_VERSION = 1
#: Infix of temporary folders (``<name>.tmp-<random>``) and of folders put aside while replaced.
TMP_INFIX = ".tmp-"
REPORT = "report.json"
#: Kinds of result one ``--overwrite`` may replace: a single result by a single result, never a
#: whole batch folder (thousands of scans) by one scan's result.
SINGLE_RESULTS = ("correspond", "fit", "batch-item", "result")
#: A marker is a few hundred bytes; anything much larger is not one (and is not read whole).
_MAX_MARKER_BYTES = 65536


def _now() -> str:
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")


def write_marker(folder: str | Path, kind: str) -> Path:
    """Write the marker that says ``folder`` is a bodycorr result of ``kind`` (``correspond``,
    ``fit``, ``batch``, ``batch-item``, ``batch-work``)."""
    return write_json(Path(folder) / MARKER, {"format": MARKER_FORMAT, "version": MARKER_VERSION,
                                              "kind": str(kind), "created": _now()})


def marker_kind(folder: str | Path) -> str | None:
    """The kind of result ``folder`` holds if it carries bodycorr's marker, else None."""
    p = Path(folder) / MARKER
    try:
        if not p.is_file() or p.stat().st_size > _MAX_MARKER_BYTES:
            return None
        doc = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    if isinstance(doc, dict) and doc.get("format") == MARKER_FORMAT:
        return str(doc.get("kind", ""))
    return None


def is_bodycorr_folder(folder: str | Path) -> bool:
    """True if ``folder`` is a folder carrying bodycorr's marker."""
    return Path(folder).is_dir() and marker_kind(folder) is not None


def _is_empty_dir(folder: Path) -> bool:
    try:
        return folder.is_dir() and next(os.scandir(folder), None) is None
    except OSError:
        return False


def check_output_folder(out: str | Path, *, overwrite: bool = False, option: str = "--out",
                        replaces: tuple[str, ...] = SINGLE_RESULTS) -> Path:
    """Refuse (InputError) an output folder bodycorr must not write or replace; see the module
    docstring for the rule; ``replaces``: the kinds of bodycorr result ``overwrite`` may replace.
    Cheap: call it before any expensive work. Returns ``out`` as a Path."""
    out = Path(out)
    if len(os.fsencode(out.name)) > 240:  # NAME_MAX is 255; the temporary sibling adds ".tmp-XXXXXXXX"
        raise InputError(f"{option}: the folder name is longer than 240 bytes", path=out)
    for parent in [out, *out.parents]:
        try:
            if parent.exists() and not parent.is_dir():
                what = "is a file" if parent == out else f"lies under {parent}, which is a file"
                raise InputError(f"{option} {what}, not a folder", path=out, hint=f"give a folder for {option}")
            if parent.is_dir():
                break
        except OSError as e:  # a name too long, a loop of links...
            raise InputError(f"{option} cannot be used ({e.strerror or e})", path=out) from None
    try:
        exists = out.exists()
        if exists and not _is_empty_dir(out):
            kind = marker_kind(out)
            if kind is None:
                raise InputError(f"{option} is a non-empty folder that bodycorr did not write (no {MARKER} marker); "
                                 "refusing to replace it", path=out,
                                 hint=f"choose a new {option}, or empty or remove that folder yourself")
            if kind not in replaces:
                raise InputError(f"{option} holds a bodycorr {kind or 'result'} folder, which this command does not "
                                 "replace", path=out, hint="choose another folder, or remove that one yourself")
            if not overwrite:
                raise InputError(f"{option} already holds a bodycorr result", path=out,
                                 hint="pass --overwrite to replace it, or choose a new folder")
        parent = out.parent if str(out.parent) else Path(".")
        anchor = next((p for p in [parent, *parent.parents] if p.is_dir()), Path("."))
        if not os.access(anchor, os.W_OK | os.X_OK):
            raise InputError(f"{option}: no permission to write in {anchor}", path=out)
    except OSError as e:
        raise InputError(f"{option} cannot be used ({e.strerror or e})", path=out) from None
    return out


def check_output_file(path: str | Path, option: str = "--out") -> Path:
    """Refuse (InputError) an output *file* path that is a folder, lies under a file, or cannot be
    written: checked before the work whose result it receives. Returns it as a Path."""
    path = Path(path)
    try:
        if path.is_dir():
            raise InputError(f"{option} is a folder; give a file name", path=path)
        for parent in path.parents:
            if parent.exists() and not parent.is_dir():
                raise InputError(f"{option} lies under {parent}, which is a file, not a folder", path=path)
            if parent.is_dir():
                if not os.access(parent, os.W_OK | os.X_OK):
                    raise InputError(f"{option}: no permission to write in {parent}", path=path)
                break
        if len(os.fsencode(path.name)) > 255:  # NAME_MAX on common file systems
            raise InputError(f"{option}: the file name is longer than 255 bytes", path=path)
    except OSError as e:
        raise InputError(f"{option} cannot be used ({e.strerror or e})", path=path) from None
    return path


def make_temporary_folder(out: str | Path, kind: str) -> Path:
    """A new folder ``<out>.tmp-<random>`` beside ``out`` carrying the marker, with the user's umask."""
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f"{out.name}{TMP_INFIX}", dir=out.parent))
    apply_umask(tmp, folder=True)
    write_marker(tmp, kind)
    return tmp


def remove_folder(folder: str | Path) -> bool:
    """Delete ``folder`` if it carries bodycorr's marker (or is empty); returns whether it did.
    Never deletes a folder bodycorr did not write."""
    folder = Path(folder)
    if _is_empty_dir(folder):
        with contextlib.suppress(OSError):
            folder.rmdir()
            return True
        return False
    if not is_bodycorr_folder(folder):
        return False
    shutil.rmtree(folder, ignore_errors=True)
    return True


def publish(tmp: str | Path, out: str | Path, *, overwrite: bool = True) -> Path:
    """Rename the finished folder ``tmp`` to ``out``. An existing ``out`` is replaced only if it is
    empty or a bodycorr result (and ``overwrite``); otherwise InputError and ``tmp`` is left."""
    tmp, out = Path(tmp), Path(out)
    if marker_kind(tmp) is None:
        write_marker(tmp, "result")
    old = None
    if out.exists() or out.is_symlink():
        if _is_empty_dir(out):
            out.rmdir()
        elif out.is_dir() and not out.is_symlink() and marker_kind(out) in SINGLE_RESULTS and overwrite:
            old = out.with_name(f"{out.name}{TMP_INFIX}old-{os.getpid()}-{os.urandom(4).hex()}")
            os.rename(out, old)
        else:
            check_output_folder(out, overwrite=overwrite)  # raises the right one-line reason
            raise InputError("exists and bodycorr will not replace it", path=out)
    os.rename(tmp, out)
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    return out


@contextlib.contextmanager
def writing(out: str | Path, kind: str, *, overwrite: bool = False) -> Iterator[Path]:
    """Write a result folder atomically::

        with writing("result", "correspond") as tmp:
            ...  # write files into tmp
        # now result/ holds them (and the marker)

    ``out`` is checked first (:func:`check_output_folder`); the temporary folder is removed if the
    block raises, and renamed to ``out`` when it ends normally."""
    out = check_output_folder(out, overwrite=overwrite)
    tmp = make_temporary_folder(out, kind)
    try:
        yield tmp
        publish(tmp, out, overwrite=overwrite)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise


def read_report(folder: str | Path) -> dict:
    """``folder/report.json`` parsed and validated against ``report.schema.json`` (open to extra keys)."""
    path = Path(folder) / REPORT
    if not path.is_file():
        raise MissingFileError("file not found", path=path,
                               hint="give a folder written by 'bodycorr correspond' or 'fit'")
    try:
        doc = json.loads(path.read_text(encoding="utf-8"), parse_constant=_refuse_constant)
    except OSError as e:
        raise MissingFileError(f"cannot be read ({e.strerror})", path=path) from None
    except (UnicodeDecodeError, ValueError, RecursionError) as e:
        raise CorruptFileError(f"not valid JSON ({type(e).__name__}: {str(e)[:200]})", path=path) from None
    validate(doc, "report", path=path)
    return doc


def _refuse_constant(name: str):
    raise ValueError(f"{name} is not a JSON number")


#: Keys that hold a shape distance, with their scale to meters; ``shape_distance`` is in ``units``.
_DISTANCE_KEYS = (("shape_distance_m", 1.0), ("shape_distance_mm", 1e-3))


def shape_distance_m(doc: dict) -> float | None:
    """The shape distance in meters of a report or a manifest entry: ``shape_distance_m``, else
    ``shape_distance_mm``, else ``shape_distance`` (in the document's ``units``, or ``scan_units``);
    None if absent, not a finite number, or in unknown units."""
    import math

    def number(x):
        return float(x) if isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) else None

    for key, scale in _DISTANCE_KEYS:
        x = number(doc.get(key))
        if x is not None:
            return x * scale
    x = number(doc.get("shape_distance"))
    units = doc.get("units", doc.get("scan_units"))
    if x is None or not isinstance(units, str):
        return None
    try:
        return x * UNIT_SCALE[normalize_units(units)]
    except InputError:
        return None


def inside(folder: str | Path, path: str | Path) -> Path | None:
    """``path`` (relative paths taken from ``folder``) resolved, if it lies inside ``folder``; else None.
    For readers that must not follow a result's paths to files elsewhere on the machine."""
    folder = Path(folder).resolve()
    p = Path(path)
    p = (p if p.is_absolute() else folder / p).resolve()
    return p if p == folder or folder in p.parents else None


__all__ = ["MARKER", "TMP_INFIX", "check_output_file", "check_output_folder", "inside", "is_bodycorr_folder",
           "make_temporary_folder", "marker_kind", "publish", "read_report", "remove_folder", "shape_distance_m",
           "write_marker", "writing"]
