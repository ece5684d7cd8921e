"""Per-vertex fields of the features (for the sub-sample refinement) and the feature cache."""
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


def test_cache_key_carries_the_format_version(faust, small_params, tmp_path, monkeypatch):
    """An entry written by another feature-cache version is never read: it is recomputed."""
    from lmnet import features

    item = faust["tr_reg_003"]
    scan = item.load_scan()
    full = compute_features(scan.vertices, scan.faces, scan.normals, small_params)
    calls = []

    def compute():
        calls.append(1)
        return full

    FeatureCache(tmp_path).get(item.mesh, small_params, compute)
    got = FeatureCache(tmp_path).get(item.mesh, small_params, compute)     # read back from disk
    assert len(calls) == 1 and np.allclose(got.vertex_coords, full.vertex_coords, atol=1e-5)
    old_key = FeatureCache.key(item.mesh, small_params)
    monkeypatch.setattr(features, "FEATURE_CACHE_VERSION", features.FEATURE_CACHE_VERSION + 1)
    assert FeatureCache.key(item.mesh, small_params) != old_key
    FeatureCache(tmp_path).get(item.mesh, small_params, compute)
    assert len(calls) == 2 and len(list(tmp_path.glob("*.npz"))) == 2


def test_cache_entries_lacking_a_field_are_recomputed(faust, small_params, tmp_path):
    """Every ScanFeatures field is required: a cache file without one is not used."""
    item = faust["tr_reg_003"]
    scan = item.load_scan()
    full = compute_features(scan.vertices, scan.faces, scan.normals, small_params)
    arrays = features_to_arrays(full)
    arrays.pop("vertex_cell")
    np.savez(tmp_path / f"{FeatureCache.key(item.mesh, small_params)}.npz", **arrays)
    calls = []

    def compute():
        calls.append(1)
        return full

    got = FeatureCache(tmp_path).get(item.mesh, small_params, compute)
    assert calls == [1] and np.array_equal(got.vertex_cell, full.vertex_cell)
