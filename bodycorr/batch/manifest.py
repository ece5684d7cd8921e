"""``OUT/manifest.json``: one entry per scan of a batch, rewritten atomically after every result.

The format is described in ``docs/formats.md`` and fixed by
``data_schema/schemas/manifest.schema.json``.
"""
from __future__ import annotations

import datetime
import json
import os
from pathlib import Path

from data_schema.atomic import write_json
from data_schema.result import jsonable

MANIFEST = "manifest.json"
MANIFEST_FORMAT = "bodycorr-batch-manifest"
MANIFEST_VERSION = 1
#: Report keys copied into the manifest entry (those present; the report's own "status" becomes
#: "result", since "status" is the batch's done/failed/skipped).
KEY_FIGURES = ("shape_distance", "shape_distance_m", "shape_distance_mm", "surface_distance_m", "quality", "units",
               "confidence", "flagged", "flags", "result")
#: The statuses of a scan in the manifest.
STATUSES = ("done", "skipped", "failed", "pending")


def now() -> str:
    """The current UTC time, ISO 8601 to the second (the manifest's timestamps)."""
    return datetime.datetime.now(datetime.UTC).isoformat(timespec="seconds")


def read_manifest(out_dir: str | os.PathLike) -> dict | None:
    """The batch manifest of ``out_dir`` (None if absent or unreadable)."""
    p = Path(out_dir) / MANIFEST
    try:
        doc = json.loads(p.read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(doc, dict) or doc.get("format") != MANIFEST_FORMAT or not isinstance(doc.get("scans"), list):
        return None
    return doc


def key_figures(report: dict) -> dict:
    """The entries of a report that a manifest entry repeats (see :data:`KEY_FIGURES`)."""
    out = {k: jsonable(report[k]) for k in KEY_FIGURES if k in report and k != "result"}
    if "status" in report:
        out["result"] = jsonable(report["status"])
    out.setdefault("flagged", bool(report.get("flags")))
    out.setdefault("flags", [])
    return out


def fingerprint(path: str) -> dict:
    """Size and modification time of an input: a resumed batch redoes a scan whose file changed."""
    try:
        st = os.stat(path)
        return {"input_size": st.st_size, "input_mtime_ns": st.st_mtime_ns}
    except OSError:
        return {"input_size": None, "input_mtime_ns": None}


class Manifest:
    """The manifest in memory; ``save()`` rewrites it atomically (temp file + rename)."""

    def __init__(self, out_dir: Path, header: dict, entries: list[dict], extra: list[dict]):
        self.path = out_dir / MANIFEST
        self.header = header
        self.entries = {e["id"]: e for e in entries}
        self.order = [e["id"] for e in entries]
        self.extra = extra  # entries of an earlier run whose inputs are not in this one

    def update(self, entry: dict) -> None:
        base = self.entries[entry["id"]]
        base.update(entry)
        if base["status"] != "done":
            for k in KEY_FIGURES:
                base.pop(k, None)

    def counts(self) -> dict:
        c = {"total": len(self.order), **dict.fromkeys(STATUSES, 0), "flagged": 0}
        for i in self.order:
            e = self.entries[i]
            c[e["status"]] = c.get(e["status"], 0) + 1
            c["flagged"] += bool(e.get("flagged")) and e["status"] in ("done", "skipped")
        return c

    def save(self) -> None:
        doc = dict(self.header)
        doc["updated"] = now()
        doc["counts"] = self.counts()
        doc["scans"] = [self.entries[i] for i in self.order]
        if self.extra:
            doc["other_scans"] = self.extra
        write_json(self.path, jsonable(doc), fsync=True)
