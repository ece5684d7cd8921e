"""Contact sheet of a synthetic database: a grid of its scans with their landmarks (PNG)."""
from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from data_schema.atomic import atomic_path


def contact_sheet(database: str | Path, path: str | Path, n: int = 12, columns: int = 6) -> Path:
    """Render the first ``n`` scans of a database (facing the camera, landmarks in red) to ``path``.

    ``bodycorr.render.render_panels`` draws one row; rows are stacked here.
    """
    import matplotlib.image as mpimg

    from bodycorr.render import MeshLayer, Panel, PointLayer, render_panels
    from data_schema.database import open_database

    db = open_database(database)
    panels = []
    for item in list(db)[:n]:
        scan = item.load_scan()
        m = item.meta
        deg = m.get("degradations", {})
        rem = deg.get("remesh", {}).get("method", "")
        title = (f"{m.get('pose', item.id)}: {len(scan.vertices) / 1000:.1f}k v, {m.get('height_m', 0):.2f} m,"
                 f" {rem[:3]}, {len(deg.get('holes', []))} h")
        yaw = np.radians(m.get("posture", {}).get("yaw_deg", 0.0))
        front = (float(np.sin(yaw)), 0.0, float(np.cos(yaw)))
        panels.append(Panel((MeshLayer(scan.vertices, scan.faces), PointLayer(item.landmarks_m, size=10)),
                            title=title, front=front))
    path = Path(path)
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for r, s in enumerate(range(0, len(panels), columns)):
            row = panels[s:s + columns]
            f = render_panels(row, Path(tmp) / f"row{r}.png", panel_size=(2.6, 4.2))
            img = mpimg.imread(f)
            rows.append(img)
        width = max(im.shape[1] for im in rows)
        rows = [np.pad(im, ((0, 0), (0, width - im.shape[1]), (0, 0)), constant_values=1.0) for im in rows]
        sheet = np.concatenate(rows, axis=0)
        with atomic_path(path) as out_tmp:
            mpimg.imsave(out_tmp, sheet)
    return path
