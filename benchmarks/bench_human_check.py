"""The human check (``bodycorr/human.py``) on every real body of the shared data, on synthetic bodies
and on non-human shapes: its measures, its verdicts and its cost.

Usage::

    BODYCORR_SHARED_DATA=/work/shared/data OMP_NUM_THREADS=1 python benchmarks/bench_human_check.py \
        [--synth DIR]   # a 'bodycorr synth' database (its meshes/*.ply)
"""
from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from bodycorr.human import check_human, human_measures
from data_schema.errors import NotHumanError
from data_schema.scan import load_scan, scan_from_arrays


def non_human_shapes() -> dict:
    """Body-sized non-human shapes (meters), the ones issue 14 lists; also used by the tests."""
    import trimesh

    rng = np.random.default_rng(0)
    shapes = {
        "box": trimesh.creation.box((0.5, 1.7, 0.3)),
        "sphere": trimesh.creation.icosphere(4, radius=0.8),
        "torus": trimesh.creation.torus(0.6, 0.2, major_sections=96, minor_sections=48),
        "oval torus": trimesh.creation.torus(0.3, 0.1, major_sections=96, minor_sections=48),
        "capsule": trimesh.creation.capsule(height=1.4, radius=0.2, count=[48, 48]),
        "cylinder": trimesh.creation.cylinder(0.3, 1.7, sections=64),
        "plane": trimesh.Trimesh(*_grid(1.7, 0.6)),
    }
    shapes["oval torus"].vertices[:, 0] *= 2.2  # two ends that stand out like a head and feet
    ico = trimesh.creation.icosphere(4, radius=0.5)
    v = ico.vertices.copy()
    spikes = rng.choice(len(v), 60, replace=False)
    v[spikes] *= 1.8
    shapes["spiky sphere"] = trimesh.Trimesh(v, ico.faces, process=False)
    n = 3000
    shapes["noise"] = trimesh.Trimesh(rng.uniform(-0.8, 0.8, (n, 3)), rng.integers(0, n, (2 * n, 3)), process=False)
    shapes["single triangle"] = trimesh.Trimesh([[0, 0, 0], [1.7, 0, 0], [0, 1.7, 0]], [[0, 1, 2]], process=False)
    return shapes


def _grid(w: float, h: float, n: int = 40):
    x, y = np.meshgrid(np.linspace(0, w, n), np.linspace(0, h, n))
    v = np.c_[x.ravel(), y.ravel(), np.zeros(n * n)]
    i = np.arange(n * n).reshape(n, n)
    a, b, c, d = i[:-1, :-1].ravel(), i[:-1, 1:].ravel(), i[1:, :-1].ravel(), i[1:, 1:].ravel()
    return v, np.r_[np.c_[a, b, d], np.c_[a, d, c]]


def shared_bodies(root: Path) -> list[Path]:
    return sorted((root / "faust_dev" / "registrations").glob("*.ply")) + \
        sorted((root / "faust_dev" / "remeshed_10k").glob("*.ply")) + sorted((root / "scape").glob("*.ply")) + \
        sorted((root / "tosca").glob("*.ply"))


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--synth", type=Path, default=None)
    args = ap.parse_args()
    root = Path(os.environ.get("BODYCORR_SHARED_DATA", "../shared/data"))
    rows = []
    for p in shared_bodies(root) + (sorted((args.synth / "meshes").glob("*.ply")) if args.synth else []):
        scan = load_scan(p)
        t = time.perf_counter()
        try:
            check_human(scan)
            ok = True
        except NotHumanError as e:
            ok = False
            print("REFUSED", p, e)
        dt = time.perf_counter() - t
        m = human_measures(scan)
        group = p.parent.name if p.parent.name != "meshes" else "synth"
        rows.append((group, p.name, ok, dt, m, scan.n_vertices))
    print("| set | bodies | accepted | thickness min | edge ratio max | solidity max | ring hole max "
          "| extremities min-max | check s (mean / max) |")
    print("|---|---|---|---|---|---|---|---|---|")
    for g in dict.fromkeys(r[0] for r in rows):
        rs = [r for r in rows if r[0] == g]
        ms = [r[4] for r in rs]
        print(f"| {g} | {len(rs)} | {sum(r[2] for r in rs)} | {min(m.thickness_ratio for m in ms):.3f} | "
              f"{max(m.edge_ratio for m in ms):.4f} | {max(m.solidity for m in ms):.3f} | "
              f"{max(m.ring_hole for m in ms):.3f} | "
              f"{min(m.extremities for m in ms)}-{max(m.extremities for m in ms)} | "
              f"{np.mean([r[3] for r in rs]):.3f} / {max(r[3] for r in rs):.3f} |")
    print()
    print("| shape | measures | verdict |")
    print("|---|---|---|")
    for name, mesh in non_human_shapes().items():
        measures = {}
        try:
            scan = scan_from_arrays(mesh.vertices, mesh.faces, units="m", path=name)
            measures = human_measures(scan).as_dict()
            check_human(scan)
            verdict = "ACCEPTED"
        except Exception as e:  # noqa: BLE001 - the loader's or the check's refusal, reported in the table
            verdict = f"refused: {e}"
        print(f"| {name} | {measures} | {verdict} |")


if __name__ == "__main__":
    main()
