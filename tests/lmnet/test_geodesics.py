"""Geodesics and disc descriptors against the sphere's closed forms."""
import numpy as np
import pytest
import trimesh

from lmnet.features import DISC_BLOCK, disc_descriptors
from lmnet.geodesics import GeodesicSolver, working_mesh

RADIUS = 0.5


@pytest.fixture(scope="module")
def sphere():
    """A 10242-vertex icosphere of radius 0.5 m (the size of a body part) and its exact geodesics."""
    m = trimesh.creation.icosphere(subdivisions=5, radius=RADIUS)
    return np.asarray(m.vertices), np.asarray(m.faces)


def great_circle(points: np.ndarray, sources: np.ndarray) -> np.ndarray:
    """(S, n) exact geodesic distances on the sphere from ``sources`` (S, 3) to ``points`` (n, 3)."""
    c = np.clip((sources @ points.T) / RADIUS ** 2, -1.0, 1.0)
    return RADIUS * np.arccos(c)


def test_disc_descriptors_match_the_spherical_cap(sphere):
    v, f = sphere
    wm = working_mesh(v, f, max_vertices=len(v))
    sources = np.arange(0, len(v), 97)            # more than one block of sources
    assert len(sources) > DISC_BLOCK
    d = great_circle(v, v[sources])
    radii = np.array([0.1, 0.2, 0.4])       # discs of 40 vertices and more (edges ~1.5 cm)
    got = disc_descriptors(d, wm.vertex_area, radii)
    # a geodesic disc of radius r on a sphere of radius R has area 2 pi R^2 (1 - cos(r / R))
    cap = 2 * np.pi * RADIUS ** 2 * (1 - np.cos(radii / RADIUS)) / (np.pi * radii ** 2)
    # within the vertex-area discretisation: about 40 / 170 / 700 vertices per disc
    assert (np.abs(got - cap).max(axis=0) < [0.06, 0.025, 0.01]).all()
    # and the blocks add up to the whole-matrix sums
    direct = np.stack([((d < r) @ wm.vertex_area) / (np.pi * r * r) for r in radii], axis=1)
    np.testing.assert_allclose(got, direct, rtol=1e-12)


def test_heat_geodesics_on_a_decimated_copy_stay_close(sphere):
    """The working mesh of a dense input is a decimation of it; its heat-method distances, read
    at the scan vertices it maps to, stay within about a centimetre of the exact ones (the heat
    method smooths over an edge length: on the full 10k-vertex sphere the mean error is 5 mm)."""
    v, f = sphere
    wm = working_mesh(v, f, max_vertices=2500)
    assert 2000 <= len(wm.vertices) <= 2500
    # every working vertex maps to a scan vertex at most a working edge away
    assert np.linalg.norm(v[wm.to_scan] - wm.vertices, axis=1).max() < 0.02
    assert wm.area == pytest.approx(4 * np.pi * RADIUS ** 2, rel=0.01)
    sources = np.array([0, 500, 1500])
    heat = GeodesicSolver(wm.vertices, wm.faces).distances_from(sources)
    exact = great_circle(v[wm.to_scan], v[wm.to_scan[sources]])
    assert np.abs(heat - exact).max() < 0.045          # 3.1 cm measured, over distances up to 1.57 m
    assert np.abs(heat - exact).mean() < 0.015         # 9.6 mm measured


def test_farthest_point_sample_picks_the_farthest_point_each_time(sphere):
    from lmnet.geodesics import farthest_point_sample

    v, _ = sphere
    rng = np.random.default_rng(3)
    pts = v * rng.uniform(0.8, 1.2, size=(len(v), 1))     # an uneven shell: no ties
    idx = farthest_point_sample(pts, 60)
    assert len(set(idx.tolist())) == 60
    assert idx[0] == np.argmax(np.linalg.norm(pts - pts.mean(axis=0), axis=1))
    for k in (1, 10, 59):
        d = np.linalg.norm(pts[:, None] - pts[idx[:k]][None], axis=2).min(axis=1)
        assert idx[k] == np.argmax(d)
    # the sample follows the points, not their order or placement
    perm = rng.permutation(len(pts))
    rot = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    moved = farthest_point_sample(pts[perm] @ rot.T + 1.0, 60)
    np.testing.assert_array_equal(perm[moved], idx)


def test_edge_graph_holds_each_mesh_edge_once_with_its_length(sphere):
    from lmnet.extremes import edge_graph

    v, f = sphere
    m = trimesh.Trimesh(v, f, process=False)
    g = edge_graph(v, f).tocoo()
    upper = g.row < g.col
    got = dict(zip(zip(g.row[upper].tolist(), g.col[upper].tolist()), g.data[upper]))
    want = np.sort(m.edges_unique, axis=1)
    assert len(got) == len(want) and (g.data > 0).all()
    np.testing.assert_allclose([got[(a, b)] for a, b in want.tolist()], m.edges_unique_length, rtol=1e-12)
