"""The plain-text table ``bodycorr batch`` prints at the end."""
from __future__ import annotations

from pathlib import Path

from data_schema.result_folder import shape_distance_m

from .manifest import MANIFEST
from .run import BatchSummary

#: More scans than this: the table lists only the failed and flagged ones.
MAX_ROWS = 60


def format_summary(summary: BatchSummary, max_rows: int = MAX_ROWS) -> str:
    """A plain-text table of the batch (every scan if few, else the failed and flagged ones) and the counts."""
    rows = list(summary.entries)
    if len(rows) > max_rows:
        rows = [e for e in rows if e["status"] == "failed" or e.get("flagged")]
    width = max([len("scan")] + [len(e["id"]) for e in rows])

    def fmt(x, spec):
        return "-" if x is None else format(x, spec)

    lines = [f"{'scan':<{width}}  {'status':<7}  {'shape dist':>10}  {'conf':>5}  {'flag':>4}  {'time s':>7}  reason"]
    for e in rows:
        sd = shape_distance_m(e)
        sd_txt = "-" if sd is None else f"{1000 * sd:.2f} mm"
        t = (e.get("timings") or {}).get("total_s")
        flag = "-" if e["status"] not in ("done", "skipped") else ("yes" if e.get("flagged") else "no")
        reason = e.get("reason") or ("; ".join(map(str, e.get("flags") or [])) if e.get("flagged") else "")
        lines.append(f"{e['id']:<{width}}  {e['status']:<7}  {sd_txt:>10}  {fmt(e.get('confidence'), '.2f'):>5}  "
                     f"{flag:>4}  {fmt(t, '.1f'):>7}  {reason}")
    c = summary.counts
    eng = summary.engine
    where = (f"{eng.get('workers')} local worker(s)" if eng.get("backend") == "local"
             else f"Dask ({eng.get('scheduler')}, {eng.get('dask_workers')} workers)")
    lines.append(f"{c['done']} done ({c['flagged']} flagged), {c['failed']} failed, {c['skipped']} skipped"
                 + (f", {c['pending']} not run" if c.get("pending") else "")
                 + f" of {c['total']} in {summary.seconds:.1f} s with {where}; manifest: "
                 f"{Path(summary.out_dir) / MANIFEST}")
    return "\n".join(lines)
