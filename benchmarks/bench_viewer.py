"""Size and build time of `bodycorr view` pages (goal: a 10k-vertex result under ~5 MB).

Result folders are made in a temporary directory from research meshes read in place from
../shared/data (never copied into the repository): the scan is the given mesh, the "shape fit" is
the FAUST registration (6890 vertices) or the scan decimated to the template's size (13k vertices),
moved 2 mm along its normals, and the "posture fit" the same moved 10 mm.

    python benchmarks/bench_viewer.py [--repeat 2] [--browser]
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
DATA = Path(os.environ.get("BODYCORR_SHARED_DATA", REPO.parent / "shared" / "data"))


def _fit_like(scan_path: Path, target_faces: int | None, fit_path: Path | None):
    import pymeshlab
    import trimesh

    if fit_path is not None:
        m = trimesh.load(fit_path, process=False)
        return np.asarray(m.vertices, float), np.asarray(m.faces)
    ms = pymeshlab.MeshSet()
    ms.load_new_mesh(str(scan_path))
    ms.meshing_decimation_quadric_edge_collapse(targetfacenum=target_faces)
    m = ms.current_mesh()
    return np.asarray(m.vertex_matrix(), float), np.asarray(m.face_matrix())


def make_case(folder: Path, scan_path: Path, units: str, fit_path: Path | None = None, target_faces: int = 26756):
    import json

    import trimesh

    folder.mkdir(parents=True, exist_ok=True)
    v, f = _fit_like(scan_path, target_faces, fit_path)
    n = trimesh.Trimesh(v, f, process=False).vertex_normals
    scale = {"m": 1.0, "cm": 100.0}[units]
    for name, mm in (("fitted.ply", 2.0), ("posture.ply", 10.0)):
        trimesh.Trimesh(v + n * mm / 1000 * scale, f, process=False).export(folder / name)
    (folder / "report.json").write_text(json.dumps({"scan": str(scan_path), "units": units}))
    return folder


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--repeat", type=int, default=2)
    ap.add_argument("--browser", action="store_true", help="also time opening each page in headless Chromium")
    args = ap.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")

    from bodycorr.viewer import read_result
    from bodycorr.viewer.page import write_result_page

    cases = [
        ("FAUST remeshed 10k, fit = registration", DATA / "faust_dev/remeshed_10k/tr_reg_000.ply", "m",
         DATA / "faust_dev/registrations/tr_reg_000.ply"),
        ("SCAPE mesh000, fit = scan decimated to 26.7k faces", DATA / "scape/mesh000.ply", "m", None),
        ("TOSCA david0 (cm, 105k faces: decimated for the page)", DATA / "tosca/david0.ply", "cm", None),
    ]
    print("| case | scan vertices | scan faces in page | page MB | build s (best / median) |")
    print("|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for label, scan, units, fit in cases:
            if not scan.is_file():
                print(f"| {label} | missing {scan} | | | |")
                continue
            d = make_case(Path(tmp) / scan.stem, scan, units, fit)
            times = []
            for _ in range(args.repeat):
                t = time.perf_counter()
                r = read_result(d)
                page = write_result_page(r, d / "view.html")
                times.append(time.perf_counter() - t)
            import json
            import re
            text = page.read_text()
            scene = json.loads(re.search(r'id="bodycorr-data">(.*?)</script>', text, flags=re.S).group(1))
            row = (f"| {label} | {len(r.scan.vertices)} | {scene['meshes']['scan']['n_faces']} | "
                   f"{page.stat().st_size / 1e6:.2f} | {min(times):.2f} / {statistics.median(times):.2f} |")
            if args.browser:
                from bodycorr.viewer.browser import load_page
                t = time.perf_counter()
                run = load_page(page)
                row += f" browser {time.perf_counter() - t:.1f} s, {run.title}"
            print(row)
    return 0


if __name__ == "__main__":
    sys.exit(main())
