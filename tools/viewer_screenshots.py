"""Make the viewer screenshots of docs/ (docs/viewer_scan.png, docs/viewer_batch.png) from CC0 bodies.

docs/viewer_scan.png: the bundled demo scan (bodycorr/assets/demo_scan.ply, CC0) fitted by
``bodycorr fit`` from its shipped landmarks, shown with them as ground truth.
docs/viewer_batch.png: the "scans" are the default template (MakeHuman, CC0) posed with its own
skeleton (a different pose per scan), remeshed isotropically (new connectivity) and given a smooth
belly bulge; each is fitted for real with ``bodycorr fit`` from its exact landmarks inside a real
``bodycorr.batch.run_batch`` (one more input is a broken file, recorded as failed), and its
"predicted" landmarks are the exact ones plus noise.

Nothing from the research data in ../shared/data is used, so the pictures may live in the repository.

    python tools/viewer_screenshots.py [--work /tmp/bodycorr-viewer-shots] [--docs docs]
Needs chromium (tools/install_chromium.sh). Takes about 3-4 minutes (5 fits).
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import numpy as np


def _quat(axis, deg):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    h = np.radians(deg) / 2
    return np.concatenate([[np.cos(h)], np.sin(h) * axis])


def make_scan(template, k: int, rng: np.random.Generator):
    """A posed, remeshed, bulged copy of the template; returns (vertices, faces, landmarks (14, 3))."""
    import pymeshlab

    from data_schema.skeleton import BONE_NAMES
    from fitting.skeleton import forward_kinematics, identity_params, quat_slice, skin

    params = identity_params()
    bone = {n: i for i, n in enumerate(BONE_NAMES)}
    # (right arm, left arm, right elbow, right thigh, left thigh forward, head turn) in degrees, per scan
    ra, la, re, rt, lt, hd = [(-35, -30, -20, 4, 0, -12), (15, 10, -30, 8, -12, 0), (-60, 12, -45, 0, -25, 10),
                              (20, -50, 0, 14, -6, 18), (-20, -20, -60, 6, -10, -6)][k % 5]
    params[quat_slice(bone["r_upper_arm"])] = _quat((0, 0, 1), ra)
    params[quat_slice(bone["l_upper_arm"])] = _quat((0, 0, 1), -la)
    params[quat_slice(bone["r_forearm"])] = _quat((0, 0, 1), re)
    params[quat_slice(bone["r_thigh"])] = _quat((0, 0, 1), -rt)
    params[quat_slice(bone["l_thigh"])] = _quat((1, 0, 0), lt)
    params[quat_slice(bone["head"])] = _quat((0, 1, 0), hd)
    G = forward_kinematics(params, template.joints)
    v = skin(template.vertices, template.weights, G)
    lm = v[template.landmark_ids]
    ms = pymeshlab.MeshSet()
    ms.add_mesh(pymeshlab.Mesh(vertex_matrix=v, face_matrix=template.faces.astype(np.int32)))
    ms.meshing_isotropic_explicit_remeshing(targetlen=pymeshlab.PureValue(0.015), iterations=3)
    m = ms.current_mesh()
    sv = np.asarray(m.vertex_matrix(), float)
    sf = np.asarray(m.face_matrix(), np.int64)
    # a smooth bulge on the belly (front, +z) so that the shape fit has something to do
    centre = np.array([0.0, 0.05, 0.12])
    w = np.exp(-np.sum((sv - centre) ** 2, axis=1) / (2 * 0.09 ** 2))
    sv = sv + (0.006 + 0.004 * k) * w[:, None] * np.array([0.0, 0.0, 1.0])
    return sv, sf, lm


def fit_job(scan_path, out_dir, **_):
    """Batch job: ``bodycorr fit`` from the scan's exact landmarks (``<scan>.gt.json``), then "predicted"
    landmarks = exact + noise; the scan named ``*_2`` is flagged (to show a flagged row)."""
    from bodycorr.cli import build_parser
    from data_schema.landmark_io import read_landmarks, write_landmarks

    scan_path, out_dir = Path(scan_path), Path(out_dir)
    gt = scan_path.with_suffix(".gt.json")
    # through the command's own parser, so that its defaults follow the command
    fit_args = build_parser().parse_args(["fit", str(scan_path), "--landmarks", str(gt), "--out", str(out_dir), "-q"])
    fit_args._run(fit_args)
    pts, _, _ = read_landmarks(gt)
    k = int(scan_path.stem.rsplit("_", 1)[1])
    rng = np.random.default_rng(k)
    write_landmarks(out_dir / "landmarks.json", pts + rng.normal(scale=0.006 * (1 + k), size=pts.shape), "m")
    report = json.loads((out_dir / "report.json").read_text())
    report["flagged"] = k == 2
    report["flags"] = ["left/right swap suspected (flag set by this demo script)"] if k == 2 else []
    report["confidence"] = round(0.95 - 0.1 * k, 2)
    (out_dir / "report.json").write_text(json.dumps(report, indent=1))
    return report


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", type=Path, default=Path("/tmp/bodycorr-viewer-shots"))
    ap.add_argument("--docs", type=Path, default=Path(__file__).resolve().parents[1] / "docs")
    ap.add_argument("--n", type=int, default=4, help="number of fitted scans (one broken input is added)")
    args = ap.parse_args(argv)

    import trimesh

    from bodycorr import batch as bbatch
    from bodycorr.assets import default_template
    from bodycorr.viewer import view_batch, view_result
    from bodycorr.viewer.browser import screenshot
    from data_schema.landmark_io import write_landmarks

    rng = np.random.default_rng(7)
    template = default_template()
    scans = args.work / "scans"
    scans.mkdir(parents=True, exist_ok=True)
    for k in range(args.n):
        scan_path = scans / f"cc0_body_{k}.ply"
        if not scan_path.is_file():
            sv, sf, lm = make_scan(template, k, rng)
            trimesh.Trimesh(sv, sf, process=False).export(scan_path)
            write_landmarks(scan_path.with_suffix(".gt.json"), lm, "m")
    (scans / "broken_input.ply").write_bytes(b"ply\nformat ascii 1.0\nelement vertex 3\nend_header\n1 2\n")
    batch = args.work / "batch"
    inputs = bbatch.collect_inputs(sorted(scans.glob("*.ply")))
    spec = bbatch.JobSpec(function=fit_job, setup=None, outputs=("report.json", "fitted.ply", "posture.ply"))
    bbatch.run_batch(inputs, batch, spec, workers=1, overwrite=True, progress=False)

    # the single-scan picture: the bundled demo scan, fitted by 'bodycorr fit' from its shipped landmarks
    # (until 'bodycorr demo' can run the whole pipeline, which needs the default landmark model)
    from bodycorr.assets import demo_scan_paths
    demo_scan, _ = demo_scan_paths()
    demo_lm = demo_scan.with_name(demo_scan.stem + ".landmarks.json")
    demo_out = args.work / "demo_fit"
    if not (demo_out / "report.json").is_file():
        subprocess.run([sys.executable, "-m", "bodycorr", "fit", str(demo_scan), "--landmarks", str(demo_lm),
                        "--out", str(demo_out), "-q"], check=True)
    page = view_result(demo_out, args.work / "scan_view.html", ground_truth=demo_lm)
    shot = screenshot(page, args.docs / "viewer_scan.png", size=(1400, 850), fragment="labels=1")
    index = view_batch(batch, args.work / "batch_view.html", quiet=True)
    shot2 = screenshot(index, args.docs / "viewer_batch.png", size=(1500, 850))
    print(f"{page} {page.stat().st_size / 1e6:.2f} MB -> {shot}")
    sizes = [p.stat().st_size / 1e6 for p in (args.work / "batch_view_scans").glob("*.html")]
    print(f"{index} {index.stat().st_size / 1e6:.3f} MB + {len(sizes)} per-scan pages of "
          f"{min(sizes):.2f}-{max(sizes):.2f} MB -> {shot2}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
