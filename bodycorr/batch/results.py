"""A batch's folders on disk: the checks before work, validating a result, publishing it or its failure.

Every folder the batch writes carries bodycorr's marker (:mod:`data_schema.result_folder`); only
marked folders are ever deleted or replaced.
"""
from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path

from data_schema.errors import InputError
from data_schema.result_folder import (REPORT, TMP_INFIX, check_output_folder, is_bodycorr_folder,
                                       make_temporary_folder, marker_kind, publish, read_report, remove_folder,
                                       write_marker)
from data_schema.scan import SCAN_SUFFIXES

from .inputs import BatchInput
from .job import DEFAULT_OUTPUTS
from .manifest import read_manifest

ERROR_LOG = "error.log"
#: Files of these kinds in a result folder must load for the result to count as finished.
_CHECKED_SUFFIXES = (".json", ".npz", ".png", *SCAN_SUFFIXES)
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
#: The IEND chunk (12 bytes) closes every complete PNG: look for it in the last bytes.
_PNG_TAIL_BYTES = 16


def check_batch_folder(out_dir: str | os.PathLike) -> Path:
    """Refuse (InputError) a batch ``--out`` that is a file or lies under one, or a non-empty folder
    that is not a batch folder (no bodycorr marker, no batch manifest). Returns it as a Path."""
    out = Path(out_dir)
    try:
        if out.is_dir() and any(out.iterdir()) and marker_kind(out) != "batch" and read_manifest(out) is None:
            raise InputError("--out is a non-empty folder that is not a bodycorr batch (no marker, no manifest.json); "
                             "refusing to write into it", path=out, hint="choose a new or empty folder for --out")
    except OSError as e:
        raise InputError(f"--out cannot be used ({e.strerror or e})", path=out) from None
    if not out.is_dir():
        check_output_folder(out)  # a file, a path under a file, no permission: one line each
    return out


def check_item_folders(out: Path, inputs: Sequence[BatchInput]) -> None:
    """Before any work: no scan's result may land on a folder bodycorr did not write."""
    if not out.is_dir():
        return
    for item in inputs:
        d = out / item.id
        try:
            taken = (d.exists() or d.is_symlink()) and not (d.is_dir() and not d.is_symlink()
                                                            and (is_bodycorr_folder(d) or not any(d.iterdir())))
        except OSError:
            taken = True
        if taken:
            raise InputError(f"the result of {item.path} would replace {d}, which bodycorr did not write", path=out,
                             hint="move that folder away, rename the scan, or choose another --out")


def _check_file(path: Path) -> str | None:
    """None if the file exists and loads, else why not."""
    if not path.is_file():
        return f"{path.name} is missing"
    if path.stat().st_size == 0:
        return f"{path.name} is empty"
    suffix = path.suffix.lower()
    try:
        if suffix == ".json":
            json.loads(path.read_text())
        elif suffix == ".npz":
            import numpy as np
            with np.load(path, allow_pickle=False) as z:
                for k in z.files:  # reading every member checks its CRC
                    z[k]
        elif suffix in SCAN_SUFFIXES:
            import trimesh
            m = trimesh.load(str(path), process=False, force="mesh")
            if len(m.vertices) == 0:
                return f"{path.name} has no vertices"
        elif suffix == ".png":
            data = path.read_bytes()
            if not (data.startswith(_PNG_SIGNATURE) and b"IEND" in data[-_PNG_TAIL_BYTES:]):
                return f"{path.name} is not a complete PNG"
    except Exception as e:  # any failure to parse means the result is not usable
        return f"{path.name} does not load ({type(e).__name__}: {e})"
    return None


def validate_result(result_dir: str | os.PathLike, outputs: Sequence[str] = DEFAULT_OUTPUTS) -> str | None:
    """Check a finished result folder.

    ``report.json`` must be a valid report (:func:`data_schema.result_folder.read_report`); the
    files it lists (``"outputs"`` or ``"files"``: a list, or a dict whose values are file names) or
    else ``outputs`` must exist and load, and so must every other JSON, NPZ, PNG or mesh file in the
    folder (JSON parses, NPZ members pass their CRC, meshes load with vertices, PNGs are complete).

    Returns
    -------
    None if the result is complete, else the reason it is not.
    """
    d = Path(result_dir)
    if not d.is_dir():
        return "no result folder"
    if not (d / REPORT).is_file():
        return f"no {REPORT}" + (" (the scan failed: see error.log)" if (d / ERROR_LOG).exists() else "")
    try:
        report = read_report(d)
    except InputError as e:
        return f"{REPORT}: {e.problem}"
    listed = report.get("outputs", report.get("files"))
    names: list[str] = []
    if isinstance(listed, dict):
        names = [v for v in listed.values() if isinstance(v, str)]
    elif isinstance(listed, list):
        names = [v for v in listed if isinstance(v, str)]
    if not names:
        names = list(outputs)
    paths = []
    for n in names:
        p = Path(n)
        p = p if p.is_absolute() else d / p
        if d.resolve() in p.resolve().parents:  # a file outside the result (e.g. the input) is not ours
            paths.append(p)
    paths += [p for p in sorted(d.iterdir()) if p.is_file() and p.suffix.lower() in _CHECKED_SUFFIXES
              and p not in paths]
    for p in paths:
        why = _check_file(p)
        if why:
            return why
    return None


def publish_result(tmp: Path, final: Path) -> None:
    """Atomically replace ``final`` by the finished folder ``tmp``; an old ``final`` is replaced only
    if it is a bodycorr result (:func:`data_schema.result_folder.publish`)."""
    if marker_kind(tmp) is None:
        write_marker(tmp, "batch-item")
    publish(tmp, final, overwrite=True)


def write_failure(out_dir: Path, scan_id: str, text: str) -> None:
    """``OUT/<id>/error.log`` alone (published atomically), replacing an earlier bodycorr folder of the scan."""
    tmp = make_temporary_folder(out_dir / scan_id, "batch-item")
    (tmp / ERROR_LOG).write_text(text)
    try:
        publish_result(tmp, out_dir / scan_id)
    except InputError:  # OUT/<id> became a folder bodycorr did not write: keep it, drop ours
        remove_folder(tmp)
        raise


def unfinished_folders(out_dir: Path, scan_id: str | None = None) -> list[Path]:
    """Unfinished work of a killed run: ``*.tmp-*`` folders carrying bodycorr's marker (a user's
    ``photos.tmp-keep/`` has none and is not listed)."""
    pat = f"{scan_id}{TMP_INFIX}*" if scan_id else f"*{TMP_INFIX}*"
    return [p for p in out_dir.glob(pat) if p.is_dir() and is_bodycorr_folder(p)]
