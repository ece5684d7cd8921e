"""Time bodycorr.render on real-size meshes (goal: < 3 s for one panel of a ~20k-face mesh).

Run: ``OMP_NUM_THREADS=1 python benchmarks/bench_render.py [--repeat 3]``. Uses the default
template and, when present, ../shared/data (SCAPE mesh000 25k faces, TOSCA david0 105k faces).
Prints one line per case: faces, panels, best and median wall time.
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from bodycorr.assets import default_template  # noqa: E402
from bodycorr.commands.template import export_template  # noqa: E402
from bodycorr.render import MeshLayer, Panel, render_panels, rig_layers  # noqa: E402


def timed(fn, repeat):
    ts = []
    for _ in range(repeat):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return min(ts), statistics.median(ts)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    shared = Path(os.environ.get("BODYCORR_SHARED_DATA", REPO.parent / "shared" / "data"))
    t = default_template()
    out = Path(tempfile.mkdtemp())
    cases = [("template, bone colours + skeleton + landmarks", len(t.faces), 1,
              lambda: render_panels([Panel(rig_layers(t.vertices, t.faces, t.weights, t.joints, t.landmarks))],
                                    out / "a.png")),
             ("bodycorr template picture (4 panels) + ply + json", len(t.faces), 4,
              lambda: export_template(t, out / "t"))]
    import trimesh
    for rel in ("scape/mesh000.ply", "tosca/david0.ply"):
        p = shared / rel
        if p.is_file():
            m = trimesh.load(p, process=False)
            cases.append((rel, len(m.faces), 1,
                          lambda m=m: render_panels([Panel((MeshLayer(m.vertices, m.faces),), view=(0, 0))],
                                                    out / "b.png")))
    for name, nf, npan, fn in cases:
        best, med = timed(fn, args.repeat)
        print(f"{name}: {nf} faces, {npan} panel(s): best {best:.2f} s, median {med:.2f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
