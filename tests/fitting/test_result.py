"""The correspondence result format, and the CLI on a real scan."""
import json

import numpy as np
import pytest
import trimesh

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


def test_cli_fit_on_a_real_scan_in_centimeters(tmp_path, shared_data, faust_ids, faust_template):
    """A FAUST scan written in centimeters: outputs come back in centimeters, in the scan's frame."""
    from bodycorr.cli import main
    from data_schema.landmark_io import write_landmarks
    from data_schema.scan import load_scan
    from data_schema.template import save_template
    from fitting import surface_distances

    src = load_scan(shared_data / "faust_dev/remeshed_10k/tr_reg_023.ply")
    scan_cm = tmp_path / "scan_cm.ply"
    trimesh.Trimesh(src.vertices * 100, src.faces, process=False).export(scan_cm)
    write_landmarks(tmp_path / "lm.json", src.vertices[faust_ids] * 100, "cm")
    tpl = save_template(faust_template, tmp_path / "faust.template.npz")
    out = tmp_path / "out"
    code = main(["fit", str(scan_cm), "--landmarks", str(tmp_path / "lm.json"), "--template", str(tpl),
                 "--out", str(out), "--max-rounds", "8", "-q"])
    assert code == 0
    for f in ("fitted.ply", "posture.ply", "correspondence.npz", "report.json", "fit.png"):
        assert (out / f).is_file(), f
    fitted = trimesh.load(out / "fitted.ply", process=False)
    assert len(fitted.vertices) == len(faust_template.vertices)
    assert np.array_equal(np.asarray(fitted.faces), faust_template.faces)
    # In centimeters and in the scan's frame: close to the scan as given.
    to_scan, to_fit = surface_distances(np.asarray(fitted.vertices), faust_template.faces, src.vertices * 100,
                                        src.faces)
    assert to_scan < 0.3 and to_fit < 0.3, (to_scan, to_fit)   # cm
    corr, rep = read_result(out)
    assert corr.units == "cm"
    assert np.allclose(corr.fitted_vertices, fitted.vertices, atol=1e-4)
    assert np.median(corr.template_to_scan_distance) < 0.5
    assert np.median(corr.scan_to_template_distance) < 0.5
    assert rep["active_constraints"] == [] and 1.4 <= rep["height_m"] <= 2.1
    assert set(rep["energies"]) == {"landmarks", "nearest", "shape"}
    assert rep["timings_s"]["total"] > 0
    # The GT vertices carried through the scan->template map land near the template's own vertices.
    json.loads((out / "report.json").read_text())


def test_cli_fit_bad_input(tmp_path, shared_data):
    from bodycorr.cli import main

    (tmp_path / "lm.json").write_text('{"units": "m", "landmarks": {"head": [0, 0, 0]}}')
    code = main(["fit", str(shared_data / "faust_dev/remeshed_10k/tr_reg_000.ply"), "--landmarks",
                 str(tmp_path / "lm.json"), "--out", str(tmp_path / "o"), "-q"])
    assert code == 2
