"""Robustness: every kind of bad or unusual scan gets a clear error or a flagged result, never a
traceback or a hang, through ``bodycorr correspond`` and ``bodycorr batch``.

Cases (generated from real FAUST bodies in a scratch folder): truncated and corrupt PLY/OBJ/OFF, NaN
and infinite coordinates, a zero-area mesh, a face-less OBJ cut mid-line, a sphere and a box (not human: they must be
refused or flagged, not "fitted"), two bodies in one file, a body in millimetres, one lying on its
side, and a 640k-vertex body (a real body subdivided), which must finish within the timeout.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import trimesh

from bodycorr import batch
from bodycorr.cli import main as cli_main
from data_schema import load_scan

REPO = Path(__file__).resolve().parents[2]


def _faust(shared_data, k=0, remeshed=False):
    folder = "remeshed_10k" if remeshed else "registrations"
    return trimesh.load(shared_data / "faust_dev" / folder / f"tr_reg_{k:03d}.ply", process=False)


def _obj_text(m: trimesh.Trimesh) -> str:
    return m.export(file_type="obj")


def _off_text(m: trimesh.Trimesh) -> str:
    return m.export(file_type="off")


def make_bad_files(shared_data, folder: Path) -> dict[str, tuple[Path, str]]:
    """Inputs that can never give a result: {case: (path, expected error class name)}."""
    folder.mkdir(parents=True, exist_ok=True)
    body = _faust(shared_data, 0)
    ply = (shared_data / "faust_dev" / "registrations" / "tr_reg_000.ply").read_bytes()
    obj, off = _obj_text(body), _off_text(body)
    cases: dict[str, tuple[bytes, str, str]] = {}
    cases["truncated_ply"] = (ply[: int(len(ply) * 0.6)], ".ply", "CorruptFileError")
    first_f = obj.index("\nf ")
    cut = obj[: first_f // 2]
    cut = cut if not cut.endswith("\n") else cut[:-3]  # ends mid-line, as a file cut short does
    cases["truncated_obj"] = (cut.encode(), ".obj", "CorruptFileError")  # cut in the vertices
    cases["truncated_off"] = (off[: int(len(off) * 0.4)].encode(), ".off", "CorruptFileError")
    header_end = ply.index(b"end_header\n") + len(b"end_header\n")
    rng = np.random.default_rng(7)
    noise = bytes(rng.integers(0, 256, len(ply) - header_end, dtype=np.uint8))
    cases["corrupt_ply"] = (ply[:header_end] + noise, ".ply", "CorruptFileError")  # garbage after a valid header
    cases["corrupt_obj"] = (bytes(rng.integers(0, 256, 20000, dtype=np.uint8)), ".obj", "InputError")
    cases["corrupt_off"] = (b"OFF\n6890 13776 0\n1.0 2.0 x3\n" + off.encode()[40:2000], ".off", "CorruptFileError")
    v = body.vertices.copy()
    v[123] = np.nan
    cases["nan_coords"] = (trimesh.Trimesh(v, body.faces, process=False).export(file_type="ply"), ".ply",
                        "NonFiniteError")
    v = body.vertices.copy()
    v[4000, 2] = np.inf
    cases["inf_coords"] = (trimesh.Trimesh(v, body.faces, process=False).export(file_type="ply"), ".ply",
                        "NonFiniteError")
    flat = body.vertices.copy()
    flat[:, 1] = 2 * flat[:, 0]  # every vertex on the plane y = 2x ...
    flat[:, 2] = 3 * flat[:, 0]  # ... and on a line: every triangle has zero area
    cases["zero_area"] = (trimesh.Trimesh(flat, body.faces, process=False).export(file_type="ply"), ".ply",
                          "EmptyMeshError")
    out = {}
    for name, (raw, suffix, expected) in cases.items():
        p = folder / f"{name}{suffix}"
        p.write_bytes(raw if isinstance(raw, bytes) else raw.encode())
        out[name] = (p, expected)
    return out


def make_odd_bodies(shared_data, folder: Path, big: bool = True) -> dict[str, Path]:
    """Inputs that load, but are not one standing human in meters."""
    folder.mkdir(parents=True, exist_ok=True)
    body = _faust(shared_data, 0)
    other = _faust(shared_data, 12)
    out = {}
    sphere = trimesh.creation.icosphere(subdivisions=5, radius=0.85)
    sphere.export(out.setdefault("sphere", folder / "sphere.ply"))
    box = trimesh.creation.box(extents=(0.5, 1.75, 0.3))
    box = trimesh.remesh.subdivide_to_size(box.vertices, box.faces, max_edge=0.03)
    trimesh.Trimesh(*box, process=False).export(out.setdefault("box", folder / "box.ply"))
    shifted = other.copy()
    shifted.apply_translation([1.2, 0, 0])
    trimesh.util.concatenate([body, shifted]).export(out.setdefault("two_bodies", folder / "two_bodies.ply"))
    mm = body.copy()
    mm.apply_scale(1000.0)
    mm.export(out.setdefault("millimetres", folder / "millimetres.ply"))
    lying = body.copy()
    lying.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 0, 1]))
    lying.export(out.setdefault("lying", folder / "lying.ply"))
    if big:
        v, f = _faust(shared_data, 3, remeshed=True).vertices, _faust(shared_data, 3, remeshed=True).faces
        for _ in range(3):
            v, f = trimesh.remesh.subdivide(v, f)
        trimesh.Trimesh(v, f, process=False).export(out.setdefault("huge", folder / "huge_640k.ply"))
    return out


@pytest.fixture(scope="module")
def bad_files(shared_data, tmp_path_factory):
    return make_bad_files(shared_data, tmp_path_factory.mktemp("bad"))


def test_every_bad_file_is_one_clear_error_from_correspond(bad_files, tmp_path, capsys):
    """``bodycorr correspond`` on each: exit code 2, one line naming the file, no traceback."""
    for name, (path, expected) in bad_files.items():
        with pytest.raises(Exception) as info:
            load_scan(path)
        assert expected == "InputError" or type(info.value).__name__ == expected, (name, info.value)
        code = cli_main(["correspond", str(path), "--out", str(tmp_path / name), "-q"])
        err = capsys.readouterr().err.strip()
        assert code == 2, (name, err)
        assert len(err.splitlines()) == 1 and path.name in err and "Traceback" not in err, err
        assert not (tmp_path / name / "report.json").exists()


#: Settings that keep the real pipeline quick in tests (2 of the 8 options, 4 shape rounds).
PIPELINE_FAST = ["--max-options", "2", "--option", "min_shape_fits=1", "--option", 'shape={"max_rounds": 4}']
#: Seconds any one scan may take in the suite (the 640k-vertex one is the slowest).
TIMEOUT_S = 600


def pipeline_model_args(tmp_path_factory) -> list[str]:
    """The pipeline runs with the shipped default landmark model (which must be present)."""
    from bodycorr.model_assets import default_model_path

    assert default_model_path().is_file(), "bodycorr ships a default landmark model"
    return []


@pytest.fixture(scope="module")
def suite(shared_data, bad_files, tmp_path_factory):
    """Every case in one ``bodycorr batch`` run (a subprocess, so a hang would be caught by its timeout)."""
    d = tmp_path_factory.mktemp("robustness")
    odd = make_odd_bodies(shared_data, d / "odd")
    out = d / "out"
    inputs = [str(p) for p, _ in bad_files.values()] + [str(p) for p in odd.values()]
    cmd = [sys.executable, "-m", "bodycorr", "batch", *inputs, "--out", str(out), "--workers", "2",
           "--timeout", str(TIMEOUT_S), "-q", *PIPELINE_FAST, *pipeline_model_args(tmp_path_factory)]
    env = dict(os.environ, OMP_NUM_THREADS="1")
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=3 * TIMEOUT_S)
    doc = batch.read_manifest(out)
    return proc, out, {e["id"]: e for e in doc["scans"]}, odd


@pytest.mark.slow
def test_suite_runs_without_a_traceback(suite, bad_files):
    proc, out, by, odd = suite
    assert proc.returncode == 1, proc.stderr  # some scans failed, as they must
    assert "Traceback" not in proc.stderr, proc.stderr
    assert len(by) == len(bad_files) + len(odd)
    assert not list(out.glob("*.tmp-*"))
    for e in by.values():
        # Never an unexpected exception: a clear error (an InputError or a timeout) or a result.
        if e["status"] == "failed":
            assert e["error_type"].endswith("Error") and e["error_type"] not in (
                "ValueError", "TypeError", "IndexError", "KeyError", "RuntimeError", "AttributeError",
                "LinAlgError", "MemoryError", "ZeroDivisionError", "AssertionError"), e
            assert "Traceback" not in (out / e["id"] / "error.log").read_text(), e
        else:
            assert e["status"] == "done" and batch.validate_result(out / e["id"]) is None


@pytest.mark.slow
def test_suite_bad_files_fail_with_their_reason(suite, bad_files):
    _, out, by, _ = suite
    for name, (path, expected) in bad_files.items():
        e = by[name]
        assert e["status"] == "failed", e
        assert expected == "InputError" or e["error_type"] == expected, e
        assert e["reason"].startswith(str(path)), e  # the InputError message, verbatim, names the file


@pytest.mark.slow
@pytest.mark.parametrize("case", ["sphere", "box"])
def test_suite_non_human_shapes_are_refused_or_flagged(suite, case):
    """A sphere and a box are not people: refused (NotHumanError) or flagged, never a plain result."""
    _, out, by, _ = suite
    e = by[case]
    if e["status"] == "failed":
        assert e["error_type"] == "NotHumanError", e
    else:
        assert e["flagged"] is True and e["flags"], e
        assert e["confidence"] <= 0.5


@pytest.mark.slow
def test_suite_two_bodies_in_one_file(suite):
    """Two people in one file: refused, or flagged (one of them fitted and the other dropped)."""
    _, out, by, _ = suite
    e = by["two_bodies"]
    if e["status"] == "failed":
        assert "body" in e["reason"] or "component" in e["reason"], e
    else:
        assert e["flagged"] is True, e
        report = json.loads((out / "two_bodies" / "report.json").read_text())
        assert any("more than one body" in r for r in report["scan_repairs"])


@pytest.mark.slow
def test_suite_millimetres_and_lying_bodies_get_results(suite, shared_data):
    _, out, by, _ = suite
    ref = _faust(shared_data, 0)
    for case in ("millimetres", "lying"):
        e = by[case]
        assert e["status"] == "done", e
        report = json.loads((out / case / "report.json").read_text())
        assert report["shape_distance_mm"] < 25, report
    mm = json.loads((out / "millimetres" / "report.json").read_text())
    assert mm["scan_units"] == "mm"
    fitted = trimesh.load(out / "millimetres" / "fitted.ply", process=False)
    extent = np.ptp(fitted.vertices, axis=0).max()
    assert 0.8 * 1000 * np.ptp(ref.vertices, axis=0).max() < extent < 1.2 * 1000 * np.ptp(ref.vertices, axis=0).max()


@pytest.mark.slow
def test_suite_huge_scan_finishes(suite):
    """640k vertices: a result or a clear error within the timeout, no hang."""
    _, out, by, odd = suite
    e = by["huge_640k"]
    assert e["timings"]["total_s"] <= TIMEOUT_S + 30
    if e["status"] == "done":
        report = json.loads((out / "huge_640k" / "report.json").read_text())
        assert report["scan_vertices"] > 500_000
    else:
        assert e["error_type"] in ("Timeout",) or e["error_type"].endswith("Error"), e
