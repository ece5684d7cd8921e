"""Fuzzing the command line (issue 14): malformed files and arguments across ``landmarks``, ``fit``,
``correspond``, ``batch``, ``view`` and ``transfer`` must each end with exit code 2 and one line on
stderr, never a traceback, and before any expensive work.

Two parts:

* a generated corpus (:func:`build_corpus`, > 300 cases: broken and non-human meshes in every
  format, broken landmark files, models, templates, result folders and bad arguments), run
  in-process through :func:`bodycorr.cli.main`;
* hypothesis strategies: random bytes as scans, random JSON documents as landmark files and
  feature points, random ``--option`` pairs.

``python tests/bodycorr/test_fuzz_cli.py`` prints the corpus figures (cases tried, refused,
tracebacks) quoted in ``benchmarks/RESULTS.md``.
"""
from __future__ import annotations

import contextlib
import io
import json
import os
import sys
import tempfile
import zipfile
from pathlib import Path

import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from bodycorr.cli import main

ASSETS = Path(__file__).resolve().parents[2] / "bodycorr" / "assets"
DEMO_SCAN = ASSETS / "demo_scan.ply"
DEMO_LANDMARKS = ASSETS / "demo_scan.landmarks.json"
MODEL = ASSETS / "default.lmnet.npz"
TEMPLATE = ASSETS / "default.template.npz"
FORMATS = (".ply", ".obj", ".off", ".stl")


def run_cli(argv: list[str]) -> tuple[int | None, str, str]:
    """(exit code, stdout, stderr) of ``bodycorr ARGV`` run in this process; an exception that
    escapes ``main`` is returned as its traceback on stderr with code None."""
    out, err = io.StringIO(), io.StringIO()
    code = None
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main([str(a) for a in argv])
        except SystemExit as e:  # argparse: a usage line and the error
            code = e.code
        except BaseException:  # noqa: BLE001 - what the fuzz suite looks for
            import traceback
            err.write(traceback.format_exc())
    return code, out.getvalue(), err.getvalue()


def verdict(argv) -> tuple[bool, str]:
    """(refused as promised, what happened): exit 2, one stderr line, no traceback."""
    code, _, err = run_cli(argv)
    lines = [x for x in err.splitlines() if x.strip()]
    ok = code == 2 and "Traceback" not in err and len(lines) == 1
    return ok, f"exit {code}, {len(lines)} stderr line(s): {err.strip()[-300:]}"


# --------------------------------------------------------------------------------------------------
# The corpus

def non_human_meshes() -> dict[str, trimesh.Trimesh]:
    """Body-sized shapes that are not people (meters)."""
    rng = np.random.default_rng(1)
    ico = trimesh.creation.icosphere(3, radius=0.5)
    spiky = ico.vertices.copy()
    spiky[rng.choice(len(spiky), 40, replace=False)] *= 1.8
    x, y = np.meshgrid(np.linspace(0, 1.7, 20), np.linspace(0, 0.6, 20))
    idx = np.arange(400).reshape(20, 20)
    a, b, c, d = idx[:-1, :-1].ravel(), idx[:-1, 1:].ravel(), idx[1:, :-1].ravel(), idx[1:, 1:].ravel()
    n = 1500
    oval = trimesh.creation.torus(0.3, 0.1, major_sections=64, minor_sections=32)
    oval.vertices[:, 0] *= 2.2  # 1.76 m long; its two ends stand out like a head and feet
    return {
        "box": trimesh.creation.box((0.5, 1.7, 0.3)),
        "sphere": trimesh.creation.icosphere(3, radius=0.8),
        "torus": trimesh.creation.torus(0.6, 0.2, major_sections=64, minor_sections=32),
        "oval_torus": oval,
        "capsule": trimesh.creation.capsule(height=1.4, radius=0.2, count=[32, 32]),
        "cylinder": trimesh.creation.cylinder(0.3, 1.7, sections=48),
        "plane": trimesh.Trimesh(np.c_[x.ravel(), y.ravel(), np.zeros(400)], np.r_[np.c_[a, b, d], np.c_[a, d, c]]),
        "spiky": trimesh.Trimesh(spiky, ico.faces, process=False),
        "noise": trimesh.Trimesh(rng.uniform(-0.8, 0.8, (n, 3)), rng.integers(0, n, (2 * n, 3)), process=False),
        "triangle": trimesh.Trimesh([[0, 0, 0], [1.7, 0, 0], [0, 1.7, 0]], [[0, 1, 2]], process=False),
    }


def _write(path: Path, data: bytes | str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(data if isinstance(data, bytes) else data.encode("utf-8", "surrogateescape"))
    return path


def bad_scans(root: Path) -> dict[str, Path]:
    """Scan files that must be refused: non-human shapes in every format, broken and truncated files."""
    d = root / "scans"
    d.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(2)
    out: dict[str, Path] = {}
    for name, mesh in non_human_meshes().items():
        for suffix in FORMATS:
            p = d / f"{name}{suffix}"
            mesh.export(p)
            out[f"{name}{suffix}"] = p
    sphere = trimesh.creation.icosphere(3, radius=0.8)
    for suffix in FORMATS:
        out[f"empty{suffix}"] = _write(d / f"empty{suffix}", b"")
        for size in (1, 64, 4096):
            out[f"random{size}{suffix}"] = _write(d / f"random{size}{suffix}", rng.bytes(size))
        full = (d / f"sphere{suffix}").read_bytes()
        for frac in (0.05, 0.3, 0.6, 0.9):
            out[f"truncated{frac}{suffix}"] = _write(d / f"truncated{int(100 * frac)}{suffix}", full[: int(frac * len(full))])
    ascii_ply = trimesh.exchange.ply.export_ply(sphere, encoding="ascii")
    for frac in (0.2, 0.5, 0.8, 0.99):
        out[f"ascii_truncated{frac}.ply"] = _write(d / f"ascii{int(100 * frac)}.ply", ascii_ply[: int(frac * len(ascii_ply))])
    out["header_only.ply"] = _write(d / "header_only.ply", b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n"
                                    b"property float y\nproperty float z\nend_header\n")
    out["huge_count.ply"] = _write(d / "huge_count.ply", b"ply\nformat binary_little_endian 1.0\nelement vertex 999999999999\n"
                                   b"property float x\nproperty float y\nproperty float z\nelement face 1\n"
                                   b"property list uchar int vertex_indices\nend_header\n" + b"\0" * 64)
    out["points_only.ply"] = _write(d / "points_only.ply", trimesh.PointCloud(rng.uniform(0, 1.7, (500, 3))).export(file_type="ply"))
    out["nan.obj"] = _write(d / "nan.obj", "v nan nan nan\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    out["inf.obj"] = _write(d / "inf.obj", "v inf 0 0\nv 1 0 0\nv 0 1.7 0\nf 1 2 3\n")
    out["bad_index.obj"] = _write(d / "bad_index.obj", "v 0 0 0\nv 1 0 0\nv 0 1.7 0\nf 1 2 99\n")
    out["words.obj"] = _write(d / "words.obj", "this is not a mesh\n" * 20)
    out["negative.off"] = _write(d / "negative.off", "OFF\n-3 -1 0\n")
    out["latin1.obj"] = _write(d / "latin1.obj", "# caf\xe9\nv 0 0 0\nv 1 0 0\nv 0 1.7 0\nf 1 2 3\n".encode("latin-1"))
    out["binary.obj"] = _write(d / "binary.obj", bytes(range(256)) * 8)
    out["txt_suffix"] = _write(d / "scan.txt", "v 0 0 0\n")
    out["no_suffix"] = _write(d / "scan", b"ply\n")
    out["folder"] = d
    out["missing"] = d / "missing.ply"
    out["name_too_long"] = d / ("x" * 300 + ".ply")
    out["non_utf8_missing"] = Path(os.fsdecode(bytes(d / "caf") + b"\xe9.ply"))
    out["under_a_file"] = d / "empty.ply" / "scan.ply"
    return out


def bad_landmark_files(root: Path) -> dict[str, Path]:
    """Landmark files that must be refused for the demo scan."""
    d = root / "landmarks"
    good = json.loads(DEMO_LANDMARKS.read_text())
    pts = good["landmarks"]

    def doc(**change):
        x = json.loads(json.dumps(good))
        x.update(change)
        return json.dumps(x)

    some = dict(pts)
    some.pop("l_toe")
    scaled = {k: [c * 0.01 for c in v] for k, v in pts.items()}
    far = {k: [c + 50.0 for c in v] for k, v in pts.items()}
    docs = {
        "empty": "", "not_json": "{units: m", "list": "[1, 2, 3]", "string": '"landmarks"', "null": "null",
        "number": "3", "no_units": json.dumps({"landmarks": pts}), "no_landmarks": json.dumps({"units": "m"}),
        "units_unknown": doc(units="furlong"), "units_number": doc(units=3), "missing_one": doc(landmarks=some),
        "landmarks_list": doc(landmarks=[1, 2, 3]), "point_2d": doc(landmarks={**pts, "head": [0, 1]}),
        "point_str": doc(landmarks={**pts, "head": ["a", "b", "c"]}), "point_null": doc(landmarks={**pts, "head": None}),
        "nan": doc().replace(str(pts["head"][0]), "NaN", 1), "infinity": doc().replace(str(pts["head"][0]), "Infinity", 1),
        "1e400": doc().replace(str(pts["head"][0]), "1e400", 1),
        "401_digits": doc().replace(str(pts["head"][0]), "1" * 401, 1),
        "5000_digits": doc().replace(str(pts["head"][0]), "7" * 5000, 1),
        "deep_nesting": "[" * 100000 + "]" * 100000, "deep_object": '{"a":' * 50000 + "1" + "}" * 50000,
        "meters_labelled_cm": doc(units="cm"), "cm_labelled_m": doc(landmarks={k: [100 * c for c in v] for k, v in pts.items()}),
        "mm_labelled_m": doc(landmarks={k: [1000 * c for c in v] for k, v in pts.items()}),
        "labelled_mm": doc(units="mm"), "scaled_down": doc(landmarks=scaled), "far_away": doc(landmarks=far),
        "options_bad": doc(options=[{"landmarks": 3}]), "flip_bad": doc(options=[{"landmarks": pts, "flip": [2, 2, 2]}]),
    }
    out = {k: _write(d / f"{k}.json", v) for k, v in docs.items()}
    out["latin1"] = _write(d / "latin1.json", '{"units": "m", "x": "caf\xe9"}'.encode("latin-1"))
    out["binary"] = _write(d / "binary.json", bytes(range(256)))
    out["bom_garbage"] = _write(d / "bom.json", b"\xef\xbb\xbf{")
    out["folder"] = d
    out["missing"] = d / "missing.json"
    out["name_too_long"] = d / ("y" * 300 + ".json")
    return out


def _npz(path: Path, **arrays) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with open(path, "wb") as fh:
        np.savez(fh, **arrays)
    return path


def bad_npz_files(root: Path, good: Path, kind: str) -> dict[str, Path]:
    """Models (``kind="model"``) or templates that must be refused."""
    d = root / kind
    raw = good.read_bytes()
    out = {}
    for frac in (0.0, 0.01, 0.3, 0.7, 0.99):
        out[f"truncated{frac}"] = _write(d / f"truncated{int(100 * frac)}.npz", raw[: int(frac * len(raw))])
    out["random"] = _write(d / "random.npz", np.random.default_rng(3).bytes(5000))
    out["text"] = _write(d / "text.npz", "not a zip file\n")
    out["zip_no_npy"] = d / "plain.zip.npz"
    with zipfile.ZipFile(out["zip_no_npy"], "w") as z:
        z.writestr("hello.txt", "hi")
    out["header_list"] = _npz(d / "header_list.npz", header=np.frombuffer(b"[1, 2]", np.uint8)
                              if kind == "model" else np.array("[1, 2]"))
    out["header_missing_keys"] = _npz(d / "header_keys.npz", header=np.frombuffer(b'{"format": "bodycorr-lmnet"}', np.uint8)
                                      if kind == "model" else np.array('{"format": "bodycorr-template"}'))
    out["header_not_json"] = _npz(d / "header_text.npz", header=np.frombuffer(b"{{{", np.uint8)
                                  if kind == "model" else np.array("{{{"))
    out["no_header"] = _npz(d / "no_header.npz", x=np.zeros(3))
    out["header_number"] = _npz(d / "header_number.npz", header=np.array(3.0))
    out["other_kind"] = TEMPLATE if kind == "model" else MODEL
    out["folder"] = d
    out["missing"] = d / "missing.npz"
    return out


def fake_result(root: Path) -> Path:
    """A valid-looking correspondence result folder for the demo scan (for ``transfer``/``view``): its
    report names the scan by absolute path (outside the folder), its fitted.ply is the template."""
    from bodycorr.assets import default_template
    from data_schema.result import Correspondence, write_result
    from data_schema.result_folder import writing
    from data_schema.scan import load_scan

    t = default_template()
    scan = load_scan(DEMO_SCAN)
    n, k = len(t.vertices), scan.n_vertices
    corr = Correspondence(
        fitted_vertices=t.vertices, template_faces=t.faces, template_to_scan_point=t.vertices,
        template_to_scan_face=np.zeros(n, np.int64), template_to_scan_distance=np.zeros(n),
        scan_to_template_face=np.zeros(k, np.int64), scan_to_template_bary=np.tile([1.0, 0.0, 0.0], (k, 1)),
        scan_to_template_distance=np.zeros(k), scan_source_ids=np.arange(k), units=scan.units,
        meta={"scan": str(DEMO_SCAN), "template": t.name})
    out = root / "result"
    with writing(out, "correspond") as tmp:
        write_result(tmp, corr, {"scan": str(DEMO_SCAN), "shape_distance": 0.0})
        trimesh.Trimesh(t.vertices / scan.scale, t.faces, process=False).export(tmp / "fitted.ply")
    return out


def build_corpus(root: Path) -> list[tuple[str, list]]:
    """Every (name, argv) of the corpus; files are written under ``root``."""
    root.mkdir(parents=True, exist_ok=True)
    cases: list[tuple[str, list]] = []
    scans = bad_scans(root)
    lms = bad_landmark_files(root)
    models = bad_npz_files(root, MODEL, "model")
    templates = bad_npz_files(root, TEMPLATE, "template")
    o = root / "o"
    a_file = _write(root / "a_file.txt", "keep me")
    user = root / "mydocs"
    _write(user / "important.txt", "keep me")
    _write(user / "sub" / "thesis.tex", "keep me too")

    for name, p in scans.items():
        cases.append((f"landmarks scan {name}", ["landmarks", p, "--out", o / "lm.json"]))
        cases.append((f"correspond scan {name}", ["correspond", p, "--out", o / "c"]))
        cases.append((f"fit scan {name}", ["fit", p, "--landmarks", DEMO_LANDMARKS, "--out", o / "f"]))
    for name, p in lms.items():
        cases.append((f"fit landmarks {name}", ["fit", DEMO_SCAN, "--landmarks", p, "--out", o / "f"]))
    for name, p in models.items():
        cases.append((f"landmarks model {name}", ["landmarks", DEMO_SCAN, "--model", p, "--out", o / "lm.json"]))
        cases.append((f"correspond model {name}", ["correspond", DEMO_SCAN, "--model", p, "--out", o / "c"]))
        cases.append((f"batch model {name}", ["batch", DEMO_SCAN, "--model", p, "--out", o / "b", "-q"]))
    for name, p in templates.items():
        cases.append((f"fit template {name}", ["fit", DEMO_SCAN, "--landmarks", DEMO_LANDMARKS, "--template", p,
                                               "--out", o / "f"]))
        cases.append((f"correspond template {name}", ["correspond", DEMO_SCAN, "--template", p, "--out", o / "c"]))
        cases.append((f"batch template {name}", ["batch", DEMO_SCAN, "--template", p, "--out", o / "b", "-q"]))
    # Scale and units.
    big = root / "scaled" / "km.ply"
    big.parent.mkdir(parents=True, exist_ok=True)
    m = trimesh.load(DEMO_SCAN, process=False)
    trimesh.Trimesh(m.vertices * 1000, m.faces, process=False).export(big)
    small = root / "scaled" / "mm_body.ply"
    trimesh.Trimesh(m.vertices * 0.001, m.faces, process=False).export(small)
    for cmd_args in (["landmarks", big, "--units", "m", "--out", o / "lm.json"],
                     ["landmarks", small, "--units", "m", "--out", o / "lm.json"],
                     ["correspond", big, "--units", "m", "--out", o / "c"],
                     ["fit", small, "--units", "m", "--landmarks", DEMO_LANDMARKS, "--out", o / "f"],
                     ["fit", DEMO_SCAN, "--units", "mm", "--landmarks", DEMO_LANDMARKS, "--out", o / "f"]):
        cases.append((f"units {cmd_args[0]} {Path(cmd_args[1]).name} {cmd_args[3]}", cmd_args))
    # Output paths.
    for cmd, extra, _flag in (("landmarks", [], o / "lm.json"), ("correspond", [], None),
                             ("fit", ["--landmarks", DEMO_LANDMARKS], None)):
        outs = {"a file": a_file, "under a file": a_file / "x", "user folder": user,
                "user folder overwrite": user, "name too long": root / ("z" * 300)}
        if cmd == "landmarks":
            outs = {"a folder": root, "under a file": a_file / "lm.json", "name too long": root / ("z" * 300 + ".json")}
        for what, path in outs.items():
            argv = [cmd, DEMO_SCAN, *extra, "--out", path] + (["--overwrite"] if "overwrite" in what else [])
            cases.append((f"{cmd} --out {what}", argv))
    # Arguments.
    arg_cases = {
        "landmarks units": ["landmarks", DEMO_SCAN, "--units", "furlong", "--out", o / "lm.json"],
        "correspond units": ["correspond", DEMO_SCAN, "--units", "parsec", "--out", o / "c"],
        "correspond max-options 0": ["correspond", DEMO_SCAN, "--max-options", "0", "--out", o / "c"],
        "correspond max-options 9": ["correspond", DEMO_SCAN, "--max-options", "9", "--out", o / "c"],
        "correspond max-options abc": ["correspond", DEMO_SCAN, "--max-options", "abc", "--out", o / "c"],
        "fit height reversed": ["fit", DEMO_SCAN, "--landmarks", DEMO_LANDMARKS, "--height", "2", "1", "--out", o / "f"],
        "fit height nan": ["fit", DEMO_SCAN, "--landmarks", DEMO_LANDMARKS, "--height", "nan", "2", "--out", o / "f"],
        "fit height negative": ["fit", DEMO_SCAN, "--landmarks", DEMO_LANDMARKS, "--height", "-1", "2", "--out", o / "f"],
        "fit max-rounds 0": ["fit", DEMO_SCAN, "--landmarks", DEMO_LANDMARKS, "--max-rounds", "0", "--out", o / "f"],
        "fit method": ["fit", DEMO_SCAN, "--landmarks", DEMO_LANDMARKS, "--method", "magic", "--out", o / "f"],
        "fit no landmarks": ["fit", DEMO_SCAN, "--out", o / "f"],
        "unknown command": ["frobnicate"],
        "unknown option": ["landmarks", DEMO_SCAN, "--out", o / "lm.json", "--frob"],
    }
    batch_args = {
        "out a file": ["--out", a_file], "out under a file": ["--out", a_file / "b"], "out user folder": ["--out", user],
        "option max_options=abc": ["--option", "max_options=abc"], "option max_options=99": ["--option", "max_options=99"],
        "option prune_ratio=x": ["--option", "prune_ratio=x"],
        "option prune_ratio=NaN": ["--option", "prune_ratio=NaN"], "option flag_distance=1e400": ["--option", "flag_distance=1e400"], "option repair_crossed_limbs=3": ["--option", "repair_crossed_limbs=3"],
        "option posture=[]": ["--option", "posture=[]"], "option no equals": ["--option", "max_options"],
        "option bad key": ["--option", "1x=2"], "option unknown": ["--option", "nosuch=1"],
        "option template": ["--option", "template=x"], "scheduler notaurl": ["--scheduler", "notaurl"],
        "scheduler http": ["--scheduler", "http://localhost:8786"], "scheduler no port": ["--scheduler", "tcp://localhost"],
        "scheduler bad port": ["--scheduler", "tcp://localhost:99999"], "scheduler empty": ["--scheduler", ""],
        "tls without scheduler": ["--tls-ca-file", a_file, "--tls-cert", a_file],
        "tls scheduler no certs": ["--scheduler", "tls://localhost:8786"],
        "tls missing ca": ["--scheduler", "tls://localhost:8786", "--tls-ca-file", root / "no.pem", "--tls-cert", a_file],
        "workers 0": ["--workers", "0"], "dask-local 0": ["--dask-local", "0"], "timeout -1": ["--timeout", "-1"],
        "units": ["--units", "lightyears"], "max-options 0": ["--max-options", "0"],
        "workers and scheduler": ["--workers", "2", "--scheduler", "tcp://localhost:8786"],
    }
    for name, extra in batch_args.items():
        out_given = "--out" in extra
        arg_cases[f"batch {name}"] = ["batch", DEMO_SCAN, *([] if out_given else ["--out", o / "b"]), *extra, "-q"]
    item_taken = root / "taken"
    _write(item_taken / "demo_scan" / "notes.txt", "keep me")
    (item_taken / "manifest.json").write_text(json.dumps({"format": "bodycorr-batch-manifest", "scans": []}))
    arg_cases["batch item folder taken"] = ["batch", DEMO_SCAN, "--out", item_taken, "--resume", "-q"]
    arg_cases["batch missing input"] = ["batch", root / "nothing.ply", "--out", o / "b", "-q"]
    arg_cases["batch empty folder"] = ["batch", root / "mydocs", "--out", o / "b", "-q"]
    arg_cases["batch no match"] = ["batch", str(root / "*.nomatch"), "--out", o / "b", "-q"]
    cases += list(arg_cases.items())
    # view
    view_dirs = {}
    for name, manifest in (("not_json", "{"), ("no_list", '{"format": "x"}'), ("number", "3"),
                           ("deep", "[" * 100000 + "]" * 100000), ("latin1", None)):
        vd = root / "view" / name
        if manifest is None:
            _write(vd / "manifest.json", b'{"scans": "caf\xe9"}')
        else:
            _write(vd / "manifest.json", manifest)
        view_dirs[f"manifest {name}"] = vd
    only_report = root / "view" / "only_report"
    _write(only_report / "report.json", json.dumps({"scan": "/etc/hostname"}))
    view_dirs["nothing to show"] = only_report
    view_dirs["empty folder"] = root / "view" / "empty"
    view_dirs["empty folder"].mkdir(parents=True, exist_ok=True)
    view_dirs["a file"] = a_file
    view_dirs["missing"] = root / "view" / "missing"
    for name, vd in view_dirs.items():
        cases.append((f"view {name}", ["view", vd, "--out", o / "v.html"]))
    result = fake_result(root)
    cases.append(("view max-faces 5", ["view", result, "--max-faces", "5", "--out", o / "v.html"]))
    cases.append(("view heat-max -1", ["view", result, "--heat-max", "-1", "--out", o / "v.html"]))
    cases.append(("view batch with --scan", ["view", item_taken, "--scan", DEMO_SCAN, "--out", o / "v.html"]))
    # transfer
    broken = {}
    for name, files in {"no npz": {"report.json": "{}"},
                        "npz truncated": {"correspondence.npz": (result / "correspondence.npz").read_bytes()[:300],
                                          "report.json": (result / "report.json").read_text()},
                        "report not json": {"correspondence.npz": (result / "correspondence.npz").read_bytes(),
                                            "report.json": "{"},
                        "report wrong format": {"correspondence.npz": (result / "correspondence.npz").read_bytes(),
                                                "report.json": json.dumps({"format": "x", "version": 1, "units": "m"})},
                        "report bad types": {"correspondence.npz": (result / "correspondence.npz").read_bytes(),
                                             "report.json": json.dumps({"format": "bodycorr-fit-report", "version": 1,
                                                                        "units": "m", "shape_distance": "far"})},
}.items():
        bd = root / "transfer" / name.replace(" ", "_")
        for fname, data in files.items():
            _write(bd / fname, data)
        broken[name] = bd
    for name, bd in broken.items():
        cases.append((f"transfer {name}", ["transfer", bd, "--colors", "checker", "--no-picture"]))
    n_t = len(np.load(TEMPLATE)["vertices"])
    npys = {"random bytes": _write(root / "npy" / "random.npy", np.random.default_rng(4).bytes(300)),
            "truncated": _write(root / "npy" / "trunc.npy", _npy_bytes(np.zeros((n_t, 3)))[:200]),
            "wrong shape": _write(root / "npy" / "shape.npy", _npy_bytes(np.zeros((n_t, 5)))),
            "too short": _write(root / "npy" / "short.npy", _npy_bytes(np.zeros((10, 3)))),
            "strings": _write(root / "npy" / "str.npy", _npy_bytes(np.array(["a", "b"]))),
            "nan": _write(root / "npy" / "nan.npy", _npy_bytes(np.full((n_t, 3), np.nan))),
            "pickled": _write(root / "npy" / "obj.npy", _npy_bytes(np.array([{}, 1], dtype=object), pickle=True)),
            "empty": _write(root / "npy" / "empty.npy", b""), "missing": root / "npy" / "missing.npy"}
    for name, p in npys.items():
        cases.append((f"transfer colors {name}", ["transfer", result, "--colors", p, "--no-picture"]))
        cases.append((f"transfer uv {name}", ["transfer", result, "--uv", p, "--no-picture"]))
    cases.append(("transfer colors txt", ["transfer", result, "--colors", a_file, "--no-picture"]))
    cases.append(("transfer colors broken ply", ["transfer", result, "--colors", scans["truncated0.3.ply"], "--no-picture"]))
    cases.append(("transfer nothing", ["transfer", result]))
    cases.append(("transfer missing dir", ["transfer", root / "nope", "--colors", "checker"]))
    cases.append(("transfer template other", ["transfer", result, "--colors", "checker", "--template", templates["truncated0.3"]]))
    fps = {"not json": "{", "list": "[]", "ids str": json.dumps({"vertex_ids": {"a": "x"}}),
           "ids float": json.dumps({"vertex_ids": {"a": 1.5}}), "ids huge": json.dumps({"vertex_ids": {"a": 10**30}}),
           "ids negative": json.dumps({"vertex_ids": {"a": -1}}), "ids range": json.dumps({"vertex_ids": {"a": 10**7}}),
           "points bad": json.dumps({"points": {"a": [1, 2]}}), "points str": json.dumps({"points": {"a": "x"}}),
           "points nan": '{"points": {"a": [NaN, 0, 0]}}', "deep": "[" * 100000 + "]" * 100000,
           "digits": '{"vertex_ids": {"a": ' + "9" * 401 + "}}", "neither": json.dumps({"x": 1})}
    for name, text in fps.items():
        p = _write(root / "fp" / f"{name.replace(' ', '_')}.json", text)
        cases.append((f"transfer feature points {name}", ["transfer", result, "--feature-points", p, "--no-picture"]))
    cases.append(("transfer feature points folder", ["transfer", result, "--feature-points", root / "fp", "--no-picture"]))
    return cases


def _npy_bytes(a: np.ndarray, pickle: bool = False) -> bytes:
    buf = io.BytesIO()
    np.save(buf, a, allow_pickle=pickle)
    return buf.getvalue()


# --------------------------------------------------------------------------------------------------
# Tests

@pytest.fixture(scope="module")
def corpus(tmp_path_factory):
    root = tmp_path_factory.mktemp("fuzz")
    return root, build_corpus(root)


def test_the_corpus_is_large_and_covers_every_command(corpus):
    _, cases = corpus
    assert len(cases) >= 300
    commands = {argv[0] for _, argv in cases}
    assert {"landmarks", "fit", "correspond", "batch", "view", "transfer"} <= commands


def test_every_malformed_case_is_one_line_and_exit_2(corpus):
    root, cases = corpus
    failures = []
    for name, argv in cases:
        ok, what = verdict(argv)
        if not ok:
            failures.append(f"{name}: {what}")
    assert not failures, f"{len(failures)} of {len(cases)} cases misbehaved:\n" + "\n".join(failures[:40])
    # The refusals came before any work: nothing was written, and the user's files are intact.
    assert not (root / "o").exists()
    assert (root / "mydocs" / "important.txt").read_text() == "keep me"
    assert (root / "mydocs" / "sub" / "thesis.tex").read_text() == "keep me too"
    assert (root / "taken" / "demo_scan" / "notes.txt").read_text() == "keep me"
    assert (root / "a_file.txt").read_text() == "keep me"


def test_reasons_name_what_is_wrong(corpus):
    root, _ = corpus
    scans = bad_scans(root / "again")
    expect = {"torus.ply": "ring", "oval_torus.obj": "ring", "spiky.obj": "spikes", "box.stl": "convex hull", "noise.ply": "scattered",
              "plane.off": "flat", "triangle.ply": "flat", "sphere.obj": "convex hull", "capsule.ply": "convex hull"}
    for name, word in expect.items():
        for cmd in ("landmarks", "correspond"):
            code, _, err = run_cli([cmd, scans[name], "--out", root / "o2" / "x.json"])
            assert code == 2 and word in err, (cmd, name, err)
    lms = bad_landmark_files(root / "again")
    code, _, err = run_cli(["fit", DEMO_SCAN, "--landmarks", lms["meters_labelled_cm"], "--out", root / "o2" / "f"])
    assert code == 2 and "in 'm' they would lie on the scan" in err, err


# Hypothesis: random inputs of each kind, each written to a fresh temporary file.

_JSON = st.recursive(st.none() | st.booleans() | st.integers() | st.floats(allow_nan=False) | st.text(max_size=8),
                     lambda inner: st.lists(inner, max_size=5) | st.dictionaries(st.text(max_size=8), inner, max_size=5),
                     max_leaves=30)
_FUZZ = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@_FUZZ
@given(data=st.binary(max_size=3000), suffix=st.sampled_from(FORMATS))
def test_random_bytes_as_a_scan(data, suffix):
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / f"scan{suffix}"
        p.write_bytes(data)
        ok, what = verdict(["landmarks", p, "--out", Path(d) / "lm.json"])
        assert ok, what


@_FUZZ
@given(doc=_JSON)
def test_random_json_as_a_landmark_file(doc):
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "lm.json"
        p.write_text(json.dumps(doc))
        ok, what = verdict(["fit", DEMO_SCAN, "--landmarks", p, "--out", Path(d) / "f"])
        assert ok, what


@_FUZZ
@given(points=st.dictionaries(st.sampled_from(["head", "crotch", "r_hand", "l_toe", "x"]),
                              st.lists(st.floats(allow_nan=True, allow_infinity=True) | st.integers(), max_size=4),
                              max_size=5),
       units=st.sampled_from(["m", "cm", "mm", "in", "km", ""]))
def test_random_points_in_a_landmark_file(points, units):
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "lm.json"
        p.write_text(json.dumps({"units": units, "landmarks": points}))
        ok, what = verdict(["fit", DEMO_SCAN, "--landmarks", p, "--out", Path(d) / "f"])
        assert ok, what


@_FUZZ
@given(key=st.sampled_from(["max_options", "prune_ratio", "posture", "repair_crossed_limbs", "flag_distance",
                            "nosuch", "units", "picture", "max-options", "1x", ""]),
       value=st.sampled_from(["abc", "[]", "{}", "null", "-1", "1e400", "true", '"x"', "99", "NaN", "3", "0.5"]))
def test_random_batch_options(key, value):
    from bodycorr.cli import build_parser
    from bodycorr.commands.batch import job_options, parse_options
    from data_schema.errors import InputError

    args = build_parser().parse_args(["batch", "x.ply", "--out", "o", "--option", f"{key}={value}"])
    try:
        opts = job_options(args, parse_options(args.option))
    except InputError as e:
        assert "\n" not in str(e)
    else:  # accepted: then it is a real setting with a value of the right type
        if key.replace("-", "_") in ("max_options", "prune_ratio", "flag_distance"):
            v = getattr(opts["options"], key.replace("-", "_"))
            assert isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)


@_FUZZ
@given(doc=_JSON)
def test_random_json_as_feature_points(doc, tmp_path_factory):
    root = tmp_path_factory.getbasetemp() / "fuzz_result"
    result = root / "result" if (root / "result").is_dir() else fake_result(root)
    with tempfile.TemporaryDirectory() as d:
        p = Path(d) / "fp.json"
        p.write_text(json.dumps(doc))
        code, _, err = run_cli(["transfer", result, "--feature-points", p, "--no-picture", "-q"])
        lines = [x for x in err.splitlines() if x.strip()]
        # Random JSON is almost never a valid feature-point file; when it is, the transfer works (0).
        assert "Traceback" not in err and (code == 0 or (code == 2 and len(lines) == 1)), err


if __name__ == "__main__":  # the corpus figures for benchmarks/RESULTS.md
    with tempfile.TemporaryDirectory() as d:
        cases = build_corpus(Path(d))
        by_cmd: dict[str, list[int]] = {}
        tracebacks = 0
        for name, argv in cases:
            code, _, err = run_cli(argv)
            ok = code == 2 and "Traceback" not in err and len([x for x in err.splitlines() if x.strip()]) == 1
            tracebacks += "Traceback" in err
            c = by_cmd.setdefault(str(argv[0]), [0, 0])
            c[0] += 1
            c[1] += ok
            if not ok:
                print("NOT REFUSED AS PROMISED:", name, code, err.strip()[-300:], file=sys.stderr)
        print(f"cases tried {len(cases)}, refused with exit 2 and one line {sum(c[1] for c in by_cmd.values())}, "
              f"tracebacks {tracebacks}")
        for cmd, (n, ok) in sorted(by_cmd.items()):
            print(f"  {cmd}: {n} tried, {ok} refused")
