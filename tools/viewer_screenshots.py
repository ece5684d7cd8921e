"""Make the viewer screenshots of docs/ (docs/viewer_scan.png, docs/viewer_batch.png) from CC0 bodies.

Until ``bodycorr demo`` ships its scan, the "scans" here are the default template (MakeHuman, CC0)
posed with its own skeleton (arms and legs moved, a different pose per scan), remeshed
isotropically (new connectivity) and given a smooth belly bulge; each is then fitted for real with
``bodycorr fit`` from its exact landmarks, "predicted" landmarks are those plus noise, and a batch
manifest in ``bodycorr batch``'s format lists them (plus one failed input). Nothing from the
research data in ../shared/data is used, so the pictures may live in the repository.

    python tools/viewer_screenshots.py [--work /tmp/bodycorr-viewer-shots] [--docs docs]
Needs chromium (tools/install_chromium.sh). Takes about 3 minutes (5 fits).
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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", type=Path, default=Path("/tmp/bodycorr-viewer-shots"))
    ap.add_argument("--docs", type=Path, default=Path(__file__).resolve().parents[1] / "docs")
    ap.add_argument("--n", type=int, default=4, help="number of fitted scans (one failed entry is added)")
    args = ap.parse_args(argv)

    import trimesh

    from bodycorr.assets import default_template
    from bodycorr.viewer import view_batch, view_result
    from bodycorr.viewer.browser import screenshot
    from data_schema.landmark_io import write_landmarks

    rng = np.random.default_rng(7)
    template = default_template()
    batch = args.work / "batch"
    batch.mkdir(parents=True, exist_ok=True)
    entries = []
    for k in range(args.n):
        sid = f"cc0_body_{k}"
        out = batch / sid
        scan_path = args.work / f"{sid}.ply"
        gt_path = args.work / f"{sid}.gt.json"
        if not (out / "report.json").is_file():
            sv, sf, lm = make_scan(template, k, rng)
            trimesh.Trimesh(sv, sf, process=False).export(scan_path)
            write_landmarks(gt_path, lm, "m")
            subprocess.run([sys.executable, "-m", "bodycorr", "fit", str(scan_path), "--landmarks", str(gt_path),
                            "--out", str(out), "-q"], check=True)
            from data_schema.landmark_io import read_landmarks
            pts, _, _ = read_landmarks(gt_path)
            write_landmarks(out / "landmarks.json", pts + rng.normal(scale=0.006 * (1 + k), size=pts.shape), "m")
        rep = json.loads((out / "report.json").read_text())
        flagged = k == 2
        entries.append({"id": sid, "input": str(scan_path), "status": "done", "reason": None,
                        "shape_distance": rep["shape_distance"], "flagged": flagged,
                        "flags": ["left/right swap suspected (demo flag)"] if flagged else [],
                        "confidence": round(0.95 - 0.1 * k, 2), "time_s": rep.get("timings_s", {}).get("total")})
    entries.append({"id": "broken_input", "input": "scans/broken.ply", "status": "failed",
                    "reason": "scans/broken.ply: cannot be read as PLY (ValueError: bad header)", "flagged": False})
    (batch / "manifest.json").write_text(json.dumps({"format": "bodycorr-batch-manifest", "scans": entries}, indent=1))

    first = batch / "cc0_body_1"
    page = view_result(first, args.work / "scan_view.html", ground_truth=args.work / "cc0_body_1.gt.json")
    shot = screenshot(page, args.docs / "viewer_scan.png", size=(1400, 850), fragment="labels=1")
    index = view_batch(batch, args.work / "batch_view.html", quiet=True)
    shot2 = screenshot(index, args.docs / "viewer_batch.png", size=(1500, 850))
    print(f"{page} {page.stat().st_size / 1e6:.2f} MB -> {shot}")
    print(f"{index} {index.stat().st_size / 1e6:.3f} MB (+ per-scan pages) -> {shot2}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
