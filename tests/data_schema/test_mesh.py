"""Shared mesh geometry: triangle areas and the signed volume, checked against trimesh; the edge list;
the connected components."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

from data_schema.mesh import (mesh_components, mesh_edges, mesh_edges_with_counts, open_edges, signed_volume,
                              triangle_areas)


def test_areas_and_volume_of_a_box_and_a_capsule():
    box = trimesh.creation.box(extents=(1.0, 2.0, 3.0))
    assert np.allclose(triangle_areas(box.vertices, box.faces), box.area_faces)
    assert np.isclose(triangle_areas(box.vertices, box.faces).sum(), 22.0)
    assert np.isclose(signed_volume(box.vertices, box.faces), 6.0)
    assert np.isclose(signed_volume(box.vertices, box.faces[:, ::-1]), -6.0)  # inward faces: negative
    body = trimesh.creation.capsule(height=1.2, radius=0.2, count=[24, 24])
    assert np.allclose(triangle_areas(body.vertices, body.faces), body.area_faces)
    assert np.isclose(signed_volume(body.vertices, body.faces), body.volume, rtol=1e-9)


def test_two_triangles_share_one_edge():
    # a square cut along its diagonal 1-2; the second face wound the other way round the shared edge
    faces = np.array([[0, 1, 2], [2, 1, 3]])
    edges, counts = mesh_edges_with_counts(faces)
    np.testing.assert_array_equal(edges, [[0, 1], [0, 2], [1, 2], [1, 3], [2, 3]])
    np.testing.assert_array_equal(counts, [1, 1, 2, 1, 1])
    assert edges.dtype == np.int64
    np.testing.assert_array_equal(mesh_edges(faces), edges)
    np.testing.assert_array_equal(open_edges(faces), [[0, 1], [0, 2], [1, 3], [2, 3]])


def test_edges_of_a_closed_mesh():
    sphere = trimesh.creation.icosphere(subdivisions=3)
    edges, counts = mesh_edges_with_counts(sphere.faces)
    assert len(sphere.vertices) - len(edges) + len(sphere.faces) == 2   # Euler characteristic of a sphere
    assert (counts == 2).all() and len(open_edges(sphere.faces)) == 0
    # the same edges as trimesh's, in the rows' lexicographic order
    want = np.unique(np.sort(sphere.edges_unique, axis=1), axis=0)
    np.testing.assert_array_equal(edges, want)
    assert mesh_edges(np.zeros((0, 3), np.int64)).shape == (0, 2)


def test_components_of_a_triangle_and_a_quad():
    # a quad cut into two triangles (vertices 3-6) and, apart from it, a lone triangle (0-2), listed
    # after the quad; vertex 7 is in no face
    faces = np.array([[3, 4, 5], [5, 4, 6], [0, 1, 2]])
    n, labels = mesh_components(faces, n_vertices=8)
    # numbered by each component's smallest vertex: the triangle is 0, the quad 1, vertex 7 alone is 2
    assert n == 3
    np.testing.assert_array_equal(labels, [0, 0, 0, 1, 1, 1, 1, 2])
    np.testing.assert_array_equal(labels[faces[:, 0]], [1, 1, 0])   # each face's component
    # without n_vertices the mesh ends at the largest index used: two components, vertex 7 unknown
    n, labels = mesh_components(faces)
    assert n == 2 and len(labels) == 7
    # an index no face uses inside the range is a component of its own, with no faces
    n, labels = mesh_components(np.array([[4, 5, 6], [6, 5, 7], [0, 1, 2]]))   # the quad on 4-7: 3 unused
    assert n == 3
    np.testing.assert_array_equal(labels, [0, 0, 0, 1, 2, 2, 2, 2])
    # faces meeting at one vertex only are one component
    assert mesh_components(np.array([[0, 1, 2], [2, 3, 4]]))[0] == 1
    with pytest.raises(ValueError, match="vertex 6"):
        mesh_components(faces, n_vertices=6)
    n, labels = mesh_components(np.zeros((0, 3), np.int64))
    assert n == 0 and labels.shape == (0,)
    assert mesh_components(np.zeros((0, 3), np.int64), n_vertices=2)[0] == 2


def test_components_of_a_sphere_and_its_shifted_copies():
    sphere = trimesh.creation.icosphere(subdivisions=2)
    k = len(sphere.vertices)
    faces = np.concatenate([sphere.faces + 2 * k, sphere.faces, sphere.faces + k])
    n, labels = mesh_components(faces)
    assert n == 3
    np.testing.assert_array_equal(labels, np.repeat([0, 1, 2], k))
