"""Issue 14, "safe by default": the data-loss cases, the viewer's confinement to its folder, the
human check on every real body, Dask's TLS settings, and errors the fuzz corpus cannot make
(permissions as root, a strict stdout)."""
from __future__ import annotations

import io
import json
import os
import re
import sys
from pathlib import Path

import pytest

from bodycorr.cli import main
from data_schema.errors import NotHumanError

from test_fuzz_cli import DEMO_LANDMARKS, DEMO_SCAN, fake_result, non_human_meshes, run_cli


def one_line_exit_2(argv) -> str:
    code, _, err = run_cli(argv)
    lines = [x for x in err.splitlines() if x.strip()]
    assert code == 2 and len(lines) == 1 and "Traceback" not in err, err
    return err


# --------------------------------------------------------------------------------------------------
# Data loss

def _user_folder(root: Path) -> Path:
    d = root / "mydocs"
    (d / "sub").mkdir(parents=True)
    (d / "important.txt").write_text("mine")
    (d / "sub" / "thesis.tex").write_text("mine too")
    return d


def _untouched(d: Path) -> bool:
    return (d / "important.txt").read_text() == "mine" and (d / "sub" / "thesis.tex").read_text() == "mine too" \
        and sorted(p.name for p in d.rglob("*")) == ["important.txt", "sub", "thesis.tex"]


@pytest.mark.parametrize("overwrite", [False, True])
def test_correspond_and_fit_never_replace_a_users_folder(tmp_path, overwrite):
    mydocs = _user_folder(tmp_path)
    flag = ["--overwrite"] if overwrite else []
    err = one_line_exit_2(["correspond", DEMO_SCAN, "--out", mydocs, *flag])
    assert "bodycorr did not write" in err
    one_line_exit_2(["fit", DEMO_SCAN, "--landmarks", DEMO_LANDMARKS, "--out", mydocs, *flag])
    assert _untouched(mydocs) and sorted(p.name for p in tmp_path.iterdir()) == ["mydocs"]


def test_batch_never_deletes_a_users_folders(tmp_path):
    inputs = tmp_path / "in"
    inputs.mkdir()
    (inputs / "notes.ply").write_bytes(DEMO_SCAN.read_bytes())
    out = tmp_path / "out"
    (out / "notes").mkdir(parents=True)
    (out / "notes" / "important.txt").write_text("mine")
    (out / "photos.tmp-keep").mkdir()
    (out / "photos.tmp-keep" / "me.jpg").write_bytes(b"jpeg")
    one_line_exit_2(["batch", inputs, "--out", out, "-q"])
    # even when OUT is a batch folder (it has a manifest), OUT/notes/ is not bodycorr's to replace
    (out / "manifest.json").write_text(json.dumps({"format": "bodycorr-batch-manifest", "version": 1, "scans": []}))
    for extra in ([], ["--resume"], ["--overwrite"]):
        err = one_line_exit_2(["batch", inputs, "--out", out, "-q", *extra])
        assert "notes" in err
    assert (out / "notes" / "important.txt").read_text() == "mine"
    assert (out / "photos.tmp-keep" / "me.jpg").read_bytes() == b"jpeg"


def test_landmarks_out_problems_are_found_before_the_prediction(tmp_path, monkeypatch):
    import lmnet

    def no_prediction(*a, **k):  # the prediction must not even start
        raise AssertionError("predicted before checking --out")

    monkeypatch.setattr(lmnet.LandmarkModel, "predict", no_prediction)
    a_file = tmp_path / "f.txt"
    a_file.write_text("x")
    assert "is a folder" in one_line_exit_2(["landmarks", DEMO_SCAN, "--out", tmp_path])
    assert "which is a file" in one_line_exit_2(["landmarks", DEMO_SCAN, "--out", a_file / "lm.json"])
    assert a_file.read_text() == "x"


# --------------------------------------------------------------------------------------------------
# Errors the corpus cannot produce (the tests run as root, for whom chmod changes nothing)

def test_permission_errors_are_one_line(tmp_path, monkeypatch):
    secret = tmp_path / "locked"
    secret.mkdir()
    scan = secret / "scan.ply"
    scan.write_bytes(DEMO_SCAN.read_bytes())
    lm = secret / "lm.json"
    lm.write_text(DEMO_LANDMARKS.read_text())
    real_stat = os.stat

    def stat(path, *a, **k):  # what a folder without search permission gives a normal user
        if str(path).startswith(str(secret) + os.sep):
            raise PermissionError(13, "Permission denied", str(path))
        return real_stat(path, *a, **k)

    monkeypatch.setattr(os, "stat", stat)
    assert "Permission denied" in one_line_exit_2(["landmarks", scan, "--out", tmp_path / "lm.json"])
    assert "Permission denied" in one_line_exit_2(["fit", DEMO_SCAN, "--landmarks", lm, "--out", tmp_path / "f"])


def test_a_non_utf8_name_on_a_strict_stdout(tmp_path, monkeypatch):
    result = fake_result(tmp_path)
    name = Path(os.fsdecode(bytes(tmp_path) + b"/caf\xe9.html"))
    raw = io.BytesIO()
    strict = io.TextIOWrapper(raw, encoding="utf-8", errors="strict")
    monkeypatch.setattr(sys, "stdout", strict)
    assert main(["view", str(result), "--out", str(name)]) == 0
    strict.flush()
    assert b"caf\\udce9.html" in raw.getvalue() and Path(name).is_file()


# --------------------------------------------------------------------------------------------------
# The viewer reads only what is inside the folder it was given

def test_viewer_does_not_follow_paths_out_of_the_result(tmp_path):
    from bodycorr.viewer import read_batch, read_result

    result = fake_result(tmp_path)  # its report names the demo scan by absolute path, outside the folder
    r = read_result(result)
    assert r.scan is None and any("outside the result folder" in w for w in r.warnings)
    assert read_result(result, scan=DEMO_SCAN).scan is not None  # named on the command line: read
    assert "shape" in r.stages
    (result / "fitted.ply").unlink()
    (result / "fitted.ply").symlink_to(DEMO_SCAN)  # a link out of the folder is not the folder's file
    assert "shape" not in read_result(result, scan=DEMO_SCAN).stages
    batch = tmp_path / "batch"
    batch.mkdir()
    (batch / "manifest.json").write_text(json.dumps({"scans": [
        {"id": "a", "status": "done", "out": str(result)}, {"id": "b", "status": "done", "out": "../result"},
        {"id": "c", "status": "done", "shape_distance": 0.25, "units": "cm"}]}))
    entries = {e.id: e for e in read_batch(batch).entries}
    assert entries["a"].out is None and entries["b"].out is None
    assert entries["c"].shape_distance == pytest.approx(0.0025)  # scan units, not meters


def _strings(o) -> list[str]:
    if isinstance(o, str):
        return [o]
    if isinstance(o, dict):
        o = list(o.values())
    return [x for v in o for x in _strings(v)] if isinstance(o, list) else []


def test_view_survives_nan_and_script_text(tmp_path):
    from bodycorr.viewer.page import view_batch

    result = fake_result(tmp_path / "batch")
    report = json.loads((result / "report.json").read_text())
    report["note"] = "</script><script>alert(1)</script> and <\\/script>"
    (result / "report.json").write_text(json.dumps(report))
    (tmp_path / "batch" / "manifest.json").write_text(
        '{"scans": [{"id": "result", "status": "done", "out": "result", "confidence": NaN, '
        '"shape_distance_m": Infinity}]}')
    assert main(["view", str(tmp_path / "batch"), "--scan", str(DEMO_SCAN), "--out", str(tmp_path / "x.html"),
                 "-q"]) == 2  # --scan applies to one result folder
    out = view_batch(tmp_path / "batch", tmp_path / "all.html", single_file=True, quiet=True)
    text = out.read_text()
    assert "</script><script>alert" not in text  # the report's text cannot close the page's scripts
    blob = text.split('<script type="application/json" id="scan-result">', 1)[1].split("</script>", 1)[0]
    inner = json.loads(blob)  # the embedded page, exactly as the per-scan page would be
    scene = json.loads(re.search(r'<script type="application/json" id="bodycorr-data">(.*?)</script>', inner,
                                 flags=re.S).group(1))
    assert report["note"] in _strings(scene)  # the hostile text arrives intact, as text
    assert main(["view", str(tmp_path / "batch"), "--out", str(tmp_path / "nan.html"), "-q"]) == 0


# --------------------------------------------------------------------------------------------------
# The human check

def test_every_non_human_shape_is_refused_by_every_command(tmp_path):
    from bodycorr.human import check_human
    from data_schema.scan import scan_from_arrays

    for name, mesh in non_human_meshes().items():
        with pytest.raises(NotHumanError):
            check_human(scan_from_arrays(mesh.vertices, mesh.faces, units="m", path=name))
        p = tmp_path / f"{name}.ply"
        mesh.export(p)
        for argv in (["landmarks", p, "--out", tmp_path / "lm.json"], ["correspond", p, "--out", tmp_path / "c"],
                     ["fit", p, "--landmarks", DEMO_LANDMARKS, "--out", tmp_path / "f"]):
            one_line_exit_2(argv)


def test_every_real_body_of_the_shared_data_is_human(shared_data):
    from bodycorr.human import check_human
    from data_schema.scan import load_scan

    paths = [p for sub in ("faust_dev/registrations", "faust_dev/remeshed_10k", "scape", "tosca")
             for p in sorted((shared_data / sub).glob("*.ply"))]
    assert len(paths) >= 189
    measures = [check_human(load_scan(p)) for p in paths]  # raises for a refused body
    assert min(m.extremities for m in measures) >= 2 and max(m.solidity for m in measures) < 0.5


def test_the_demo_and_synthetic_bodies_are_human(tmp_path):
    from bodycorr.human import check_human
    from bodycorr.synth import synthesize
    from data_schema.scan import load_scan

    check_human(load_scan(DEMO_SCAN))
    # a few here (50 are measured in benchmarks/bench_human_check.py): degraded, remeshed, posed bodies
    synthesize(4, tmp_path / "db", seed=11, variation="both", workers=1, progress=False)
    meshes = sorted((tmp_path / "db" / "meshes").glob("*.ply"))
    assert len(meshes) == 4
    for p in meshes:
        check_human(load_scan(p))


# --------------------------------------------------------------------------------------------------
# Dask security

def test_scheduler_takes_dask_tls_settings(tmp_path):
    from bodycorr.cli import build_parser
    from bodycorr.commands.batch import dask_security

    ca, cert, key = (tmp_path / n for n in ("ca.pem", "cert.pem", "key.pem"))
    for p in (ca, cert, key):
        p.write_text("-----BEGIN CERTIFICATE-----\n")
    args = build_parser().parse_args(["batch", "x.ply", "--out", "o", "--scheduler", "tls://host:8786",
                                      "--tls-ca-file", str(ca), "--tls-cert", str(cert), "--tls-key", str(key)])
    sec = dask_security(args)
    assert sec.require_encryption and sec.tls_ca_file == str(ca) and sec.tls_client_cert == str(cert)
    assert sec.tls_client_key == str(key)
    plain = build_parser().parse_args(["batch", "x.ply", "--out", "o", "--scheduler", "tcp://host:8786"])
    assert dask_security(plain) is None
