"""See a correspondence result: a self-contained interactive HTML viewer, batch index and PNG pictures.

>>> from bodycorr.viewer import view, render_pngs
>>> view("out/")                        # out/view.html; a batch folder gets an index  # doctest: +SKIP
>>> render_pngs("out/")                 # out/view_stages.png, out/view_heat.png           # doctest: +SKIP

The 3D view is drawn by ``static/viewer.js``, a small WebGL 1 renderer written for this project (no
third-party JavaScript). What is read from result and batch folders is listed in
:mod:`bodycorr.viewer.reader`.
"""
from __future__ import annotations

from pathlib import Path

from .page import view_batch, view_result
from .png import render_pngs, render_result_pngs
from .reader import BatchData, ResultData, is_batch_dir, is_result_dir, read_batch, read_result

__all__ = ["view", "view_result", "view_batch", "render_pngs", "render_result_pngs", "read_result",
           "read_batch", "ResultData", "BatchData", "is_batch_dir", "is_result_dir"]


def view(folder, out=None, **kwargs) -> Path:
    """Write the viewer of a result folder, or the index (and per-scan pages) of a batch folder."""
    folder = Path(folder)
    if is_batch_dir(folder):
        kwargs.pop("ground_truth", None)
        kwargs.pop("scan", None)
        return view_batch(folder, out, **kwargs)
    kwargs.pop("single_file", None)
    kwargs.pop("quiet", None)
    return view_result(folder, out, **kwargs)
