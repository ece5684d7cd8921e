"""The shared headless renderer writes real, non-blank pictures of the right size."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh
from matplotlib.image import imread

from bodycorr.render import (LineLayer, MeshLayer, Panel, PointLayer, bone_colors, camera_basis,
                             decimate_for_drawing, render_panels, views)


def _sphere():
    m = trimesh.creation.icosphere(subdivisions=3, radius=0.5)
    return np.asarray(m.vertices), np.asarray(m.faces, dtype=np.int64)


def test_render_writes_png_of_the_right_size(tmp_path):
    v, f = _sphere()
    col = np.where(v[:, :1] > 0, [[1.0, 0.0, 0.0]], [[0.0, 0.0, 1.0]])
    panels = [
        Panel((MeshLayer(v, f, color=col), PointLayer(v[:3], labels=["a", "b", "c"]),
               LineLayer(np.stack([v[:2], v[2:4]], axis=1))), title="front", view="front"),
        Panel((MeshLayer(v, f),), title="side", view=(30, 45)),
    ]
    out = render_panels(panels, tmp_path / "x.png", panel_size=(3, 4), dpi=50, title="t")
    img = imread(out)
    assert img.shape[:2] == (4 * 50, 2 * 3 * 50)
    assert img[..., :3].var() > 1e-3  # not blank
    # the left panel shows red and blue halves (left of subject = +x = screen right in front view)
    left = img[:, : 3 * 50, :3]
    red = (left[..., 0] > 0.5) & (left[..., 2] < 0.3)
    blue = (left[..., 2] > 0.5) & (left[..., 0] < 0.3)
    cols = np.arange(left.shape[1])[None, :].repeat(left.shape[0], 0)
    assert red.sum() > 100 and blue.sum() > 100
    assert cols[red].mean() > cols[blue].mean()


def test_points_are_drawn_on_top_of_the_mesh(tmp_path):
    v, f = _sphere()
    # a point at the centre of the sphere: hidden by the surface in a real renderer, shown here
    out = render_panels([Panel((MeshLayer(v, f), PointLayer(np.zeros((1, 3)), color=(0, 1, 0), size=200)))],
                        tmp_path / "p.png", panel_size=(2, 2), dpi=50)
    img = imread(out)[..., :3]
    green = (img[..., 1] > 0.6) & (img[..., 0] < 0.3) & (img[..., 2] < 0.3)
    assert green.sum() > 20


def test_camera_views_follow_the_subject_frame():
    # front view of a +y-up, +z-facing subject: screen right = subject's left (+x)
    b = camera_basis("front")
    assert np.allclose(b, np.eye(3))
    # a subject lying along x (up = +x) facing +y: screen up must be +x
    b = camera_basis("front", up=(1, 0, 0), front=(0, 1, 0))
    assert np.allclose(b[1], [1, 0, 0]) and np.allclose(b[2], [0, 1, 0])
    for view in ("back", "left", "right", "top", "bottom", (10, 20)):
        b = camera_basis(view)
        assert np.allclose(b @ b.T, np.eye(3), atol=1e-9) and np.linalg.det(b) > 0
    with pytest.raises(ValueError):
        camera_basis("sideways")


def test_large_meshes_are_decimated_and_keep_colours():
    m = trimesh.creation.icosphere(subdivisions=5)  # 20480 faces
    v, f = np.asarray(m.vertices), np.asarray(m.faces)
    c = np.where(v[:, :1] > 0, [[1.0, 0, 0]], [[0, 0, 1.0]])
    v2, f2, c2 = decimate_for_drawing(v, f, 4000, c)
    assert 2000 < len(f2) <= 4400
    assert np.all(np.isin(c2, [0.0, 1.0]))
    assert np.mean((c2[:, 0] > 0.5) == (v2[:, 0] > 0)) > 0.97
    # the shape survives: the decimated vertices lie on the sphere
    assert np.abs(np.linalg.norm(v2, axis=1) - 1.0).max() < 0.05
    v3, f3, c3 = decimate_for_drawing(v, f, 30000, c)
    assert v3 is v and f3 is f and c3 is c


def test_bone_colors_are_distinct():
    c = bone_colors(17)
    assert c.shape == (17, 3) and c.min() >= 0 and c.max() <= 1
    d = np.linalg.norm(c[:, None] - c[None], axis=2) + np.eye(17)
    assert d.min() > 0.1
    assert bone_colors(30).shape == (30, 3)


def test_views_helper_makes_one_panel_per_view():
    v, f = _sphere()
    ps = views([MeshLayer(v, f)], ("front", "left", (10, 10)))
    assert [p.view for p in ps] == ["front", "left", (10, 10)]


def _ink_bbox(img):
    """(height, width) of the non-white part of an image."""
    ink = img[..., :3].min(axis=2) < 0.9
    ys, xs = np.nonzero(ink)
    return np.ptp(ys) + 1, np.ptp(xs) + 1


def test_scan_drawn_upright_with_frame_from_landmarks(shared_data, tmp_path):
    """A SCAPE body (not +y up in general) drawn with up/front from its landmarks stands upright."""
    import json

    from bodycorr.render import frame_from_landmarks
    from data_schema.landmarks import LANDMARK_NAMES

    from scipy.spatial.transform import Rotation

    m = trimesh.load(shared_data / "scape" / "mesh000.ply", process=False)
    # tip the body over by a random rotation, so that no axis is up
    rot = Rotation.from_euler("zxy", [65, 40, 20], degrees=True).as_matrix()
    m = trimesh.Trimesh(np.asarray(m.vertices) @ rot.T, m.faces, process=False)
    ids = json.loads((shared_data / "scape" / "landmarks.json").read_text())["vertex_ids"]
    lm = np.asarray(m.vertices)[[ids[n] for n in LANDMARK_NAMES]]
    up, front = frame_from_landmarks(lm)
    assert np.abs(up).max() < 0.95  # really tipped over
    assert np.isclose(np.linalg.norm(up), 1) and abs(up @ front) < 0.5
    out = render_panels([Panel((MeshLayer(m.vertices, m.faces),), view="front", up=up, front=front)],
                        tmp_path / "s.png", panel_size=(4, 4), dpi=50)
    h, w = _ink_bbox(imread(out))
    assert h > 1.8 * w  # a standing person, seen from the front: much taller than wide
    # seen from the top the same body is short
    out = render_panels([Panel((MeshLayer(m.vertices, m.faces),), view="top", up=up, front=front)],
                        tmp_path / "t.png", panel_size=(4, 4), dpi=50)
    h2, w2 = _ink_bbox(imread(out))
    assert h2 < 0.8 * h


def test_rig_layers_and_skeleton_segments(default_template, tmp_path):
    from bodycorr.render import rig_layers, skeleton_segments
    from data_schema.skeleton import BONE_JOINTS

    t = default_template
    seg = skeleton_segments(t.joints)
    assert seg.shape == (17, 2, 3)
    assert np.allclose(seg[:, 0], t.joints[[h for h, _ in BONE_JOINTS]])
    layers = rig_layers(t.vertices, t.faces, t.weights, t.joints, t.landmarks)
    mesh = layers[0]
    assert isinstance(mesh, MeshLayer) and np.shape(mesh.color) == (len(t.vertices), 3)
    assert isinstance(layers[-1], PointLayer) and len(layers[-1].labels) == 14
    out = render_panels([Panel(layers, view="front")], tmp_path / "r.png", panel_size=(3, 4), dpi=60)
    img = imread(out)
    assert img.shape[:2] == (240, 180)
    # many distinct bone colours are visible
    q = (img[..., :3] * 8).astype(int).reshape(-1, 3)
    assert len(np.unique(q, axis=0)) > 20
