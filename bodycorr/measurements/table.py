"""Measurements of every scan of a batch folder, as one CSV table.

The batch folder is read through its manifest (``manifest.json``, docs/formats.md): each entry's
``id``, ``status`` and ``out`` (the result folder, relative to the batch folder). Entries whose status
is ``done`` or ``skipped`` (a valid earlier result) are measured; the others get a row with their
status and no values. Paths that lead out of the batch folder are not followed.

The table: a header ``scan,status,<measurement names...>,note`` then one row per scan, values in
meters. That header is also how :func:`is_table_file` recognises a table bodycorr wrote.
"""
from __future__ import annotations

import csv
import io
import logging
from pathlib import Path

from data_schema.errors import InputError

log = logging.getLogger(__name__)

MANIFEST = "manifest.json"
#: Manifest formats of batch folders (the documented name and the one ``bodycorr batch`` writes).
MANIFEST_FORMATS = ("bodycorr-batch", "bodycorr-batch-manifest")
#: The first columns of every table bodycorr writes.
LEAD_COLUMNS = ("scan", "status")
#: A manifest of a few hundred thousand scans stays below this.
MAX_MANIFEST_BYTES = 512 * 2**20


def is_batch_folder(folder: str | Path) -> bool:
    """True if ``folder`` holds a batch manifest."""
    return (Path(folder) / MANIFEST).is_file()


def manifest_entries(folder: str | Path) -> list[dict]:
    """The scan entries of a batch folder's manifest (InputError if it is not one)."""
    from data_schema.json_files import read_json_file

    folder = Path(folder)
    doc = read_json_file(folder / MANIFEST, "batch manifest", max_bytes=MAX_MANIFEST_BYTES)
    if not isinstance(doc, dict) or doc.get("format") not in MANIFEST_FORMATS or not isinstance(doc.get("scans"), list):
        raise InputError("is not a bodycorr batch manifest", path=folder / MANIFEST)
    return [e for e in doc["scans"] if isinstance(e, dict)]


def measure_batch(folder: str | Path, definitions_file=None, template=None, progress: bool = False):
    """Measure every finished scan of a batch folder.

    Returns
    -------
    names : the measurement names (table columns), in the definitions' order.
    rows : one dict per manifest entry: ``scan``, ``status`` (``done``, ``skipped`` or the entry's
        own status, or ``error`` when its result could not be measured), the measurements, ``note``.
    """
    from data_schema.result_folder import inside

    from . import definitions, measure

    folder = Path(folder)
    entries = manifest_entries(folder)
    defs = definitions(definitions_file)
    names = list(defs)
    rows = []
    it = entries
    if progress:
        from tqdm import tqdm
        it = tqdm(entries, desc="measure", unit="scan", leave=False)
    for e in it:
        sid = str(e.get("id", ""))
        status = str(e.get("status", ""))
        row = {"scan": sid, "status": status, "note": ""}
        if status in ("done", "skipped"):
            out = inside(folder, str(e.get("out", sid)))
            if out is None:
                row.update(status="error", note="the result's path leads out of the batch folder")
            else:
                try:
                    doc = measure(out, definitions_file=defs, template=template)
                    row.update(doc["measurements"])
                    row["note"] = "; ".join(f"{k}: {v}" for k, v in doc.get("notes", {}).items())
                except InputError as err:
                    row.update(status="error", note=str(err))
        else:
            row["note"] = str(e.get("reason") or "")
        rows.append(row)
    return names, rows


def table_text(names: list[str], rows: list[dict]) -> str:
    """The CSV text of :func:`measure_batch`'s output (values in meters, 5 decimals)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow([*LEAD_COLUMNS, *names, "note"])
    for r in rows:
        vals = [("" if r.get(n) is None else f"{float(r[n]):.5f}") for n in names]
        w.writerow([r["scan"], r["status"], *vals, r.get("note", "")])
    return buf.getvalue()


def is_table_file(path: str | Path) -> bool:
    """True if ``path`` is a measurement table bodycorr wrote (its header starts ``scan,status``
    and ends ``note``)."""
    try:
        with open(path, encoding="utf-8", newline="") as fh:
            header = next(csv.reader([fh.readline()]), [])
    except (OSError, UnicodeDecodeError):
        return False
    return tuple(header[:2]) == LEAD_COLUMNS and header[-1:] == ["note"]


__all__ = ["is_batch_folder", "is_table_file", "manifest_entries", "measure_batch", "table_text"]
