"""Self-contained HTML pages: one result's 3D viewer, and a batch's index.

Every page inlines its CSS, its JavaScript (``bodycorr/viewer/static/``, written for this project)
and its data, so it opens offline from a file, a mail attachment or a web server alike.

Batch layout (the default): ``index.html`` plus one viewer page per scan in a sibling folder
``<index stem>_scans/<id>.html``; the index shows the selected scan's page in an iframe and links
to it. With ``single_file=True`` the per-scan pages are embedded in the index instead (one file to
share; only sensible for small batches, as it holds every mesh).
"""
from __future__ import annotations

import html
import json
import logging
import os
import re
from importlib import resources
from pathlib import Path

from data_schema.atomic import write_text

from .payload import DEFAULT_MAX_FACES, build_scene
from .reader import BatchData, ResultData, read_batch, read_result

log = logging.getLogger(__name__)


def _static(name: str) -> str:
    return resources.files("bodycorr.viewer").joinpath("static", name).read_text(encoding="utf-8")


def _json_for_script(obj) -> str:
    """JSON safe inside a <script> element (no '</' can close it early, no '<!--')."""
    return json.dumps(obj, separators=(",", ":"), allow_nan=False).replace("</", "<\\/").replace("<!--", "<\\!--")


def scene_page(scene: dict) -> str:
    """The HTML of one result's viewer."""
    title = html.escape(f"bodycorr view - {scene.get('title', '')}")
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{title}</title>
<style>{_static("viewer.css")}</style>
</head><body>
<div id="bodycorr-main">
<div id="bodycorr-view"><canvas id="bodycorr-canvas"></canvas><div id="bodycorr-labels"></div>
<div id="bodycorr-errors"></div></div>
<div id="bodycorr-panel"></div>
</div>
<div id="bodycorr-status" data-status="loading" hidden></div>
<script type="application/json" id="bodycorr-data">{_json_for_script(scene)}</script>
<script>{_static("viewer.js")}</script>
</body></html>
"""


def write_result_page(result: ResultData, out: str | Path, *, max_faces: int = DEFAULT_MAX_FACES,
                      heat_max_mm: float | None = None) -> Path:
    """Write the viewer page of one read result; returns its path."""
    return write_text(Path(out), scene_page(build_scene(result, max_faces=max_faces, heat_max_mm=heat_max_mm)))


def view_result(folder: str | Path, out: str | Path | None = None, *, ground_truth=None, scan=None,
                max_faces: int = DEFAULT_MAX_FACES, heat_max_mm: float | None = None) -> Path:
    """Read a ``correspond`` / ``fit`` output folder and write its viewer (default ``DIR/view.html``)."""
    folder = Path(folder)
    result = read_result(folder, ground_truth=ground_truth, scan=scan)
    for w in result.warnings:
        log.warning("%s: %s", folder, w)
    return write_result_page(result, out or folder / "view.html", max_faces=max_faces, heat_max_mm=heat_max_mm)


# ----------------------------------------------------------------------------------------------
# batch index

def _safe_name(s: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", s).strip("._") or "scan"


def _summary(batch: BatchData) -> dict:
    import numpy as np

    counts: dict[str, int] = {}
    for e in batch.entries:
        counts[e.status] = counts.get(e.status, 0) + 1
    flagged = sum(e.flagged for e in batch.entries)
    sd = [e.shape_distance * 1000 for e in batch.entries if e.shape_distance is not None and e.status == "done"]
    parts = [f"{len(batch.entries)} scans"] + [f"{n} {s}" for s, n in sorted(counts.items())] + [f"{flagged} flagged"]
    if sd:
        parts.append(f"shape distance mean {np.mean(sd):.2f} mm, median {np.median(sd):.2f} mm")
    return {"counts": counts, "flagged": flagged, "text": ", ".join(parts)}


#: Numeric manifest fields shown as index columns first (others follow, up to four in all), their titles,
#: and bookkeeping fields never shown.
PREFERRED_COLUMNS = ("confidence", "timings.total_s", "time_s", "time", "seconds", "worker_peak_rss_mb")
COLUMN_TITLES = {"timings.total_s": "time (s)", "time_s": "time (s)", "worker_peak_rss_mb": "peak memory (MB)"}
HIDDEN_COLUMNS = ("input_size", "input_mtime_ns", "version")


def index_page(batch: BatchData, rows: list, embeds: dict | None = None, title: str | None = None) -> str:
    """The HTML of a batch index; ``embeds`` maps element ids to per-scan pages (single-file mode)."""
    numeric = []
    for r in rows:
        numeric += [k for k, v in r["figures"].items() if k not in numeric and isinstance(v, (int, float))
                    and not isinstance(v, bool) and k not in HIDDEN_COLUMNS]
    figure_keys = [k for k in PREFERRED_COLUMNS if k in numeric] + [k for k in numeric if k not in PREFERRED_COLUMNS]
    columns = [["id", "scan"], ["status", "status"], ["shape_distance_mm", "shape distance (mm)"],
               ["flagged", "flagged"]] + [[k, COLUMN_TITLES.get(k, k.replace("_", " "))] for k in figure_keys[:4]]
    columns += [["reason", "reason"]]
    data = {"title": title or batch.folder.name, "summary": _summary(batch), "columns": columns, "rows": rows}
    blobs = []
    for eid, page in (embeds or {}).items():
        # Each page as a JSON string: '</' is written '<\/' (which JSON reads back as '</') and a
        # backslash doubled, so any text a report holds ('</script', '<\/script') round-trips exactly.
        blobs.append(f'<script type="application/json" id="{eid}">{_json_for_script(page)}</script>')
    warn = "".join(f'<div class="warnings">{html.escape(w)}</div>' for w in batch.warnings)
    t = html.escape(data["title"])
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>bodycorr batch - {t}</title>
<style>{_static("viewer.css")}</style>
</head><body>
<div id="index-main">
<div id="index-list"><h1>Batch {t}</h1><p class="summary" id="index-summary"></p>{warn}
<p class="help">Click a column to sort, a row to view the scan. Flagged results are orange, failures red.</p>
<table id="index-table"></table><div id="bodycorr-errors"></div></div>
<div id="index-view"><div class="placeholder">Click a scan to view it.</div></div>
</div>
<script type="application/json" id="bodycorr-index">{_json_for_script(data)}</script>
{"".join(blobs)}
<script>{_static("index.js")}</script>
</body></html>
"""


def _newer_than_inputs(page: Path, folder: Path) -> bool:
    """True when ``page`` exists and is newer than every file of the result folder and of the viewer."""
    if not page.is_file():
        return False
    t = page.stat().st_mtime
    own = [p for p in Path(__file__).parent.rglob("*") if p.suffix in (".py", ".js", ".css")]
    return all(p.stat().st_mtime < t for p in [*folder.iterdir(), *own] if p.is_file())


def view_batch(folder: str | Path, out: str | Path | None = None, *, single_file: bool = False,
               max_faces: int = DEFAULT_MAX_FACES, heat_max_mm: float | None = None, reuse: bool = True,
               quiet: bool = False) -> Path:
    """Write a batch index (default ``DIR/view.html``) and the viewer of every scan with a result.

    Per-scan pages go to ``<out stem>_scans/<id>.html`` (rebuilt only when older than the scan's
    result files, unless ``reuse=False``), or into the index itself with ``single_file=True``.
    A scan whose result cannot be read is listed with the reason and no viewer.
    """
    from tqdm import tqdm

    folder = Path(folder)
    batch = read_batch(folder)
    out = Path(out) if out else folder / "view.html"
    scans_dir = out.with_name(out.stem + "_scans")
    rows, embeds = [], {}
    used = set()
    for e in tqdm(batch.entries, desc="viewer pages", unit="scan", disable=quiet or len(batch.entries) < 2):
        row = {"id": e.id, "status": e.status, "flagged": e.flagged,
               "reason": e.reason or str(e.figures.get("flags", "")),
               "shape_distance_mm": None if e.shape_distance is None else round(e.shape_distance * 1000, 3),
               "figures": e.figures}
        from .reader import is_result_dir

        if e.out is not None and is_result_dir(e.out) and (e.status in ("done", "skipped") or
                                                           (e.out / "fitted.ply").is_file()):
            name = _safe_name(e.id)
            while name in used:
                name += "_"
            used.add(name)
            try:
                if single_file:
                    result = read_result(e.out)
                    embeds[f"scan-{name}"] = scene_page(build_scene(result, max_faces=max_faces,
                                                                    heat_max_mm=heat_max_mm))
                    row["embed"] = f"scan-{name}"
                else:
                    page = scans_dir / f"{name}.html"
                    if not (reuse and _newer_than_inputs(page, e.out)):
                        write_result_page(read_result(e.out), page, max_faces=max_faces, heat_max_mm=heat_max_mm)
                    row["href"] = os.path.relpath(page, out.parent).replace(os.sep, "/")
            except Exception as exc:  # one unreadable result must not stop the index of the others
                log.warning("%s: no viewer (%s)", e.id, exc)
                row["reason"] = (row["reason"] + "; " if row["reason"] else "") + f"viewer: {exc}"
        rows.append(row)
    return write_text(out, index_page(batch, rows, embeds if single_file else None))
