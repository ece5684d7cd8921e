"""bodycorr batch: inputs, isolation (errors, crashes, timeouts), atomic results, resume, Dask, CLI.

The engine's mechanics are tested with a quick stand-in job (``quick_job`` below: it really loads the
scan with ``data_schema.load_scan`` and writes real output files, and misbehaves on request by file
name). The tests marked ``pipeline`` run the real correspondence pipeline on a few FAUST bodies: a
batch killed with SIGKILL mid-run and resumed, and a batch on a Dask LocalCluster with 2 workers giving
the same results as the local workers.
"""
from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import trimesh

from bodycorr import batch
from bodycorr.assets import demo_scan_paths
from bodycorr.cli import main as cli_main
from data_schema import errors
from data_schema.result_folder import write_marker
from data_schema.schemas import validate

HERE = Path(__file__).resolve().parent
DEMO_SCAN = demo_scan_paths()[0]
REPO = HERE.parents[1]


# --------------------------------------------------------------------------------------------------
# A quick stand-in job (module level, so that spawned workers and Dask workers can import it)
# --------------------------------------------------------------------------------------------------

def quick_setup(marker=None):
    """Per-worker set-up: counts how often it runs (one line per set-up in ``marker``)."""
    if marker:
        with open(marker, "a") as fh:
            fh.write(f"{os.getpid()}\n")
    return {"token": os.getpid()}


def quick_job(scan_path, out_dir, *, token=None, units="auto", progress=False, **options):
    """Loads the scan for real and writes the outputs of correspond; misbehaves by file name."""
    from data_schema import load_scan

    stem = Path(scan_path).stem
    if "crash" in stem:
        os.kill(os.getpid(), signal.SIGSEGV)
    if "hang" in stem:
        while True:  # Python-level busy work, as the pipeline's numpy loops are
            time.sleep(0.05)
    if "boom" in stem:
        raise ZeroDivisionError("the stand-in job divided by zero")
    if "slow" in stem:
        time.sleep(float(options.get("slow_s", 2.0)))
    scan = load_scan(scan_path, units=units)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    mesh = trimesh.Trimesh(scan.to_file_units(scan.vertices), scan.faces, process=False)
    mesh.export(out / "fitted.ply")
    mesh.export(out / "posture.ply")
    np.savez(out / "correspondence.npz", scan_to_template=np.arange(scan.n_vertices))
    (out / "landmarks.json").write_text(json.dumps({"units": scan.units, "landmarks": {}}))
    report = {"format": "bodycorr-fit-report", "version": 1, "units": scan.units,
              "scan": str(scan_path), "status": "ok", "shape_distance_m": 0.001 * (scan.n_vertices % 7),
              "shape_distance_mm": float(scan.n_vertices % 7), "confidence": 0.9, "flagged": False, "flags": [],
              "timings": {"total": 0.01}, "worker_token": token}
    (out / "report.json").write_text(json.dumps(report))
    return report


def quick_spec(**kw):
    return batch.JobSpec(function=quick_job, setup=quick_setup, outputs=batch.DEFAULT_OUTPUTS, **kw)


# --------------------------------------------------------------------------------------------------
# Inputs
# --------------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def bodies(tmp_path_factory):
    """Four generated bodies: the bundled demo scan (a synthetic CC0 body) scaled and turned about the
    vertical, each its own file (no research data needed)."""
    d = tmp_path_factory.mktemp("bodies")
    demo = trimesh.load(DEMO_SCAN, process=False)
    out = []
    for k, (scale, degrees) in enumerate(((1.0, 0.0), (0.95, 30.0), (1.05, 90.0), (1.0, 180.0))):
        a = np.radians(degrees)
        turn = np.array([[np.cos(a), 0.0, np.sin(a)], [0.0, 1.0, 0.0], [-np.sin(a), 0.0, np.cos(a)]])
        p = d / f"body_{k}.ply"
        trimesh.Trimesh(scale * demo.vertices @ turn.T, demo.faces, process=False).export(p)
        out.append(p)
    return out


def write_corrupt(folder: Path) -> dict[str, Path]:
    """A truncated PLY, a garbage OBJ and an empty OFF."""
    folder.mkdir(parents=True, exist_ok=True)
    src = DEMO_SCAN.read_bytes()
    paths = {"truncated": folder / "truncated.ply", "garbage": folder / "garbage.obj", "empty": folder / "empty.off"}
    paths["truncated"].write_bytes(src[: len(src) // 3])
    paths["garbage"].write_bytes(bytes(np.random.default_rng(0).integers(0, 256, 4000, dtype=np.uint8)))
    paths["empty"].write_bytes(b"")
    return paths


def test_collect_inputs_files_folders_globs(tmp_path):
    (tmp_path / "a" / "deep").mkdir(parents=True)
    (tmp_path / "b").mkdir()
    for rel in ("a/x.ply", "a/deep/y.obj", "b/x.ply", "b/notes.txt", "b/z.OFF"):
        (tmp_path / rel).write_text("x")
    items = batch.collect_inputs([tmp_path / "a", str(tmp_path / "b" / "*.ply"), tmp_path / "b" / "z.OFF",
                                  tmp_path / "a" / "x.ply"])
    paths = [Path(i.path).relative_to(tmp_path).as_posix() for i in items]
    assert paths == ["a/deep/y.obj", "a/x.ply", "b/x.ply", "b/z.OFF"]  # each file once, folder recursive
    assert [i.id for i in items] == ["y", "a_x", "b_x", "z"]
    assert [i.path for i in batch.collect_inputs([tmp_path / "a"], recursive=False)] == [str(tmp_path / "a" / "x.ply")]
    # The output folder is never an input, and a bad path or empty pattern is a clear error.
    (tmp_path / "a" / "out").mkdir()
    (tmp_path / "a" / "out" / "fitted.ply").write_text("x")
    assert all("out" not in i.path for i in batch.collect_inputs([tmp_path / "a"], exclude=[tmp_path / "a" / "out"]))
    with pytest.raises(errors.MissingFileError, match="nothere.ply: file not found"):
        batch.collect_inputs([tmp_path / "nothere.ply"])
    with pytest.raises(errors.MissingFileError, match="pattern matches no file"):
        batch.collect_inputs([str(tmp_path / "*.stl")])
    (tmp_path / "c").mkdir()
    (tmp_path / "c" / "readme.txt").write_text("x")
    from data_schema.scan import SCAN_SUFFIXES

    listed = "/".join(s[1:].upper() for s in SCAN_SUFFIXES)
    with pytest.raises(errors.MissingFileError, match=f"c: folder holds no {listed} files"):
        batch.collect_inputs([tmp_path / "c"])


def test_make_ids_unique_and_safe():
    ids = batch.make_ids(["/s/p1/scan 01.ply", "/s/p2/scan 01.ply", "/s/p2/Scan 01.obj", "/t/p1/scan 01.ply"])
    assert len(set(i.lower() for i in ids)) == 4
    assert all(" " not in i for i in ids)
    assert ids[0].endswith("p1_scan_01") and ids[1].endswith("p2_scan_01")


# --------------------------------------------------------------------------------------------------
# Isolation, atomicity, manifest
# --------------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def mixed(bodies, tmp_path_factory):
    """Two good bodies, three corrupt files, and scans that crash, raise, and hang."""
    d = tmp_path_factory.mktemp("mixed")
    files = list(bodies[:2]) + list(write_corrupt(d).values())
    for name in ("crash", "boom", "hang"):
        p = d / f"{name}.ply"
        shutil.copy(bodies[0], p)
        files.append(p)
    return batch.collect_inputs(files)


@pytest.fixture(scope="module")
def mixed_run(mixed, tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "out"
    marker = out.parent / "setups.txt"
    spec = quick_spec(setup_options={"marker": str(marker)})
    t0 = time.perf_counter()
    summary = batch.run_batch(mixed, out, spec, workers=2, timeout=4, progress=False)
    return summary, out, marker, time.perf_counter() - t0


def test_failures_are_isolated_and_explained(mixed_run):
    summary, out, marker, seconds = mixed_run
    by = {e["id"]: e for e in summary.entries}
    assert summary.counts["done"] == 2 and summary.counts["failed"] == 6 and summary.exit_code == 1
    for good in ("body_0", "body_1"):
        assert by[good]["status"] == "done" and by[good]["confidence"] == 0.9
        assert batch.validate_result(out / good) is None
        assert by[good]["timings"]["total_s"] > 0
    # InputError messages verbatim (they name the file).
    assert by["truncated"]["error_type"] == "CorruptFileError" and "truncated.ply" in by["truncated"]["reason"]
    assert by["empty"]["error_type"] == "EmptyMeshError" and "empty.off: is empty (0 bytes)" in by["empty"]["reason"]
    assert by["garbage"]["error_type"].endswith("Error") and "garbage.obj" in by["garbage"]["reason"]
    # An unexpected exception: type and message, traceback in error.log.
    assert by["boom"]["reason"] == "ZeroDivisionError: the stand-in job divided by zero"
    log = (out / "boom" / "error.log").read_text()
    assert "Traceback" in log and "quick_job" in log
    # A segfault kills only its worker; a hang is stopped at the timeout.
    assert by["crash"]["error_type"] == "WorkerDied" and "SIGSEGV" in by["crash"]["reason"]
    assert by["hang"]["error_type"] == "Timeout" and "timed out after 4 s" in by["hang"]["reason"]
    for bad in ("truncated", "empty", "garbage", "boom", "crash", "hang"):
        assert batch.validate_result(out / bad) is not None  # a failure never looks like a result
        assert (out / bad / "error.log").read_text().strip()
        assert not (out / bad / "report.json").exists()
    assert not list(out.glob("*.tmp-*"))
    # The manifest on disk is the summary.
    doc = batch.read_manifest(out)
    assert doc["counts"] == summary.counts
    assert [e["id"] for e in doc["scans"]] == [e["id"] for e in summary.entries]
    assert all(e["status"] in ("done", "failed") for e in doc["scans"])
    assert doc["engine"]["backend"] == "local" and doc["engine"]["workers"] == 2
    validate(doc, "batch_manifest")  # the format docs/formats.md describes
    with pytest.raises(errors.SchemaError, match="format"):
        validate({**doc, "format": "bodycorr-batch"}, "batch_manifest")
    with pytest.raises(errors.SchemaError, match="scans/0/status"):
        validate({**doc, "scans": [{**doc["scans"][0], "status": "finished"}]}, "batch_manifest")


def test_setup_runs_once_per_worker(mixed_run):
    summary, out, marker, _ = mixed_run
    setups = marker.read_text().split()
    # 2 workers, plus one replacement for each worker killed (crash, hang); never once per scan.
    assert 2 <= len(setups) <= 4 < len(summary.entries) + 1
    tokens = {json.loads((out / i / "report.json").read_text())["worker_token"] for i in ("body_0", "body_1")}
    assert tokens <= {int(s) for s in setups}


def test_table_lists_every_scan(mixed_run):
    summary = mixed_run[0]
    text = batch.format_summary(summary)
    assert "2 done (0 flagged), 6 failed, 0 skipped of 8" in text
    assert "ZeroDivisionError" in text and "SIGSEGV" in text


def test_existing_batch_needs_resume_or_overwrite(mixed, mixed_run):
    out = mixed_run[1]
    with pytest.raises(errors.InputError, match="already holds a batch.*--resume"):
        batch.run_batch(mixed[:1], out, quick_spec(), workers=1, progress=False)


def test_resume_skips_valid_results_and_redoes_the_rest(mixed, mixed_run, tmp_path):
    src_out = mixed_run[1]
    out = tmp_path / "out"
    shutil.copytree(src_out, out)
    # A killed run: a half-written folder, and a result whose mesh was cut short.
    (out / "body_1.tmp-abcd" / "result").mkdir(parents=True)
    (out / "body_1.tmp-abcd" / "result" / "report.json").write_text("{}")
    write_marker(out / "body_1.tmp-abcd", "batch-work")  # what run_scan's container carries
    # ... and a user's folder that merely looks like one: never taken for unfinished work (issue 14)
    (out / "photos.tmp-keep").mkdir()
    (out / "photos.tmp-keep" / "me.jpg").write_bytes(b"jpeg")
    fitted = out / "body_0" / "fitted.ply"
    fitted.write_bytes(fitted.read_bytes()[:500])
    keep = [i for i in mixed if i.id in ("body_0", "body_1", "truncated", "boom")]
    summary = batch.run_batch(keep, out, quick_spec(), workers=1, resume=True, progress=False)
    by = {e["id"]: e for e in summary.entries}
    assert by["body_1"]["status"] == "skipped" and by["body_1"]["confidence"] == 0.9
    assert by["body_0"]["status"] == "done"  # redone: its fitted.ply did not load
    assert batch.validate_result(out / "body_0") is None
    assert by["truncated"]["status"] == "failed" and by["boom"]["status"] == "failed"
    assert [p.name for p in out.glob("*.tmp-*")] == ["photos.tmp-keep"]
    assert (out / "photos.tmp-keep" / "me.jpg").read_bytes() == b"jpeg"
    doc = batch.read_manifest(out)
    assert [e["id"] for e in doc["scans"]] == [i.id for i in keep]
    assert {e["id"] for e in doc["other_scans"]} == {"garbage", "empty", "crash", "hang"}
    validate(doc, "batch_manifest")


def test_resume_redoes_a_changed_input(bodies, tmp_path):
    src = tmp_path / "in" / "body.ply"
    src.parent.mkdir()
    shutil.copy(bodies[2], src)
    out = tmp_path / "out"
    first = batch.run_batch(batch.collect_inputs([src]), out, quick_spec(), workers=1, progress=False)
    assert first.counts["done"] == 1
    again = batch.run_batch(batch.collect_inputs([src]), out, quick_spec(), workers=1, resume=True, progress=False)
    assert again.counts["skipped"] == 1
    time.sleep(0.01)
    shutil.copy(bodies[3], src)
    third = batch.run_batch(batch.collect_inputs([src]), out, quick_spec(), workers=1, resume=True, progress=False)
    assert third.counts["done"] == 1 and third.exit_code == 0


def test_memory_cap_and_defaults():
    assert batch.cap_workers(4, None) == 4
    assert batch.cap_workers(8, 1e6) == 1  # a petabyte per worker: one worker
    assert 1 <= batch.default_workers() <= 2


# --------------------------------------------------------------------------------------------------
# Command line
# --------------------------------------------------------------------------------------------------

def test_cli_exit_codes_and_summary(bodies, tmp_path, capsys):
    job = ["--job", f"{__name__}:quick_job"]
    out = tmp_path / "ok"
    assert cli_main(["batch", str(bodies[0]), str(bodies[1]), "--out", str(out), "-q", *job]) == 0
    assert batch.read_manifest(out)["counts"]["done"] == 2
    bad = write_corrupt(tmp_path / "bad")
    out2 = tmp_path / "some_failed"
    assert cli_main(["batch", str(bodies[0]), str(tmp_path / "bad"), "--out", str(out2), "--workers", "1", *job]) == 1
    text = capsys.readouterr().out
    assert "1 done (0 flagged), 3 failed" in text and "truncated.ply" in text
    # Bad arguments: exit code 2, one line, no traceback.
    assert cli_main(["batch", str(tmp_path / "missing.ply"), "--out", str(tmp_path / "x"), *job]) == 2
    assert cli_main(["batch", str(bodies[0]), "--out", str(out), *job]) == 2  # holds a batch: --resume?
    err = capsys.readouterr().err
    assert "missing.ply: file not found" in err and "--resume" in err and "Traceback" not in err
    assert cli_main(["batch", str(bodies[0]), "--out", str(out), "--resume", "-q", *job]) == 0
    with pytest.raises(SystemExit) as e:
        cli_main(["batch", str(bodies[0]), "--out", str(out), "--workers", "2", "--dask-local", "2"])
    assert e.value.code == 2
    assert bad  # the corrupt files were written


# --------------------------------------------------------------------------------------------------
# Dask
# --------------------------------------------------------------------------------------------------

def test_dask_local_cluster_matches_local_workers(mixed, mixed_run, tmp_path):
    pytest.importorskip("distributed")
    local = {e["id"]: e for e in mixed_run[0].entries}
    out = tmp_path / "dask"
    items = [i for i in mixed if i.id in ("body_0", "body_1", "truncated", "boom", "hang")]
    summary = batch.run_batch(items, out, quick_spec(), dask_local=2, timeout=4, progress=False)
    assert summary.engine["backend"] == "dask" and summary.engine["dask_workers"] == 2
    for e in summary.entries:
        assert e["status"] == local[e["id"]]["status"], e
        assert e.get("error_type") == local[e["id"]].get("error_type"), e
        if e["status"] == "done":
            assert e["shape_distance_m"] == local[e["id"]]["shape_distance_m"]
            a = trimesh.load(out / e["id"] / "fitted.ply", process=False)
            b = trimesh.load(mixed_run[1] / e["id"] / "fitted.ply", process=False)
            assert np.array_equal(a.vertices, b.vertices)
    assert summary.exit_code == 1 and not list(out.glob("*.tmp-*"))


# --------------------------------------------------------------------------------------------------
# Kill the whole batch (SIGKILL to its process group) mid-run, then resume
# --------------------------------------------------------------------------------------------------

#: Settings that keep the real pipeline quick in tests (the best-ranked of the 8 options, 3 shape rounds):
PIPELINE_FAST = ["--max-options", "1", "--option", 'shape={"max_rounds": 3}']


def pipeline_model_args(tmp_path_factory) -> list[str]:
    """The pipeline runs with the shipped default landmark model (which must be present)."""
    from bodycorr.model_assets import default_model_path

    assert default_model_path().is_file(), "bodycorr ships a default landmark model"
    return []


def _env():
    env = dict(os.environ, OMP_NUM_THREADS="1")
    env["PYTHONPATH"] = os.pathsep.join([str(HERE), str(REPO), env.get("PYTHONPATH", "")])
    return env


def _result_dirs(out: Path) -> list[Path]:
    return sorted(p for p in out.iterdir() if p.is_dir() and ".tmp-" not in p.name)


def kill_and_resume(scans: list[Path], out: Path, extra: list[str], deadline_s: float):
    """Start ``bodycorr batch`` in its own process group, SIGKILL the group once a scan is done and
    another is in flight, check what is on disk, then ``--resume``. Returns (state after kill, resumed manifest)."""
    cmd = [sys.executable, "-m", "bodycorr", "batch", *map(str, scans), "--out", str(out), "--workers", "2", "-q",
           *extra]
    proc = subprocess.Popen(cmd, env=_env(), start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE)
    t0 = time.monotonic()
    try:
        while True:
            doc = batch.read_manifest(out) if out.exists() else None
            if doc and doc["counts"]["done"] >= 1:
                break
            assert proc.poll() is None, proc.stderr.read().decode()
            assert time.monotonic() - t0 < deadline_s, "no scan finished in time"
            time.sleep(0.1)
        in_flight = [p.name for p in out.glob("*.tmp-*")]
    finally:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    time.sleep(0.5)  # workers die with the group (and by PR_SET_PDEATHSIG)
    after_kill = {"manifest": batch.read_manifest(out), "in_flight": in_flight,
                  "results": {p.name: batch.validate_result(p) for p in _result_dirs(out)}}
    resumed = subprocess.run(cmd + ["--resume"], env=_env(), capture_output=True, text=True, timeout=deadline_s)
    assert resumed.returncode == 0, resumed.stderr
    assert "Traceback" not in resumed.stderr
    return after_kill, batch.read_manifest(out)


def check_killed_and_resumed(scans, out, after_kill, resumed):
    ids = [Path(s).stem for s in scans]
    man = after_kill["manifest"]
    assert man is not None  # the manifest is never half-written
    done_before = {e["id"] for e in man["scans"] if e["status"] == "done"}
    assert 1 <= len(done_before) < len(scans)
    assert after_kill["in_flight"], "the kill should have caught a scan in flight"
    # Whatever folder looks like a result after the kill is a complete one.
    assert all(why is None for why in after_kill["results"].values()), after_kill["results"]
    assert done_before <= set(after_kill["results"])
    # After --resume: exactly one complete result per scan, nothing half-done, manifest consistent.
    assert [e["id"] for e in resumed["scans"]] == ids
    by = {e["id"]: e for e in resumed["scans"]}
    for i in ids:
        # A scan may finish between the manifest read and the kill: its complete folder is on disk but
        # not yet in the manifest, and --resume must then skip it too (it validates).
        assert by[i]["status"] == ("skipped" if i in after_kill["results"] else "done"), by[i]
        assert batch.validate_result(out / i) is None
    assert [p.name for p in _result_dirs(out)] == sorted(ids)
    assert not list(out.glob("*.tmp-*"))
    assert resumed["counts"]["failed"] == 0 and resumed["counts"]["pending"] == 0


def test_kill_and_resume_stand_in_job(bodies, tmp_path):
    """The mechanics, quickly: scans that take 2-4 s each in the stand-in job."""
    scans = []
    for k, b in enumerate(bodies[:3]):
        p = tmp_path / "in" / f"slow_{k}.ply"
        p.parent.mkdir(exist_ok=True)
        shutil.copy(b, p)
        scans.append(p)
    out = tmp_path / "out"
    after_kill, resumed = kill_and_resume(scans, out, ["--job", "test_batch:quick_job", "--option", "slow_s=3"], 120)
    check_killed_and_resumed(scans, out, after_kill, resumed)


# --------------------------------------------------------------------------------------------------
# The real pipeline: kill-and-resume, and the same batch on a Dask LocalCluster
# --------------------------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def pipeline_kill_resume(shared_data, tmp_path_factory):
    d = tmp_path_factory.mktemp("pipeline")
    scans = []
    for k in (4, 15, 26):
        p = d / "in" / f"tr_reg_{k:03d}.ply"
        p.parent.mkdir(exist_ok=True)
        shutil.copy(shared_data / "faust_dev" / "registrations" / p.name, p)
        scans.append(p)
    out = d / "out"
    model = pipeline_model_args(tmp_path_factory)
    after_kill, resumed = kill_and_resume(scans, out, PIPELINE_FAST + model, 900)
    return scans, out, after_kill, resumed, model


@pytest.mark.slow
def test_kill_and_resume_real_pipeline(pipeline_kill_resume, default_template):
    scans, out, after_kill, resumed, _ = pipeline_kill_resume
    check_killed_and_resumed(scans, out, after_kill, resumed)
    for e in resumed["scans"]:
        report = json.loads((out / e["id"] / "report.json").read_text())
        assert e["shape_distance_m"] == report["shape_distance_m"] and e["confidence"] == report["confidence"]
        assert e["flagged"] == report["flagged"]
        assert report["shape_distance_mm"] < 20  # a FAUST body is fitted, not merely "done"
        fitted = trimesh.load(out / e["id"] / "fitted.ply", process=False)
        assert len(fitted.vertices) == len(default_template.vertices)


@pytest.mark.slow
def test_dask_local_cluster_real_pipeline_same_results(pipeline_kill_resume, tmp_path, capsys):
    """Two workers of a real Dask LocalCluster give the results of the local workers."""
    pytest.importorskip("distributed")
    scans, local_out, _, resumed, model = pipeline_kill_resume
    out = tmp_path / "dask"
    code = cli_main(["batch", *map(str, scans[:2]), "--out", str(out), "--dask-local", "2", *PIPELINE_FAST, *model])
    assert code == 0, capsys.readouterr()
    assert "Dask (LocalCluster(2 workers), 2 workers)" in capsys.readouterr().out
    doc = batch.read_manifest(out)
    assert doc["engine"]["backend"] == "dask" and doc["engine"]["dask_workers"] == 2
    local = {e["id"]: e for e in resumed["scans"]}
    for e in doc["scans"]:
        assert e["status"] == "done"
        assert e["shape_distance_m"] == pytest.approx(local[e["id"]]["shape_distance_m"], rel=1e-6)
        a = trimesh.load(out / e["id"] / "fitted.ply", process=False).vertices
        b = trimesh.load(local_out / e["id"] / "fitted.ply", process=False).vertices
        assert np.allclose(a, b, atol=1e-6)


def failing_setup(**_):
    from data_schema.errors import MissingFileError
    raise MissingFileError("no such landmark model", path="/nowhere/model.npz")


def test_a_job_that_cannot_be_set_up_is_a_bad_argument(bodies, tmp_path):
    spec = batch.JobSpec(function=quick_job, setup=failing_setup)
    with pytest.raises(errors.InputError, match="could not be set up.*/nowhere/model.npz: no such landmark model"):
        batch.run_batch(batch.collect_inputs(bodies[:2]), tmp_path / "out", spec, workers=1, progress=False)
    doc = batch.read_manifest(tmp_path / "out")
    assert doc["counts"]["pending"] == 2  # nothing was lost or marked done


def test_cli_option_errors_are_exit_code_2(bodies, tmp_path, capsys):
    base = ["batch", str(bodies[0]), "--out", str(tmp_path / "o")]
    assert cli_main(base + ["--option", "not a pair"]) == 2
    assert cli_main(base + ["--option", "no_such_setting=1"]) == 2
    assert cli_main(base + ["--option", "max_options=9"]) == 2
    assert cli_main(base + ["--template", str(tmp_path / "none.template.npz")]) == 2
    assert cli_main(base + ["--units", "furlong"]) == 2
    err = capsys.readouterr().err
    assert "KEY=VALUE" in err and "template file not found" in err and "unknown units" in err
    assert "no_such_setting: not a setting of the pipeline" in err and "prune_ratio" in err


def test_scheduler_address_of_a_running_cluster(bodies, tmp_path):
    """``--scheduler tcp://...``: a cluster started elsewhere (here: in this test) runs the scans."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True, dashboard_address=None) as cluster:
        rel = Path(os.path.relpath(tmp_path / "out"))  # relative paths are made absolute for remote workers
        summary = batch.run_batch(batch.collect_inputs(bodies[:2]), rel, quick_spec(),
                                  scheduler=cluster.scheduler_address, progress=False)
    assert summary.engine["scheduler"].startswith("tcp://") and summary.counts["done"] == 2
    assert all(batch.validate_result(tmp_path / "out" / e["id"]) is None for e in summary.entries)


def test_dask_options_without_dask_say_how_to_install_it(tmp_path, monkeypatch, capsys):
    """Dask is an extra: without it, --dask-local / --scheduler are one line naming the extra, before any work."""
    monkeypatch.setitem(sys.modules, "distributed", None)  # `import distributed` raises ImportError
    for where in (["--dask-local", "2"], ["--scheduler", "tcp://127.0.0.1:8786"]):
        out = tmp_path / where[0].strip("-")
        assert cli_main(["batch", str(DEMO_SCAN), "--out", str(out), "-q", *where]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "pip install 'bodycorr[dask]'" in err[0]
        assert not out.exists()
    # The local pool does not need Dask.
    assert batch.run_batch(batch.collect_inputs([DEMO_SCAN]), tmp_path / "local", quick_spec(), workers=1,
                           progress=False).counts["done"] == 1
