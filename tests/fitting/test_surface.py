"""Closest points on a surface with holes: the rims (open edges) and the hits that land on them."""
from __future__ import annotations

import numpy as np
import trimesh

from fitting.surface import SurfaceQuery, open_edge_table, open_edges


def _sphere_with_a_hole():
    """A unit icosphere with the cap above z = 0.7 removed (a hole of radius ~0.71)."""
    m = trimesh.creation.icosphere(subdivisions=3)
    return m, m.submesh([np.flatnonzero(m.triangles_center[:, 2] < 0.7)], append=True)


def test_open_edges_are_the_rim_of_the_hole():
    closed, holed = _sphere_with_a_hole()
    assert len(open_edges(closed.faces)) == 0
    rim = open_edges(holed.faces)
    assert len(rim) > 10
    # every rim edge is used by one face and lies at the cut's height
    z = holed.vertices[rim.ravel(), 2]
    assert np.all((z > 0.5) & (z < 0.8))
    table = open_edge_table(holed.faces)
    assert table.sum() == len(rim)


def test_hits_over_the_hole_land_on_the_rim_and_others_do_not():
    closed, holed = _sphere_with_a_hole()
    over_hole = np.array([[0.0, 0.0, 1.3], [0.1, -0.05, 0.9], [0.3, 0.0, 0.95]])
    elsewhere = np.array([[0.0, 0.0, -1.3], [1.2, 0.0, 0.0], [0.0, -0.8, -0.2]])
    hits = SurfaceQuery(holed.vertices, holed.faces).closest(np.vstack([over_hole, elsewhere]), rims=True)
    assert hits.on_boundary.tolist() == [True] * 3 + [False] * 3
    # the rim points are exact closest points: at the cut, as far as the geometry says
    assert np.all(hits.points[:3, 2] > 0.5)
    closed_hits = SurfaceQuery(closed.vertices, closed.faces).closest(np.vstack([over_hole, elsewhere]), rims=True)
    assert not closed_hits.on_boundary.any()
    assert np.allclose(closed_hits.distances[3:], hits.distances[3:])
