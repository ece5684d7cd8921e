"""Static PNG pictures of a result for Markdown reports (headless, through :mod:`bodycorr.render`).

:func:`render_pngs` writes, for one result folder:

``view_stages.png``
    scan with the predicted (red) and ground-truth (green) landmarks, the posture fit, the shape fit,
    seen from the front.
``view_heat.png``
    the scan coloured by its distance to the shape fit (front and back; the colour scale is in the
    title), and the same for the posture fit when there is one.
"""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np

from .payload import HEAT_COLORMAP, nice_ceiling, surface_distance
from .reader import ResultData, read_result

log = logging.getLogger(__name__)

FIT_RGB = (0.96, 0.66, 0.38)
SCAN_RGB = (0.78, 0.78, 0.80)


def _frame(result: ResultData):
    from bodycorr.render import frame_from_landmarks

    from .payload import frame_landmarks

    lm = frame_landmarks(result)
    if lm is not None:
        return frame_from_landmarks(lm)
    base = result.scan or next(iter(result.stages.values()))
    _, vec = np.linalg.eigh(np.cov((base.vertices - base.vertices.mean(axis=0)).T))
    up = vec[:, 2] if vec[1, 2] >= 0 else -vec[:, 2]
    return up, vec[:, 0]


def render_result_pngs(result: ResultData, out_dir: str | Path, heat_max_mm: float | None = None) -> list[Path]:
    """Write the pictures of one read result into ``out_dir``; returns their paths."""
    from matplotlib import colormaps

    from bodycorr.render import MeshLayer, Panel, PointLayer, render_panels
    from data_schema.landmarks import LANDMARK_NAMES

    out_dir = Path(out_dir)
    up, front = _frame(result)
    kw = dict(up=tuple(up), front=tuple(front))
    points = []
    if result.landmarks is not None:
        points.append(PointLayer(result.landmarks, color=(0.85, 0.1, 0.1), size=24, labels=LANDMARK_NAMES))
    if result.ground_truth is not None:
        points.append(PointLayer(result.ground_truth, color=(0.1, 0.75, 0.2), size=18))
    panels = []
    if result.scan is not None:
        panels.append(Panel((MeshLayer(result.scan.vertices, result.scan.faces, SCAN_RGB), *points),
                            title="scan and landmarks", **kw))
    for stage, mesh in result.stages.items():
        panels.append(Panel((MeshLayer(mesh.vertices, mesh.faces, FIT_RGB),), title=f"{stage} fit", **kw))
    paths = [render_panels(panels, out_dir / "view_stages.png", title=result.title)]
    if result.scan is not None and result.stages:
        cmap = colormaps[HEAT_COLORMAP]
        dists = {s: surface_distance(result.scan.vertices, m) * 1000 for s, m in result.stages.items()}
        last = list(dists)[-1]
        vmax = heat_max_mm or nice_ceiling(float(np.percentile(dists[last], 95)))
        heat_panels = []
        for stage in reversed(list(dists)):
            d = dists[stage]
            rgb = cmap(np.clip(d / vmax, 0, 1))[:, :3]
            layer = MeshLayer(result.scan.vertices, result.scan.faces, rgb)
            for view in ("front", "back"):
                heat_panels.append(Panel((layer,), title=f"to {stage} fit, {view}: mean {d.mean():.2f} mm", view=view,
                                         **kw))
        paths.append(render_panels(heat_panels, out_dir / "view_heat.png",
                                   title=f"{result.title}: distance of the scan to the fit, "
                                         f"0 mm (dark blue) to {vmax:g} mm and more (dark red), {HEAT_COLORMAP} scale"))
    return paths


def render_pngs(folder: str | Path, out_dir: str | Path | None = None, *, ground_truth=None, scan=None,
                heat_max_mm: float | None = None) -> list[Path]:
    """PNG pictures of a result folder (or of every done scan of a batch folder); returns the paths.

    Pictures are written into ``out_dir`` (default: the result folder itself; for a batch, each
    scan's own result folder unless ``out_dir`` is given, then ``out_dir/<id>/``).
    """
    from .reader import is_batch_dir, read_batch

    folder = Path(folder)
    if is_batch_dir(folder):
        paths = []
        for e in read_batch(folder).entries:
            if e.out is None or e.status != "done":
                continue
            target = Path(out_dir) / e.id if out_dir else e.out
            try:
                paths += render_result_pngs(read_result(e.out), target, heat_max_mm)
            except Exception as exc:  # one unreadable result must not stop the others
                log.warning("%s: no pictures (%s)", e.id, exc)
        return paths
    result = read_result(folder, ground_truth=ground_truth, scan=scan)
    return render_result_pngs(result, out_dir or folder, heat_max_mm)
