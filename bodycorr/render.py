"""Headless PNG pictures of meshes, points and line segments (matplotlib Agg, no screen needed).

The one rendering module of bodycorr: every stage that wants a picture to check builds
:class:`Panel` s out of layers and calls :func:`render_panels`.

>>> from bodycorr.render import MeshLayer, PointLayer, Panel, render_panels
>>> panels = [Panel((MeshLayer(v, f), PointLayer(p, labels=names)), title="front", view="front"),
...           Panel((MeshLayer(v, f),), view="left")]
>>> render_panels(panels, "out.png")                                  # doctest: +SKIP

How it draws. Each panel has an orthographic camera set from the subject's ``up`` and ``front``
directions (so scans that are not +y up can be drawn upright: compute ``up`` / ``front`` from their
landmarks with :func:`frame_from_landmarks`) and a named ``view`` or ``(elev, azim)`` in degrees.
Triangles are projected to 2-D, Lambert-shaded by a headlight (light from the camera, two-sided so
that scans with inconsistent orientation still look right), sorted back to front (painter's
algorithm) and drawn as one 2-D ``PolyCollection``; line segments and points come after, on top of
the mesh, so that landmarks and skeletons inside the body stay visible.

Why 2-D projection by hand and not ``mpl_toolkits.mplot3d``: mplot3d sorts each collection as a
whole against the others (points end up hidden behind or in front of the mesh at random), has no
exact equal aspect for orthographic views and re-projects on every draw, which is slower. The
projection here is one matrix product; sorting and shading are a few numpy lines.

Meshes with more faces than ``max_faces`` (default 40 000) are simplified for drawing with
pymeshlab's vertex clustering (per-vertex colours carried over by nearest vertex).
"""
from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path
from collections.abc import Sequence

import numpy as np

from data_schema.atomic import atomic_path
from data_schema.mesh import face_normals

log = logging.getLogger(__name__)

#: Named views: (elevation, azimuth) in degrees, azimuth about ``up`` from ``front`` towards the
#: subject's left. "front" looks at the subject's face, "left" at the subject's left side.
VIEWS: dict[str, tuple[float, float]] = {
    "front": (0.0, 0.0),
    "back": (0.0, 180.0),
    "left": (0.0, 90.0),
    "right": (0.0, -90.0),
    "top": (90.0, 0.0),
    "bottom": (-90.0, 0.0),
}

DEFAULT_MAX_FACES = 40_000


@dataclass(frozen=True, eq=False)
class MeshLayer:
    """A triangle mesh. ``color`` is one RGB triple (or matplotlib colour) or an (n, 3) per-vertex array."""

    vertices: np.ndarray
    faces: np.ndarray
    color: object = (0.8, 0.8, 0.8)
    alpha: float = 1.0


@dataclass(frozen=True, eq=False)
class PointLayer:
    """Points drawn on top of every mesh. ``color``: one RGB or (k, 3); ``size``: marker area in pt^2."""

    points: np.ndarray
    color: object = (1.0, 0.0, 0.0)
    size: float = 30.0
    labels: Sequence[str] | None = None


@dataclass(frozen=True, eq=False)
class LineLayer:
    """Line segments (k, 2, 3) drawn above meshes, below points. ``width`` in points."""

    segments: np.ndarray
    color: object = (0.0, 0.0, 0.0)
    width: float = 2.0


@dataclass(frozen=True, eq=False)
class Panel:
    """One picture: layers, a title, and a camera.

    ``view`` is a name in :data:`VIEWS` or ``(elev, azim)`` in degrees; ``up`` and ``front`` are the
    subject's up and facing directions in the data's own frame (defaults: +y up, facing +z).
    """

    layers: tuple
    title: str = ""
    view: str | tuple = "front"
    up: tuple | np.ndarray = (0.0, 1.0, 0.0)
    front: tuple | np.ndarray = (0.0, 0.0, 1.0)
    max_faces: int = field(default=DEFAULT_MAX_FACES)


# ----------------------------------------------------------------------------------------------
# colours

def bone_colors(n_bones: int = 17) -> np.ndarray:
    """(n_bones, 3) distinct RGB colours in [0, 1] (tab20 without its greys, then evenly spaced hues)."""
    from matplotlib import colormaps
    from matplotlib.colors import hsv_to_rgb

    tab = np.asarray(colormaps["tab20"].colors, dtype=float)
    tab = np.delete(tab, [14, 15], axis=0)  # the two greys look like an unweighted mesh
    if n_bones <= len(tab):
        # interleave dark and light members of tab20's pairs so consecutive bones differ in hue
        order = list(range(0, len(tab), 2)) + list(range(1, len(tab), 2))
        return tab[order][:n_bones].copy()
    hues = np.linspace(0.0, 1.0, n_bones, endpoint=False)
    sat = np.where(np.arange(n_bones) % 2 == 0, 0.85, 0.55)
    return hsv_to_rgb(np.stack([hues, sat, np.full(n_bones, 0.9)], axis=1))


def _rgb_array(color, n: int, what: str) -> np.ndarray:
    """``color`` as an (n, 3) float array; accepts one colour or one per item."""
    from matplotlib.colors import to_rgb

    if isinstance(color, str):
        return np.tile(np.asarray(to_rgb(color), dtype=float), (n, 1))
    c = np.asarray(color, dtype=float)
    if c.ndim == 1 and c.shape[0] in (3, 4):
        return np.tile(c[:3], (n, 1))
    if c.ndim == 2 and c.shape[0] == n and c.shape[1] in (3, 4):
        return c[:, :3]
    raise ValueError(f"{what} colour must be one RGB triple or an ({n}, 3) array, got shape {c.shape}")


def frame_from_landmarks(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(up, front) unit vectors of a subject from its (14, 3) landmarks, for :class:`Panel`."""
    from data_schema.landmarks import LANDMARK_INDEX, front_direction

    p = np.asarray(points, dtype=float)
    up = p[LANDMARK_INDEX["head"]] - p[LANDMARK_INDEX["crotch"]]
    up = up / np.linalg.norm(up)
    return up, front_direction(p)


# ----------------------------------------------------------------------------------------------
# camera

def camera_basis(view: str | tuple, up=(0.0, 1.0, 0.0), front=(0.0, 0.0, 1.0)) -> np.ndarray:
    """3x3 rows (screen right, screen up, towards the viewer) for a view of a subject.

    ``up`` and ``front`` need not be exactly orthogonal; ``front`` is made orthogonal to ``up``.
    """
    if isinstance(view, str):
        if view not in VIEWS:
            raise ValueError(f"unknown view {view!r}; use one of {sorted(VIEWS)} or (elev, azim)")
        elev, azim = VIEWS[view]
    else:
        elev, azim = (float(a) for a in view)
    u = np.asarray(up, dtype=float)
    u = u / np.linalg.norm(u)
    f = np.asarray(front, dtype=float)
    f = f - u * (f @ u)
    if np.linalg.norm(f) < 1e-9:  # front parallel to up: pick anything orthogonal
        f = np.cross(u, [1.0, 0.0, 0.0] if abs(u[0]) < 0.9 else [0.0, 0.0, 1.0])
    f = f / np.linalg.norm(f)
    left = np.cross(u, f)
    e, a = np.radians(elev), np.radians(azim)
    horiz = np.cos(a) * f + np.sin(a) * left
    d = np.cos(e) * horiz + np.sin(e) * u  # towards the viewer
    screen_up = u - d * (u @ d)
    if np.linalg.norm(screen_up) < 1e-6:  # looking straight down/up: the subject's front is screen up
        screen_up = horiz if np.sin(e) > 0 else -horiz
    screen_up = screen_up / np.linalg.norm(screen_up)
    right = np.cross(screen_up, d)
    return np.stack([right, screen_up, d])


# ----------------------------------------------------------------------------------------------
# meshes

def decimate_for_drawing(vertices: np.ndarray, faces: np.ndarray, max_faces: int,
                         colors: np.ndarray | None = None):
    """Simplify a mesh to at most about ``max_faces`` faces for drawing; per-vertex colours follow.

    Uses pymeshlab's vertex-clustering decimation (0.1 s on 100k faces; quadric edge collapse gives
    nicer meshes but took 2-7 s there, more than drawing them). Colours are carried to the new
    vertices from the nearest original vertex. Returns ``(vertices, faces, colors)``; the input is
    returned unchanged when it is small enough.
    """
    if len(faces) <= max_faces:
        return vertices, faces, colors
    import pymeshlab
    from scipy.spatial import cKDTree

    v = np.asarray(vertices, float)
    f = np.asarray(faces, np.int64)
    diag = float(np.linalg.norm(np.ptp(v, axis=0)))
    edge = float(np.mean(np.linalg.norm(v[f[:, 0]] - v[f[:, 1]], axis=1)))
    cell = edge * np.sqrt(len(f) / max_faces)  # faces scale with 1 / cell^2
    for _ in range(4):
        ms = pymeshlab.MeshSet()
        ms.add_mesh(pymeshlab.Mesh(vertex_matrix=v, face_matrix=f.astype(np.int32)))
        ms.meshing_decimation_clustering(threshold=pymeshlab.PercentageValue(100.0 * cell / diag))
        m = ms.current_mesh()
        if m.face_number() <= 1.1 * max_faces:
            break
        cell *= np.sqrt(m.face_number() / max_faces) * 1.05
    v2 = np.asarray(m.vertex_matrix(), dtype=float)
    f2 = np.asarray(m.face_matrix(), dtype=np.int64)
    c2 = None
    if colors is not None:
        _, nn = cKDTree(v).query(v2)
        c2 = np.asarray(colors)[nn]
    log.debug("decimated %d -> %d faces for drawing", len(f), len(f2))
    return v2, f2, c2


def _prepared_mesh(layer: MeshLayer, max_faces: int, cache: dict):
    """(vertices, faces, per-vertex colours or None) of a layer, decimated once per render call."""
    key = (id(layer), max_faces)
    if key not in cache:
        v = np.asarray(layer.vertices, dtype=float)
        f = np.asarray(layer.faces, dtype=np.int64)
        per_vertex = not isinstance(layer.color, str) and np.ndim(layer.color) == 2
        vc = _rgb_array(layer.color, len(v), "mesh") if per_vertex else None
        cache[key] = decimate_for_drawing(v, f, max_faces, vc) if len(f) else (v, f, vc)
    return cache[key]


def _mesh_polygons(layer: MeshLayer, basis: np.ndarray, max_faces: int, cache: dict):
    v, f, vc = _prepared_mesh(layer, max_faces, cache)
    if len(v) == 0 or len(f) == 0:
        return None
    tri = v[f]                                        # (m, 3, 3)
    n = face_normals(v, f, normalize=False)
    nn = np.linalg.norm(n, axis=1)
    keep = nn > 0
    tri, n, nn, f = tri[keep], n[keep], nn[keep], f[keep]
    n /= nn[:, None]
    # Lambert headlight, two-sided; a little ambient so that grazing faces are not black
    shade = 0.25 + 0.75 * np.abs(n @ basis[2])
    if vc is not None:
        base = vc[f].mean(axis=1)
    else:
        base = _rgb_array(layer.color, 1, "mesh")[0][None, :]
    rgb = np.clip(base * shade[:, None], 0.0, 1.0)
    rgba = np.concatenate([rgb, np.full((len(rgb), 1), float(layer.alpha))], axis=1)
    proj = tri @ basis.T                              # (m, 3, 3): screen x, y, depth
    return proj[:, :, :2], proj[:, :, 2].mean(axis=1), rgba


# ----------------------------------------------------------------------------------------------
# drawing

def _draw_panel(ax, panel: Panel, box_aspect: float = 1.5, cache: dict | None = None) -> None:
    """Draw one panel into ``ax``; ``box_aspect`` is the axes' height / width in inches."""
    from matplotlib.collections import LineCollection, PolyCollection

    basis = camera_basis(panel.view, panel.up, panel.front)
    polys, depths, colors, extents = [], [], [], []
    lines, points = [], []
    for layer in panel.layers:
        if isinstance(layer, MeshLayer):
            r = _mesh_polygons(layer, basis, panel.max_faces, {} if cache is None else cache)
            if r is not None:
                polys.append(r[0])
                depths.append(r[1])
                colors.append(r[2])
                extents.append(r[0].reshape(-1, 2))
        elif isinstance(layer, LineLayer):
            seg = np.asarray(layer.segments, dtype=float).reshape(-1, 2, 3)
            if len(seg):
                s2 = seg @ basis[:2].T
                lines.append((s2, layer))
                extents.append(s2.reshape(-1, 2))
        elif isinstance(layer, PointLayer):
            p = np.asarray(layer.points, dtype=float).reshape(-1, 3)
            if len(p):
                p2 = p @ basis[:2].T
                points.append((p2, layer))
                extents.append(p2)
        else:
            raise TypeError(f"unknown layer type {type(layer).__name__}; use MeshLayer, PointLayer or LineLayer")
    if polys:
        P = np.concatenate(polys)
        D = np.concatenate(depths)
        C = np.concatenate(colors)
        order = np.argsort(D, kind="stable")  # far (small depth) first: painter's algorithm
        # edges in the face colour hide the hairline seams antialiasing leaves between triangles
        pc = PolyCollection(P[order], facecolors=C[order], edgecolors=C[order], linewidths=0.25,
                            antialiaseds=False, zorder=1)
        ax.add_collection(pc)
    for s2, layer in lines:
        col = _rgb_array(layer.color, len(s2), "line")
        ax.add_collection(LineCollection(s2, colors=col, linewidths=layer.width, zorder=2,
                                         capstyle="round"))
    for p2, layer in points:
        col = _rgb_array(layer.color, len(p2), "point")
        ax.scatter(p2[:, 0], p2[:, 1], s=layer.size, c=col, edgecolors="black", linewidths=0.6, zorder=3)
        if layer.labels is not None:
            # labels point away from the middle of the picture, so pairs of points keep them apart
            cx = float(np.median(np.concatenate(extents)[:, 0])) if extents else 0.0
            for (x, y), lab in zip(p2, layer.labels):
                right = x >= cx
                ax.annotate(str(lab), (x, y), xytext=(4 if right else -4, 3), textcoords="offset points",
                            ha="left" if right else "right", fontsize=6.5, zorder=4,
                            bbox=dict(boxstyle="round,pad=0.15", fc="white", ec="none", alpha=0.75))
    if extents:
        E = np.concatenate(extents)
        lo, hi = E.min(axis=0), E.max(axis=0)
        pad = 0.04 * max(float(np.max(hi - lo)), 1e-9)
        lo, hi = lo - pad, hi + pad
        # grow the short side so that one data unit is as long on screen along x and y
        wx, wy = hi - lo
        if wy / wx > box_aspect:
            wx = wy / box_aspect
        else:
            wy = wx * box_aspect
        c = (lo + hi) / 2
        ax.set_xlim(c[0] - wx / 2, c[0] + wx / 2)
        ax.set_ylim(c[1] - wy / 2, c[1] + wy / 2)
    ax.set_aspect("equal", adjustable="box")
    ax.set_axis_off()
    if panel.title:
        ax.set_title(panel.title, fontsize=9)


def render_panels(panels: Sequence[Panel], path, *, panel_size=(4, 6), dpi: int = 100,
                  title: str | None = None, metadata: dict | None = None) -> Path:
    """Draw panels side by side into one PNG file (written atomically) and return its path.

    The image is ``len(panels) * panel_size[0] * dpi`` by ``panel_size[1] * dpi`` pixels.
    ``metadata``: PNG text entries (e.g. ``{"Software": ...}``), as matplotlib's ``savefig`` takes them.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    panels = list(panels)
    if not panels:
        raise ValueError("render_panels needs at least one panel")
    path = Path(path)
    w, h = panel_size
    fig = Figure(figsize=(w * len(panels), h), dpi=dpi)
    FigureCanvasAgg(fig)
    lines = title.count("\n") + 1 if title else 0
    # One title line takes the top 9% of a 6-inch panel; each further line about 0.19 inch more.
    top = 0.96 if not title else 0.91 if lines == 1 else 1.0 - (0.35 + 0.19 * lines) / h
    cache: dict = {}  # decimated meshes, shared by the panels of this call only
    for i, panel in enumerate(panels):
        ax = fig.add_axes((i / len(panels), 0.01, 1.0 / len(panels), top - 0.01))
        _draw_panel(ax, panel, box_aspect=(top - 0.01) * h / w, cache=cache)
    if title:
        fig.suptitle(title, fontsize=11, y=0.99, va="top")
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png", facecolor="white", metadata=metadata)
    return path


def views(layers: Sequence, views: Sequence = ("front", "left"), *, titles: Sequence[str] | None = None,
          up=(0.0, 1.0, 0.0), front=(0.0, 0.0, 1.0)) -> list[Panel]:
    """The same layers seen from several views, one :class:`Panel` each."""
    titles = titles or [v if isinstance(v, str) else f"elev {v[0]:g} azim {v[1]:g}" for v in views]
    return [Panel(tuple(layers), title=t, view=v, up=up, front=front) for v, t in zip(views, titles)]


# ----------------------------------------------------------------------------------------------
# rigged bodies (template, posed template): mesh coloured by dominant bone, skeleton, landmarks

def skeleton_segments(joints: np.ndarray) -> np.ndarray:
    """(17, 2, 3) head -> tail segments of the 17 bones from (18, 3) joint positions."""
    from data_schema.skeleton import BONE_JOINTS

    j = np.asarray(joints, dtype=float)
    return np.stack([j[[h for h, _ in BONE_JOINTS]], j[[t for _, t in BONE_JOINTS]]], axis=1)


def rig_layers(vertices: np.ndarray, faces: np.ndarray, weights: np.ndarray | None = None,
               joints: np.ndarray | None = None, landmarks: np.ndarray | None = None,
               labels: Sequence[str] | None = None, *, alpha: float = 1.0) -> tuple:
    """Layers showing a rigged body: the mesh coloured by each vertex's dominant bone (grey when
    ``weights`` is None), the skeleton as black lines with joints as small dots, and the landmarks
    as labelled red points (labels default to the 14 landmark names when 14 points are given)."""
    from data_schema.landmarks import LANDMARK_NAMES

    if weights is not None:
        color = bone_colors(np.shape(weights)[1])[np.argmax(weights, axis=1)]
    else:
        color = (0.8, 0.8, 0.8)
    layers = [MeshLayer(vertices, faces, color=color, alpha=alpha)]
    if joints is not None:
        layers.append(LineLayer(skeleton_segments(joints), color=(0.05, 0.05, 0.05), width=2.0))
        layers.append(PointLayer(np.asarray(joints), color=(1.0, 1.0, 1.0), size=12))
    if landmarks is not None:
        lm = np.asarray(landmarks, dtype=float)
        if labels is None and len(lm) == len(LANDMARK_NAMES):
            labels = LANDMARK_NAMES
        layers.append(PointLayer(lm, color=(0.9, 0.05, 0.05), size=28, labels=labels))
    return tuple(layers)
