"""Shared mesh geometry: triangle areas and the signed volume, checked against trimesh."""
from __future__ import annotations

import numpy as np
import trimesh

from data_schema.mesh import signed_volume, triangle_areas


def test_areas_and_volume_of_a_box_and_a_capsule():
    box = trimesh.creation.box(extents=(1.0, 2.0, 3.0))
    assert np.allclose(triangle_areas(box.vertices, box.faces), box.area_faces)
    assert np.isclose(triangle_areas(box.vertices, box.faces).sum(), 22.0)
    assert np.isclose(signed_volume(box.vertices, box.faces), 6.0)
    assert np.isclose(signed_volume(box.vertices, box.faces[:, ::-1]), -6.0)  # inward faces: negative
    body = trimesh.creation.capsule(height=1.2, radius=0.2, count=[24, 24])
    assert np.allclose(triangle_areas(body.vertices, body.faces), body.area_faces)
    assert np.isclose(signed_volume(body.vertices, body.faces), body.volume, rtol=1e-9)
