"""The body model format (``data_schema.body_model``): round trip, linear maths, refused files."""
from __future__ import annotations

import json
import os

import numpy as np
import pytest

from data_schema.body_model import BodyModel, is_body_model_file, load_body_model, save_body_model
from data_schema.errors import InputError, SchemaError


def _model(k=3, n=40, seed=0, **kw):
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.normal(size=(3 * n, k)))
    faces = np.array([[i, i + 1, i + 2] for i in range(n - 2)])
    var = np.array([4.0, 1.0, 0.25][:k])
    return BodyModel(mean=rng.normal(size=(n, 3)), components=q.T.reshape(k, n, 3), explained_variance=var,
                     faces=faces, total_variance=float(var.sum() / 0.9), template="hand-made",
                     training_coefficients=rng.normal(size=(6, k)),
                     meta={"posture": "rest", "alignment": {"method": "generalised-procrustes", "scale": False,
                                                            "reflection": False},
                           "n_training": 6, "training": [{"id": f"b{i}", "result": f"/r/b{i}", "flagged": False}
                                                         for i in range(6)],
                           "left_out": [{"id": "b9", "result": "/r/b9", "reason": "flagged: large distance"}]}, **kw)


def test_round_trip_keeps_every_array_and_the_header(tmp_path):
    m = _model()
    path = save_body_model(m, tmp_path / "m.npz")
    assert is_body_model_file(path) and not is_body_model_file(tmp_path / "absent.npz")
    assert oct(os.stat(path).st_mode & 0o777) == oct(0o666 & ~_umask())
    back = load_body_model(path)
    for name in ("mean", "components", "explained_variance", "faces", "training_coefficients"):
        assert np.array_equal(getattr(back, name), getattr(m, name)), name
    assert back.template == "hand-made" and back.total_variance == m.total_variance
    assert back.meta["left_out"][0]["reason"] == "flagged: large distance"
    assert back.meta["training"][5]["id"] == "b5" and back.meta["path"] == str(path)
    assert np.allclose(back.explained_variance_ratio.sum(), 0.9)


def _umask():
    u = os.umask(0)
    os.umask(u)
    return u


def test_body_and_coefficients_invert_each_other():
    m = _model()
    beta = np.array([1.5, -2.0, 0.5])
    v = m.body(beta)
    assert np.allclose(m.coefficients(v), beta)
    assert np.allclose(m.coefficients(v, 2), beta[:2])
    # one standard deviation of mode 1 moves the body by sqrt(4) = 2 (flattened norm)
    assert np.isclose(np.linalg.norm(m.body([1.0]) - m.mean), 2.0)
    bodies, b = m.sample(500, np.random.default_rng(1))
    assert bodies.shape == (500, 40, 3) and np.allclose(m.coefficients(bodies), b)
    assert abs(b.std(axis=0) - 1).max() < 0.1
    with pytest.raises(ValueError):
        m.body(np.zeros(4))


def _rewrite(path, header=None, drop=None):
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files if k != drop}
    if header is not None:
        arrays["header"] = np.array(json.dumps(header))
    with open(path, "wb") as fh:
        np.savez_compressed(fh, **arrays)


@pytest.mark.parametrize("change, words", [
    ({"format": "bodycorr-shape-space"}, "wrong format"),
    ({"version": 2}, "version 2 is not supported"),
    ({"n_components": 5}, "does not match"),
    ({"posture": "sideways"}, "posture"),
    ({"explained_variance": [-1.0, 1.0, 1.0]}, "explained_variance"),
])
def test_a_changed_header_is_refused_in_one_line(tmp_path, change, words):
    path = save_body_model(_model(), tmp_path / "m.npz")
    with np.load(path) as z:
        header = json.loads(str(z["header"]))
    _rewrite(path, {**header, **change})
    with pytest.raises(SchemaError) as e:
        load_body_model(path)
    assert words in str(e.value) and "\n" not in str(e.value)


def test_missing_truncated_and_foreign_files_are_input_errors(tmp_path):
    with pytest.raises(InputError, match="not found"):
        load_body_model(tmp_path / "none.npz")
    path = save_body_model(_model(), tmp_path / "m.npz")
    _rewrite(path, drop="components")
    with pytest.raises(SchemaError, match="not a bodycorr body model"):
        load_body_model(path)
    cut = tmp_path / "cut.npz"
    cut.write_bytes(save_body_model(_model(), tmp_path / "m2.npz").read_bytes()[:500])
    with pytest.raises(SchemaError):
        load_body_model(cut)
    (tmp_path / "text.npz").write_text("hello")
    with pytest.raises(SchemaError):
        load_body_model(tmp_path / "text.npz")


def test_inconsistent_arrays_are_refused():
    m = _model()
    with pytest.raises(SchemaError):
        BodyModel(mean=m.mean, components=m.components[:, :10], explained_variance=m.explained_variance, faces=m.faces)
    with pytest.raises(SchemaError):
        BodyModel(mean=m.mean, components=m.components, explained_variance=-m.explained_variance, faces=m.faces)
    with pytest.raises(SchemaError):
        BodyModel(mean=m.mean, components=m.components, explained_variance=m.explained_variance, faces=m.faces + 100)
