"""LandmarkModel: training, prediction on held-out and partial real scans, save/load."""
import json

import numpy as np
import pytest
from scipy.spatial import cKDTree

from data_schema.errors import InputError, SchemaError
from data_schema.landmarks import LANDMARK_INDEX
from data_schema.scan import scan_from_arrays
from lmnet import LandmarkModel, LandmarkOption
from lmnet.orientation import LIMB_PARTNERS


def _errors(option, truth):
    return np.linalg.norm(option.points - truth, axis=1)


def test_predicts_held_out_subject(trained, faust, feature_cache):
    item = faust["tr_reg_043"]
    scan = item.load_scan()
    options = trained.predict(scan)
    assert len(options) == 8 and all(isinstance(o, LandmarkOption) for o in options)
    assert [o.score for o in options] == sorted((o.score for o in options), reverse=True)
    assert len({tuple(o.flip) for o in options}) == 8
    best = options[0]
    assert best.points.shape == (14, 3) and best.vertex_ids.shape == (14,)
    # Points are vertices of the scan, in its own frame.
    assert np.allclose(scan.vertices[best.vertex_ids], best.points)
    err = _errors(best, item.landmarks_m)
    assert err.mean() < 0.07, err
    # The automatic choice is not the mirror image: it beats the left/right-swapped labelling.
    from data_schema.landmarks import MIRROR_PERMUTATION
    swapped = np.linalg.norm(best.points[MIRROR_PERMUTATION] - item.landmarks_m, axis=1).mean()
    assert err.mean() < swapped
    assert best.chirality > 0


def _cut_holes(scan, centres, radius):
    """Remove every face with a vertex within ``radius`` of one of the centres."""
    d = np.min(np.linalg.norm(scan.vertices[:, None, :] - centres[None], axis=2), axis=1)
    drop = d < radius
    keep = ~np.any(drop[scan.faces], axis=1)
    return scan_from_arrays(scan.vertices, scan.faces[keep], units="m")


def test_partial_scan_still_lands_within_10cm(trained, faust):
    item = faust["tr_reg_047"]
    scan = item.load_scan()
    truth = item.landmarks_m
    rng = np.random.default_rng(5)
    # Five holes of 4 cm radius at random places at least 12 cm away from every landmark.
    far = np.flatnonzero(cKDTree(truth).query(scan.vertices)[0] > 0.12)
    centres = scan.vertices[rng.choice(far, size=5, replace=False)]
    holed = _cut_holes(scan, centres, 0.04)
    assert holed.n_vertices < scan.n_vertices - 50  # the holes are real
    best = trained.predict(holed)[0]
    err = _errors(best, truth)
    assert err.mean() < 0.10, err
    assert np.sum(err < 0.10) >= 12, err


def test_save_load_round_trip(trained, faust, feature_cache, tmp_path):
    path = trained.save(tmp_path / "m.lmnet.npz")
    loaded = LandmarkModel.load(path)
    assert loaded.graph == trained.graph
    assert loaded.features == trained.features
    assert loaded.k_ == trained.k_
    assert set(loaded.orient_cond_) == set(trained.orient_cond_) == {LANDMARK_INDEX[n] for n in LIMB_PARTNERS}
    ft = trained.item_features(faust["tr_reg_041"], feature_cache)
    a, b = trained.predict_features(ft), loaded.predict_features(ft)
    for x, y in zip(a, b):
        assert np.array_equal(x.vertex_ids, y.vertex_ids)
        assert np.array_equal(x.flip, y.flip)
        assert x.score == pytest.approx(y.score, rel=1e-5, abs=1e-3)  # reference cloud stored as float32
    assert path.stat().st_size < 5e6


def test_pgmpy_inference_gives_the_same_options(trained, faust, feature_cache):
    ft = trained.item_features(faust["tr_reg_045"], feature_cache)
    ref = trained.predict_features(ft)
    other = LandmarkModel(graph=trained.graph, features=trained.features, n_candidates=trained.n_candidates,
                          inference="pgmpy")
    for k in ("mean_", "loc_", "desc_", "edge_", "orient_", "orient_cond_", "ref_cloud_"):
        setattr(other, k, getattr(trained, k))
    other._prepare()
    got = other.predict_features(ft)
    for x, y in zip(ref, got):
        assert np.array_equal(x.vertex_ids, y.vertex_ids)
        assert x.score == pytest.approx(y.score, abs=1e-6)


def test_bad_model_files(tmp_path, trained):
    with pytest.raises(InputError, match="not found"):
        LandmarkModel.load(tmp_path / "none.npz")
    bad = tmp_path / "bad.npz"
    bad.write_bytes(b"not a zip")
    with pytest.raises(InputError):
        LandmarkModel.load(bad)
    path = trained.save(tmp_path / "m.npz")
    with np.load(path) as a:
        arrays = {k: a[k] for k in a.files}
    header = json.loads(bytes(arrays["header"]).decode())
    header["version"] = 99
    arrays["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    np.savez(tmp_path / "v99.npz", **arrays)
    with pytest.raises(SchemaError, match="version 99"):
        LandmarkModel.load(tmp_path / "v99.npz")
    with pytest.raises(InputError, match="not trained"):
        LandmarkModel().predict_features(None)


def test_a_truncated_model_file_is_one_input_error(tmp_path):
    from bodycorr.model_assets import default_model_path

    data = default_model_path().read_bytes()
    cut = tmp_path / "cut.lmnet.npz"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(InputError, match="not a bodycorr landmark model file"):
        LandmarkModel.load(cut)


def test_a_model_saved_under_any_name_is_that_file(tmp_path):
    from bodycorr.model_assets import default_model

    model = default_model()
    path = model.save(tmp_path / "my_model.bin")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["my_model.bin"]
    back = LandmarkModel.load(path)
    assert np.array_equal(back.mean_, model.mean_) and np.array_equal(back.ref_cloud_, model.ref_cloud_)
    assert all(np.array_equal(a.cov, b.cov) for a, b in zip(back.edge_, model.edge_))
