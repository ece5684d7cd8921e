"""Per-vertex fields of the features (for the sub-sample refinement) and the feature cache."""
from dataclasses import replace

import numpy as np

from lmnet import FeatureCache, compute_features
from lmnet.features import features_from_arrays, features_to_arrays


def test_vertex_fields_extend_the_sample(faust, small_params, tmp_path):
    item = faust["tr_reg_002"]
    scan = item.load_scan()
    ft = compute_features(scan.vertices, scan.faces, scan.normals, small_params, query_points=item.landmarks_m)
    v = len(ft.vertex_ids)
    assert 0.8 * small_params.max_vertices < v <= small_params.max_vertices   # the decimated working mesh
    assert ft.vertex_coords.shape == ft.vertex_normals.shape == (v, 3)
    assert np.allclose(ft.vertex_points, scan.vertices[ft.vertex_ids])
    # The Nystrom extension reproduces the sample's own canonical coordinates (up to the ~1%
    # asymmetry of the heat-method distances, which the MDS matrix averages out) ...
    diff = np.linalg.norm(ft.vertex_coords[ft.sample_working] - ft.canonical.coords, axis=1) * ft.scale
    assert np.median(diff) < 0.01 and diff.max() < 0.05, (np.median(diff), diff.max())
    # ... and each sample point is in its own geodesic cell.
    assert np.array_equal(ft.vertex_cell[ft.sample_working], np.arange(len(ft.sample_working)))
    # Every vertex lands near its cell's sample point in the canonical form too (a smooth extension):
    # as near as on the body, give or take the MDS distortion.
    d_xyz = np.linalg.norm(ft.vertex_points - ft.sample_points[ft.vertex_cell], axis=1)
    d_can = np.linalg.norm(ft.vertex_coords - ft.canonical.coords[ft.vertex_cell], axis=1) * ft.scale
    assert np.median(d_can) < 2 * np.median(d_xyz) + 0.01, (np.median(d_can), np.median(d_xyz))
    assert ft.query_normals.shape == (14, 3)
    assert np.allclose(np.linalg.norm(ft.query_normals, axis=1), 1.0, atol=1e-6)
    back = features_from_arrays(features_to_arrays(ft))
    assert np.allclose(back.vertex_coords, ft.vertex_coords, atol=1e-5)
    assert np.array_equal(back.vertex_cell, ft.vertex_cell)


def test_cache_recomputes_entries_without_needed_fields(faust, small_params, tmp_path):
    item = faust["tr_reg_003"]
    scan = item.load_scan()
    full = compute_features(scan.vertices, scan.faces, scan.normals, small_params)
    old = replace(full, vertex_ids=None, vertex_points=None, vertex_coords=None, vertex_normals=None, vertex_cell=None)
    calls = []

    def compute_old():
        calls.append("old")
        return old

    def compute_full():
        calls.append("full")
        return full

    cache = FeatureCache(tmp_path)
    assert cache.get(item.mesh, small_params, compute_old).vertex_coords is None
    fresh = FeatureCache(tmp_path)          # a later run reading the older entry from disk
    assert fresh.get(item.mesh, small_params, compute_full).vertex_coords is None   # not needed: reused
    got = fresh.get(item.mesh, small_params, compute_full, need=("vertex_coords",))
    assert got.vertex_coords is not None and calls == ["old", "full"]
    assert FeatureCache(tmp_path).get(item.mesh, small_params, compute_old, need=("vertex_coords",)).vertex_coords is not None
    assert calls == ["old", "full"]
