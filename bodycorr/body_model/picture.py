"""The picture of a body model: the mean body and each of the first modes at -3 and +3 standard deviations."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from data_schema.body_model import BodyModel

#: Standard deviations of the pictured bodies either side of the mean.
PICTURE_SD = 3.0
#: Colour of the mean body; the others are coloured from it towards red by how far each vertex moved.
MEAN_COLOR = np.array([0.78, 0.78, 0.78])
MOVED_COLOR = np.array([0.85, 0.2, 0.15])
#: PNG ``Software`` entry that marks a picture ``bodycorr model show`` wrote.
SOFTWARE = "bodycorr model show"


def _upright(model: BodyModel) -> tuple[np.ndarray, np.ndarray]:
    """Up and front of the model's mean body. A rest-posed model is in the template frame (+y up, +z
    front). A posed one is in its first training body's frame (Procrustes aligns to it), which may lie
    any way: up is then the mean body's longest principal axis and the camera looks along its shortest
    (front or back: which one is not known without landmarks)."""
    if model.meta.get("posture", "rest") == "rest":
        return np.array([0.0, 1.0, 0.0]), np.array([0.0, 0.0, 1.0])
    X = model.mean - model.mean.mean(axis=0)
    _, _, vt = np.linalg.svd(X, full_matrices=False)
    up = vt[0] * np.sign(vt[0] @ np.array([0.0, 1.0, 0.0]) or 1.0)
    return up, vt[2]


def draw_modes(model: BodyModel, path: str | Path, n_modes: int = 3, title: str | None = None) -> Path:
    """Render the mean and each of the first ``n_modes`` modes at -3 / +3 standard deviations (front
    views, one row: mean, then -3 / +3 of mode 1, 2, ...) into a PNG; vertices coloured by how far they
    moved from the mean (red: the most in the picture)."""
    from ..render import MeshLayer, Panel, render_panels

    up, front = _upright(model)
    k = min(int(n_modes), model.n_components)
    panels = [Panel((MeshLayer(model.mean, model.faces, color=MEAN_COLOR),), title="mean", up=up, front=front)]
    bodies, titles = [], []
    for c in range(k):
        ratio = model.explained_variance_ratio[c]
        share = f", {100 * ratio:.0f}%" if np.isfinite(ratio) else ""
        for sign in (-1.0, 1.0):
            beta = np.zeros(c + 1)
            beta[c] = sign * PICTURE_SD
            bodies.append(model.body(beta))
            titles.append(f"mode {c + 1}{share}: {sign * PICTURE_SD:+.0f} sd")
    # one colour scale for the whole picture, so that the modes compare
    moved = [np.linalg.norm(v - model.mean, axis=1) for v in bodies]
    top = max([float(m.max()) for m in moved] + [1e-12])
    for v, m, t in zip(bodies, moved, titles):
        w = (m / top)[:, None]
        panels.append(Panel((MeshLayer(v, model.faces, color=(1 - w) * MEAN_COLOR + w * MOVED_COLOR),),
                            title=t, up=up, front=front))
    head = title or (f"body model ({model.meta.get('posture', 'rest')} posture, {model.meta.get('n_training', '?')} "
                     f"bodies, {model.n_components} modes)")
    return render_panels(panels, path, panel_size=(2.6, 5.0), dpi=100, title=head, metadata={"Software": SOFTWARE})


def is_modes_picture(path: str | Path) -> bool:
    """True if ``path`` is a PNG that :func:`draw_modes` wrote (its ``Software`` entry)."""
    try:
        from PIL import Image

        with Image.open(path) as im:
            return im.format == "PNG" and im.info.get("Software") == SOFTWARE
    except Exception:  # noqa: BLE001 -- anything unreadable is simply not our picture
        return False


__all__ = ["PICTURE_SD", "SOFTWARE", "draw_modes", "is_modes_picture"]
