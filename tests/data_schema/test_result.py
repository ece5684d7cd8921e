"""The correspondence result format (data_schema.result): round trip and refusal of invalid results."""

import numpy as np
import pytest

from data_schema.errors import InputError, SchemaError
from data_schema.result import Correspondence, read_result, write_result


def _corr(rng, n=30, m=40, k=25):
    faces = rng.integers(0, n, (m, 3))
    bary = rng.uniform(0.01, 1, (k, 3))
    bary /= bary.sum(1, keepdims=True)
    return Correspondence(
        fitted_vertices=rng.normal(size=(n, 3)), template_faces=faces,
        template_to_scan_point=rng.normal(size=(n, 3)), template_to_scan_face=rng.integers(0, 99, n),
        template_to_scan_distance=rng.uniform(0, 1, n), scan_to_template_face=rng.integers(0, m, k),
        scan_to_template_bary=bary, scan_to_template_distance=rng.uniform(0, 1, k),
        scan_source_ids=np.arange(k) + 3, units="cm", meta={"scan": "x.ply"})


def test_round_trip(tmp_path):
    c = _corr(np.random.default_rng(0))
    write_result(tmp_path, c, {"energies": {"landmarks": [1.0]}, "height_m": np.float64(1.7)})
    d, rep = read_result(tmp_path)
    for name in ("fitted_vertices", "template_faces", "scan_to_template_bary", "scan_source_ids"):
        assert np.array_equal(getattr(c, name), getattr(d, name))
    assert d.units == "cm" and d.meta["scan"] == "x.ply"
    assert rep["height_m"] == 1.7 and rep["format"] == "bodycorr-fit-report"
    assert d.scan_points_on_template().shape == (25, 3)


def test_invalid_results_are_refused(tmp_path):
    rng = np.random.default_rng(1)
    c = _corr(rng)
    with pytest.raises(SchemaError):
        Correspondence(**{**{k: getattr(c, k) for k in c.__dataclass_fields__ if k not in ("units", "meta")},
                          "scan_to_template_face": np.full(25, 999)})
    write_result(tmp_path, c, {})
    z = dict(np.load(tmp_path / "correspondence.npz"))
    z["scan_to_template_bary"] = z["scan_to_template_bary"] * 2
    np.savez(tmp_path / "correspondence.npz", **z)
    with pytest.raises(SchemaError):
        read_result(tmp_path)
    (tmp_path / "correspondence.npz").write_bytes(b"garbage")
    with pytest.raises(SchemaError):
        read_result(tmp_path)
    with pytest.raises(InputError):
        read_result(tmp_path / "nothing_here")
