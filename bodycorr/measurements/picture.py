"""A picture of where each measurement was taken: the rest-posed body, front and side, with every
tape (convex hull of the cut) and every length drawn on it."""
from __future__ import annotations

from pathlib import Path

import numpy as np

#: Colours of the drawn measurements: circumferences, lengths.
TAPE_COLOR = (0.85, 0.1, 0.1)
LENGTH_COLOR = (0.1, 0.35, 0.9)
#: The PNG text entry that marks a picture as written by ``bodycorr measure`` (so that ``--overwrite``
#: may replace it, and nothing else).
SOFTWARE = "bodycorr measure"
#: Measurement values per line of the picture's title.
PER_LINE = 4


def draw_measurements(path, body, taken: dict, title: str = "") -> Path:
    """Front, left and back views of ``body`` (a :class:`~bodycorr.measurements.rest.RestBody`) with
    the measurements of ``taken`` (``{name: Taken}``) drawn; returns the PNG's path."""
    from ..render import LineLayer, MeshLayer, Panel, render_panels

    tapes, lengths = [], []
    for t in taken.values():
        if t.value is None or len(t.polyline) < 2:
            continue
        seg = np.stack([t.polyline[:-1], t.polyline[1:]], axis=1)
        (tapes if t.kind == "circumference" else lengths).append(seg)
    layers = [MeshLayer(body.vertices, body.faces, (0.78, 0.78, 0.84), alpha=0.55)]
    if tapes:
        layers.append(LineLayer(np.concatenate(tapes), color=TAPE_COLOR, width=1.6))
    if lengths:
        layers.append(LineLayer(np.concatenate(lengths), color=LENGTH_COLOR, width=1.6))
    panels = [Panel(tuple(layers), title=v, view=v) for v in ("front", "left", "back")]
    values = [f"{n} {100 * t.value:.1f}" for n, t in taken.items() if t.value is not None]
    lines = [", ".join(values[i:i + PER_LINE]) for i in range(0, len(values), PER_LINE)]
    head = (title + " (cm)\n" if title else "(cm)\n") + "\n".join(lines)
    return render_panels(panels, path, panel_size=(4.5, 6.5 + 0.25 * len(lines)), dpi=100, title=head,
                         metadata={"Software": SOFTWARE})


def is_picture_file(path) -> bool:
    """True if ``path`` is a PNG written by :func:`draw_measurements`."""
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            return im.format == "PNG" and im.info.get("Software") == SOFTWARE
    except (OSError, UnidentifiedImageError, ValueError):
        return False


__all__ = ["draw_measurements", "is_picture_file"]
