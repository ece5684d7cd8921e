"""The HTML viewer, its batch index and its PNG pictures, checked in a real headless Chromium.

Until the pipeline writes real outputs, result folders are built here from real FAUST bodies
(research data in ../shared/data, read in place): the independently remeshed body is the "scan",
its registration (template topology) moved by a smooth known displacement is the "shape fit", the
registration of another subject in the same pose is the "posture fit", and the registration's
landmark vertices (perturbed) are the "predicted" landmarks. So the distances the viewer computes
are known in advance.
"""
from __future__ import annotations

import base64
import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from data_schema.landmarks import LANDMARK_NAMES

REPO = Path(__file__).resolve().parents[2]
SHIFT_MM = 4.0  # amplitude of the smooth displacement of the "shape fit" along its normals


def _shared_data() -> Path:
    from data_schema.database import shared_data_root
    from data_schema.errors import MissingFileError

    try:
        return shared_data_root()
    except MissingFileError as e:  # the tests that need it are skipped (needs_faust, result_dir)
        return Path(e.path)


FAUST = _shared_data() / "faust_dev"
#: Skipped, with the suite's one reason, without the research data (tests/conftest.py: shared_data).
needs_faust = pytest.mark.usefixtures("shared_data")


def _chromium_or_skip() -> str:
    from bodycorr.viewer.browser import find_chromium

    exe = find_chromium()
    if exe is None:
        if os.environ.get("CI"):
            pytest.fail("chromium is not installed in CI: .ci/run must apt-get install it")
        pytest.skip("chromium not installed (apt-get install -y --no-install-recommends chromium)")
    return exe


# ----------------------------------------------------------------------------------------------
# building result folders from real bodies

def _gt_ids() -> np.ndarray:
    doc = json.loads((FAUST / "landmarks.json").read_text())
    return np.array([doc["vertex_ids"][n] for n in LANDMARK_NAMES])


def make_result_dir(folder: Path, k: int = 0, *, shift_mm: float = SHIFT_MM, flagged: bool = False,
                    rng_seed: int = 0, with_posture: bool = True, scan_in_report: bool = True) -> Path:
    """A result folder like ``bodycorr correspond`` writes, from FAUST body ``tr_reg_{k:03d}``."""
    import trimesh

    rng = np.random.default_rng(rng_seed)
    folder.mkdir(parents=True, exist_ok=True)
    scan_path = FAUST / "remeshed_10k" / f"tr_reg_{k:03d}.ply"
    reg = trimesh.load(FAUST / "registrations" / f"tr_reg_{k:03d}.ply", process=False)
    v = np.asarray(reg.vertices, dtype=float)
    n = np.asarray(reg.vertex_normals, dtype=float)
    # smooth displacement along the normals: shift_mm * (0.5 + 0.5 sin(height)) in [0, shift_mm]
    amp = shift_mm / 1000 * (0.5 + 0.5 * np.sin(8.0 * v[:, 1]))
    fitted = trimesh.Trimesh(v + amp[:, None] * n, reg.faces, process=False)
    fitted.export(folder / "fitted.ply")
    if with_posture:
        # another subject in the same pose, moved onto this one (FAUST subjects stand at different places)
        other = trimesh.load(FAUST / "registrations" / f"tr_reg_{(k + 10) % 50:03d}.ply", process=False)
        other.vertices = np.asarray(other.vertices) - np.asarray(other.vertices).mean(axis=0) + v.mean(axis=0)
        other.export(folder / "posture.ply")
    lm = v[_gt_ids()] + rng.normal(scale=0.01, size=(14, 3))
    options = []
    for i in range(8):
        flip = [1 if (i >> b) & 1 == 0 else -1 for b in range(3)]
        pts = lm + rng.normal(scale=0.03, size=(14, 3)) * (i > 0)
        options.append({"landmarks": {nm: p.tolist() for nm, p in zip(LANDMARK_NAMES, pts)},
                        "score": float(-10 - i), "flip": flip})
    (folder / "landmarks.json").write_text(json.dumps(
        {"units": "m", "landmarks": {nm: p.tolist() for nm, p in zip(LANDMARK_NAMES, lm)}, "options": options}))
    report = {"units": "m", "shape_distance": 0.0025 + 0.001 * k, "flagged": flagged, "confidence": 0.93,
              "chosen_option": 0, "height": 1.74,
              "timings": {"canonical": 1.4, "posture": 2.1, "shape": 3.3},
              "options": [{"option": i, "score": float(-10 - i), "shape_distance": 0.003 * (i + 1),
                           "pruned": i > 3} for i in range(8)]}
    if scan_in_report:
        # The viewer reads only files inside the result folder (issue 14): a temporary copy of the
        # research scan, named relative to the folder (never copied into the repository).
        shutil.copyfile(scan_path, folder / "input_scan.ply")
        report["scan"] = "input_scan.ply"
    (folder / "report.json").write_text(json.dumps(report, indent=1))
    np.savez(folder / "correspondence.npz", template_to_scan=np.zeros((len(v), 3)),
             scan_face=np.zeros(10000, dtype=np.int64))
    return folder


def make_batch_dir(folder: Path, n_done: int = 4) -> Path:
    """A batch folder as ``bodycorr batch`` writes it: ``n_done`` results (one flagged) and one failed
    scan whose folder holds only ``error.log`` (and whose manifest entry has no reason)."""
    entries = []
    for i in range(n_done):
        k = [0, 11, 22, 33, 44][i]
        sid = f"tr_reg_{k:03d}"
        flagged = i == 2
        make_result_dir(folder / sid, k, shift_mm=2.0 + 3 * i, flagged=flagged, rng_seed=i)
        entries.append({"id": sid, "input": f"/data/{sid}.ply", "out": sid, "status": "done", "reason": None,
                        "input_size": 123456, "input_mtime_ns": 1797198188247252581,
                        "shape_distance_m": 0.002 + 0.0015 * i, "flagged": flagged,
                        "flags": ["mirrored option chosen"] if flagged else [], "confidence": 0.9 - 0.1 * i,
                        "timings": {"total_s": 20.0 + i, "job": {}}, "worker_peak_rss_mb": 300.0})
    (folder / "broken_scan").mkdir(parents=True)
    (folder / "broken_scan" / "error.log").write_text("/data/broken_scan.ply\nCorruptFileError: not a PLY\n")
    entries.append({"id": "broken_scan", "input": "/data/broken_scan.ply", "out": "broken_scan", "status": "failed",
                    "reason": None, "error_type": "CorruptFileError", "timings": {"total_s": 1.0}})
    (folder / "manifest.json").write_text(json.dumps({"format": "bodycorr-batch-manifest", "version": 1,
                                                      "counts": {"total": 5}, "scans": entries}, indent=1))
    return folder


@pytest.fixture(scope="module")
def result_dir(shared_data, tmp_path_factory):
    return make_result_dir(tmp_path_factory.mktemp("result") / "tr_reg_000")


@pytest.fixture(scope="module")
def result_page(result_dir):
    from bodycorr.viewer import view_result

    return view_result(result_dir, ground_truth=FAUST / "landmarks.json")


def _scene(page: Path) -> dict:
    text = page.read_text()
    m = re.search(r'<script type="application/json" id="bodycorr-data">(.*?)</script>', text, flags=re.S)
    return json.loads(m.group(1).replace("<\\/", "</"))


# ----------------------------------------------------------------------------------------------
# reading and the data put in the page

@needs_faust
def test_reader_reads_every_file_in_meters(result_dir):
    from bodycorr.viewer import read_result

    r = read_result(result_dir, ground_truth=FAUST / "landmarks.json")
    assert r.units == "m" and r.scan is not None and len(r.scan.vertices) == 10000
    assert list(r.stages) == ["posture", "shape"]
    assert r.landmarks.shape == (14, 3) and len(r.options) == 8
    # ground truth from the vertex-id table, looked up in the remeshed scan (first 6890 = registration)
    import trimesh
    reg = trimesh.load(FAUST / "registrations" / "tr_reg_000.ply", process=False)
    assert np.allclose(r.ground_truth, np.asarray(reg.vertices)[_gt_ids()], atol=1e-6)
    assert "correspondence.npz" in r.files and r.report["confidence"] == 0.93
    assert r.warnings == []


@needs_faust
def test_heat_map_measures_the_known_displacement(result_page):
    """Scan-to-fit distances in the page match the displacement put into the fit."""
    from bodycorr.viewer.payload import b64  # noqa: F401  (the encoding under test)

    scene = _scene(result_page)
    heat = np.frombuffer(base64.b64decode(scene["heat"]["shape"]), dtype="<f4")
    assert heat.shape == (10000,)
    # the displacement is 0-4 mm along the normals, so distances are within [0, 4] mm (plus the
    # remeshing's own sub-millimetre deviation) and spread over that range
    assert heat.max() < SHIFT_MM + 1.0
    assert 1.0 < heat.mean() < 3.0
    assert np.percentile(heat, 90) > 2.5
    # the posture stage is another subject: centimetres away
    assert scene["heat_stats"]["posture"]["mean"] > 3 * scene["heat_stats"]["shape"]["mean"]
    assert scene["heat_max_mm"] in (4.0, 5.0)
    pos = np.frombuffer(base64.b64decode(scene["meshes"]["scan"]["positions"]), dtype="<f4").reshape(-1, 3)
    # viewer frame: subject upright along +y, about 1.7 m tall, centred
    assert 1.5 < np.ptp(pos[:, 1]) < 1.95 and np.abs((pos.max(0) + pos.min(0)) / 2).max() < 0.05
    assert "faces_of" in scene["meshes"]["shape"] or "faces_of" in scene["meshes"]["posture"]
    # landmark errors: predicted = ground truth + 1 cm Gaussian noise per axis
    err = np.array(scene["landmarks"]["errors_mm"])
    assert err.shape == (14,) and 5 < err.mean() < 30
    # correspondence colours: the scan's first 6890 vertices are the registration's, so each takes the
    # colour of the same fitted vertex (nearest vertex: the fit has no template topology here)
    fit_rgb = np.frombuffer(base64.b64decode(scene["corr_colors"]["fit"]), dtype=np.uint8).reshape(-1, 3)
    scan_rgb = np.frombuffer(base64.b64decode(scene["corr_colors"]["scan"]), dtype=np.uint8).reshape(-1, 3)
    assert fit_rgb.shape == (6890, 3) and scan_rgb.shape == (10000, 3)
    same = (np.abs(scan_rgb[:6890].astype(int) - fit_rgb.astype(int)).max(axis=1) <= 2).mean()
    assert same > 0.9, same
    keys = [row[0] for row in scene["figures"]]
    assert keys[:3] == ["flagged", "confidence", "shape_distance"]  # priority order
    assert any(t["title"] == "options" and len(t["rows"]) == 8 for t in scene["tables"])


@needs_faust
def test_page_is_self_contained_and_small(result_page):
    text = result_page.read_text()
    assert "<script src" not in text and "<link" not in text
    assert not re.search(r"""(src|href)=["']?https?://""", text)
    assert "http://" not in text.replace("http://www.w3.org", "") and "https://" not in text
    assert result_page.stat().st_size < 5e6


@needs_faust
def test_decimates_large_meshes(result_dir, tmp_path):
    from bodycorr.viewer import read_result
    from bodycorr.viewer.payload import build_scene

    scene = build_scene(read_result(result_dir), max_faces=5000)
    assert scene["meshes"]["scan"]["n_faces"] <= 5500 and scene["meshes"]["scan"]["source_faces"] == 19996
    heat = np.frombuffer(base64.b64decode(scene["heat"]["shape"]), dtype="<f4")
    assert len(heat) == scene["meshes"]["scan"]["n_vertices"] < 4000


@needs_faust
def test_missing_files_become_warnings(tmp_path):
    from bodycorr.viewer import read_result, view_result

    d = make_result_dir(tmp_path / "r", 0, with_posture=False, scan_in_report=False)
    (d / "landmarks.json").write_text("{not json")
    r = read_result(d)
    assert r.scan is None and list(r.stages) == ["shape"] and r.landmarks is None
    assert any("scan not found" in w for w in r.warnings) and any("landmarks" in w for w in r.warnings)
    page = view_result(d)
    assert "scan not found" in page.read_text()


def test_empty_folder_is_an_input_error(tmp_path):
    from bodycorr.cli import main

    assert main(["view", str(tmp_path), "-q"]) == 2
    (tmp_path / "report.json").write_text("{}")
    assert main(["view", str(tmp_path), "-q"]) == 2


# ----------------------------------------------------------------------------------------------
# in a real browser

def _canvas_pixels(png: Path, fraction: float = 0.6):
    """Pixels of the left ``fraction`` of the window: inside the 3D canvas (the side panel is on the right)."""
    from PIL import Image

    img = np.asarray(Image.open(png).convert("RGB")).astype(int)
    return img[:, : int(img.shape[1] * fraction)]


@needs_faust
def test_page_draws_in_chromium_without_errors(result_page, tmp_path):
    from bodycorr.viewer.browser import load_page, screenshot

    exe = _chromium_or_skip()
    run = load_page(result_page, chromium=exe)
    assert run.errors == "", run.errors
    assert run.title == "bodycorr-viewer-ok", (run.title, run.console[-5:])
    assert run.status.get("data-status") == "ok"
    assert float(run.status["data-nonblank"]) > 0.05  # measured inside the page with readPixels
    assert not [c for c in run.console if "Uncaught" in c or ":ERROR:CONSOLE" in c], run.console
    png = screenshot(result_page, tmp_path / "view.png", size=(1200, 800), chromium=exe)
    px = _canvas_pixels(png)
    nonwhite = (px < 235).any(axis=2)
    assert nonwhite.mean() > 0.05, f"canvas nearly blank: {nonwhite.mean():.3f} non-white"
    # heat-map colours (turbo: saturated) and the orange fit must both be on screen
    sat = px.max(axis=2) - px.min(axis=2)
    orange = (px[..., 0] > 200) & (px[..., 1] > 110) & (px[..., 1] < 190) & (px[..., 2] < 120)
    assert (sat > 80).mean() > 0.02 and orange.mean() > 0.005
    # the panel text is there too
    assert "Landmark errors" in run.dom and "shape_distance" in run.dom


@needs_faust
def test_mouse_and_panel_controls_work_in_chromium(result_page):
    """Synthetic drag / wheel / shift-drag and a click on every control, run inside the page."""
    from bodycorr.viewer.browser import load_page

    exe = _chromium_or_skip()
    run = load_page(result_page, fragment="selftest=1", chromium=exe)
    assert run.errors == "" and run.title == "bodycorr-viewer-ok", (run.errors, run.console[-5:])
    result = run.status.get("data-selftest", "")
    assert result.startswith("ok "), result
    # 7 layer boxes (scan, fit, heat, correspondence, landmarks, ground truth, names) twice, 4 radios once
    assert "clicks=18" in result, result


@needs_faust
def test_stage_toggle_changes_the_picture(result_page, tmp_path):
    from bodycorr.viewer.browser import screenshot

    exe = _chromium_or_skip()
    a = _canvas_pixels(screenshot(result_page, tmp_path / "a.png", size=(900, 600), chromium=exe))
    b = _canvas_pixels(screenshot(result_page, tmp_path / "b.png", fragment="stage=posture", size=(900, 600),
                                  chromium=exe))
    c = _canvas_pixels(screenshot(result_page, tmp_path / "c.png", fragment="heat=0&fit=0&landmarks=0&ground_truth=0",
                                  size=(900, 600), chromium=exe))
    changed = (np.abs(a - b).sum(axis=2) > 60).mean()
    assert changed > 0.01, changed
    # scan alone in grey: nearly no saturated pixels
    sat_c = (c.max(axis=2) - c.min(axis=2) > 80).mean()
    assert sat_c < 0.002 and (c < 235).any(axis=2).mean() > 0.03


@needs_faust
def test_batch_index_in_chromium(tmp_path):
    from bodycorr.viewer import read_batch
    from bodycorr.viewer.browser import load_page, screenshot
    from bodycorr.cli import main

    exe = _chromium_or_skip()
    batch = make_batch_dir(tmp_path / "batch")
    assert len(read_batch(batch).entries) == 5
    assert main(["view", str(batch), "-q"]) == 0
    index = batch / "view.html"
    pages = sorted((batch / "view_scans").glob("*.html"))
    assert len(pages) == 4
    data = json.loads(re.search(r'id="bodycorr-index">(.*?)</script>', index.read_text(), flags=re.S).group(1))
    rows = {r["id"]: r for r in data["rows"]}
    assert rows["broken_scan"]["status"] == "failed" and "href" not in rows["broken_scan"]
    assert rows["broken_scan"]["reason"] == "CorruptFileError: not a PLY"  # from its error.log
    assert rows["tr_reg_022"]["flagged"] and rows["tr_reg_022"]["reason"] == "mirrored option chosen"
    assert rows["tr_reg_011"]["shape_distance_mm"] == pytest.approx(3.5)
    cols = [c[0] for c in data["columns"]]
    assert cols[:6] == ["id", "status", "shape_distance_mm", "flagged", "confidence", "timings.total_s"]
    assert "input_mtime_ns" not in cols
    run = load_page(index, chromium=exe)
    assert run.title == "bodycorr-index-ok", run.console[-5:]
    # default order: shape distance, largest first; failed row highlighted
    ids = re.findall(r'<tr class="row [^"]*" data-id="([^"]+)"', run.dom)
    assert ids[:4] == ["tr_reg_033", "tr_reg_022", "tr_reg_011", "tr_reg_000"] and ids[4] == "broken_scan"
    assert re.search(r'class="row failed[^"]*" data-id="broken_scan"', run.dom)
    assert re.search(r'class="row done flagged[^"]*" data-id="tr_reg_022"', run.dom)
    assert 'id="index-frame"' in run.dom
    # every per-scan page works on its own
    one = load_page(pages[0], chromium=exe)
    assert one.title == "bodycorr-viewer-ok" and one.errors == ""
    # the index shows the worst scan's 3D view in its right-hand pane
    png = screenshot(index, tmp_path / "index.png", size=(1400, 800), chromium=exe)
    from PIL import Image
    img = np.asarray(Image.open(png).convert("RGB")).astype(int)
    right = img[80:, 700:1000]  # the embedded viewer's canvas
    assert ((right.max(axis=2) - right.min(axis=2)) > 80).mean() > 0.02
    # incremental: a second run reuses the per-scan pages
    mtimes = [p.stat().st_mtime_ns for p in pages]
    assert main(["view", str(batch), "-q"]) == 0
    assert [p.stat().st_mtime_ns for p in pages] == mtimes


@needs_faust
def test_single_file_batch_in_chromium(tmp_path):
    from bodycorr.viewer import view_batch
    from bodycorr.viewer.browser import load_page

    exe = _chromium_or_skip()
    batch = make_batch_dir(tmp_path / "batch", n_done=2)
    out = view_batch(batch, tmp_path / "all.html", single_file=True, quiet=True)
    assert not (tmp_path / "all_scans").exists()
    run = load_page(out, chromium=exe)
    assert run.title == "bodycorr-index-ok" and "srcdoc" in run.dom


# ----------------------------------------------------------------------------------------------
# command line and PNG pictures

@needs_faust
def test_cli_and_pngs(result_dir, tmp_path):
    from PIL import Image

    out = tmp_path / "x" / "page.html"
    cp = subprocess.run([sys.executable, "-m", "bodycorr", "view", str(result_dir), "--out", str(out), "--png",
                         "--ground-truth", str(FAUST / "landmarks.json"), "--heat-max", "6"],
                        capture_output=True, text=True, timeout=300)
    assert cp.returncode == 0, cp.stderr
    assert out.is_file() and _scene(out)["heat_max_mm"] == 6.0
    for name in ("view_stages.png", "view_heat.png"):
        img = np.asarray(Image.open(out.parent / name).convert("RGB")).astype(int)
        assert (img < 230).any(axis=2).mean() > 0.03, name
    heat = np.asarray(Image.open(out.parent / "view_heat.png").convert("RGB")).astype(int)
    assert ((heat.max(axis=2) - heat.min(axis=2)) > 80).mean() > 0.02  # coloured, not grey


@needs_faust
def test_centimetre_result_gives_the_same_millimetres(result_dir, tmp_path):
    """A result in cm (as for TOSCA) is read in meters: same heat map in mm; hostile text stays text."""
    import trimesh

    from bodycorr.viewer import read_result
    from bodycorr.viewer.browser import load_page
    from bodycorr.viewer.page import view_result
    from bodycorr.viewer.payload import build_scene

    d = tmp_path / "cm"
    d.mkdir()
    scan = trimesh.load(FAUST / "remeshed_10k" / "tr_reg_000.ply", process=False)
    scan.vertices = np.asarray(scan.vertices) * 100.0
    scan.export(d / "scan.ply")  # a scaled temporary copy, found as scan.ply in the folder
    for name in ("fitted.ply", "posture.ply"):
        m = trimesh.load(result_dir / name, process=False)
        m.vertices = np.asarray(m.vertices) * 100.0
        m.export(d / name)
    lm = json.loads((result_dir / "landmarks.json").read_text())
    lm["units"] = "cm"
    lm["landmarks"] = {k: [100 * x for x in p] for k, p in lm["landmarks"].items()}
    lm.pop("options")
    (d / "landmarks.json").write_text(json.dumps(lm))
    (d / "report.json").write_text(json.dumps({"scan_units": "cm",
                                               "note": "</script><script>document.title='x'</script>"}))
    r = read_result(d)
    assert r.units == "cm" and r.warnings == []
    ref = build_scene(read_result(result_dir))
    got = build_scene(r)
    for stage in ("posture", "shape"):
        a = np.frombuffer(base64.b64decode(got["heat"][stage]), dtype="<f4")
        b = np.frombuffer(base64.b64decode(ref["heat"][stage]), dtype="<f4")
        assert np.allclose(a, b, atol=0.05), stage  # mm, both
    page = view_result(d)
    exe = _chromium_or_skip()
    run = load_page(page, chromium=exe)
    assert run.title == "bodycorr-viewer-ok" and run.errors == ""
    assert "&lt;/script&gt;&lt;script&gt;" in run.dom  # shown as text in the report table


def test_real_fit_output_of_the_demo_scan_in_chromium(tmp_path):
    """What 'bodycorr fit' really writes (bundled CC0 demo scan, its shipped landmarks) is shown whole."""
    from bodycorr.assets import demo_scan_paths
    from bodycorr.cli import main
    from bodycorr.viewer import read_result
    from bodycorr.viewer.browser import load_page

    exe = _chromium_or_skip()
    scan, _ = demo_scan_paths()
    lm = scan.with_name(scan.stem + ".landmarks.json")
    if not scan.is_file() or not lm.is_file():
        pytest.fail(f"the bundled demo scan or its landmarks are missing ({scan}, {lm})")
    out = tmp_path / "fit"
    # few shape rounds: the test is about what fit writes, not about how well it fits
    assert main(["fit", str(scan), "--landmarks", str(lm), "--out", str(out), "-q", "--no-png",
                 "--max-rounds", "6"]) == 0
    r = read_result(out, ground_truth=lm, scan=scan)  # the scan lies outside the folder: named explicitly
    assert r.warnings == [] and r.landmarks is None, r.warnings  # fit writes no landmarks.json
    assert r.scan is not None and list(r.stages) == ["posture", "shape"]
    assert "correspondence.npz" in r.files
    page = tmp_path / "view.html"
    assert main(["view", str(out), "--ground-truth", str(lm), "--scan", str(scan), "--out", str(page), "-q"]) == 0
    scene = _scene(page)
    # the shape fit is close to the scan (millimetres, not centimetres), and closer than the posture fit
    assert scene["heat_stats"]["shape"]["mean"] < 10.0
    assert scene["heat_stats"]["shape"]["mean"] < scene["heat_stats"]["posture"]["mean"]
    rep = json.loads((out / "report.json").read_text())
    assert [r[1] for r in scene["figures"] if r[0] == "shape_distance"] == [f"{rep['shape_distance']:.4g}"]
    # correspondence colours through correspondence.npz (scan vertex -> template face + barycentric)
    from bodycorr.viewer.payload import correspondence_colors
    assert r.correspondence is not None and len(r.correspondence["scan_to_template_face"]) == len(r.scan.vertices)
    cc = correspondence_colors(r, r.scan.vertices)
    from scipy.spatial import cKDTree
    nearest = cc["fit"][cKDTree(r.stages["shape"].vertices).query(r.scan.vertices)[1]]
    assert np.median(np.abs(cc["scan"] - nearest).max(axis=1)) < 0.05  # same colours, smoothly interpolated
    run = load_page(page, chromium=exe)
    assert run.title == "bodycorr-viewer-ok" and run.errors == "", (run.errors, run.console[-5:])
    assert "height_m" in run.dom and "correspondence.npz" in run.dom
    # the measurements panel holds what 'bodycorr measure' gives for the folder (centimetres)
    from bodycorr.measurements import measure
    measured = measure(out)["measurements"]
    assert scene["measurements"] == [[n, "-" if v is None else f"{100 * v:.1f}"] for n, v in measured.items()]
    assert "Measurements (rest posture" in run.dom and "waist_circumference" in run.dom
    run = load_page(page, fragment="corr=1&heat=0", chromium=exe)
    assert run.title == "bodycorr-viewer-ok" and float(run.status["data-nonblank"]) > 0.05
