"""Where the rest-posed bodies of one person still differ across postures (issues 17 and 18).

For the 50 FAUST ``remeshed_10k`` fits of a results folder (``tr_reg_000`` .. ``tr_reg_049``: subject =
id // 10, posture = id % 10), every fit is put into the template's rest posture
(``bodycorr.measurements.rest``, the rest-posing of ``measure`` and ``model``) and the 50 rest bodies are
aligned by generalised Procrustes without scale (the body model's alignment). Then, per template vertex:

* the **within-subject sd**: the pooled root-mean-square distance of each rest body's vertex from its
  subject's mean (degrees of freedom N - subjects), meters;
* the **between-subject sd**: the root-mean-square distance of the subjects' mean vertices from the
  overall mean (degrees of freedom subjects - 1);

and the same per body part (the vertices' dominant bone) and per posture (the mean over subjects of
each rest body's vertex distance from its subject's mean, per part).

**What a perfect fit would leave**, ``--registrations``: the FAUST registrations (one topology for all
50, the dataset's own alignment of each scan) carried into the template's topology: each vertex of the
fit of a subject's standing posture (pose 0) is given its closest point on that posture's registration
(a face and barycentric weights), and the same face and weights on the subject's other 9 registrations
make a template-topology body that lies exactly on each scan's registration with the registrations'
correspondence. Rest-posed with the same code (skeleton refitted from each fit's stored posture, on the
shape-space body of its coefficients), it shows what rest-posing leaves of a fit that is perfect: the
body's own posture-dependent shape (soft tissue that linear blend skinning does not undo) plus the
rest-posing's own errors, without the fit's.

Writes ``--json`` (per part and per posture, and the per-vertex arrays to ``--cache``) and, with
``--png DIR``, pictures of the per-vertex within-subject sd on the mean rest body.

Usage::

    OMP_NUM_THREADS=1 nice -n 10 python benchmarks/bench_rest_variation.py RESULTS [--registrations]
        [--cache DIR] [--png DIR] [--json OUT.json] [--rest-options JSON]
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

N_SUBJECTS, N_POSTURES = 5, 10
#: The colour scale of the pictures tops out at this within-subject sd (meters).
PNG_MAX_SD = 0.02
#: Body parts reported: the 17 bones, by their dominant-bone vertices.


def faust_ids() -> list[str]:
    return [f"tr_reg_{k:03d}" for k in range(N_SUBJECTS * N_POSTURES)]


def read_fits(results: Path):
    """(fitted (50, n, 3) meters, reports, template) of the 50 FAUST fits under ``results``."""
    from bodycorr.measurements.rest import read_fit

    fitted, reports, tmpl = [], [], None
    for sid in faust_ids():
        v, tmpl, report = read_fit(results / sid)
        fitted.append(v)
        reports.append(report)
    return np.stack(fitted), reports, tmpl


def perfect_posed_bodies(fitted: np.ndarray, shared: Path) -> tuple[np.ndarray, np.ndarray]:
    """The registrations in the template's topology (see the module docstring).

    Parameters
    ----------
    fitted : (50, n, 3) the fits (meters, the scans' frame; FAUST registrations share it).
    shared : the shared data folder.

    Returns
    -------
    bodies : (50, n, 3) the registration of each scan, sampled at the template vertices' points
        defined on its subject's pose 0.
    gap : (5,) per subject, the mean distance (m) of the pose-0 fit from its registration (how well
        the pose-0 fit lies on the registration the points are defined on).
    """
    import trimesh

    from fitting.surface import SurfaceQuery

    out = np.zeros_like(fitted)
    gap = np.zeros(N_SUBJECTS)
    for s in range(N_SUBJECTS):
        regs = [trimesh.load(shared / "faust_dev" / "registrations" / f"tr_reg_{10 * s + p:03d}.ply", process=False)
                for p in range(N_POSTURES)]
        f = np.asarray(regs[0].faces, np.int64)
        hits = SurfaceQuery(np.asarray(regs[0].vertices, float), f).closest(fitted[10 * s])
        gap[s] = float(hits.distances.mean())
        corners = f[hits.faces]
        for p, m in enumerate(regs):
            out[10 * s + p] = np.einsum("kj,kjd->kd", hits.bary, np.asarray(m.vertices, float)[corners])
    return out, gap


def rest_bodies(posed: np.ndarray, reports, tmpl, options: dict | None = None) -> tuple[np.ndarray, list]:
    """Each posed body (template topology, meters) rest-posed with its fit's report (stored posture as
    the skeleton's start, shape-space coefficients for the rest body), ``options`` passed to
    :func:`bodycorr.measurements.rest.rest_body`."""
    from bodycorr.measurements.rest import rest_body

    verts, info = [], []
    for v, report in zip(posed, reports):
        ps = report.get("posture_shape") or {}
        body = rest_body(v, tmpl, params=np.asarray(report["params"], float), coefficients=ps.get("coefficients"),
                         **(options or {}))
        verts.append(body.vertices)
        info.append(body.info)
    return np.stack(verts), info


def spread(aligned: np.ndarray, groups: np.ndarray) -> dict:
    """Per vertex: within-subject sd, between-subject sd (meters), and each body's distance from its
    subject's mean (see the module docstring)."""
    labels = sorted(set(groups.tolist()))
    means = np.stack([aligned[groups == g].mean(axis=0) for g in labels])
    dev = aligned - means[np.searchsorted(labels, groups)]
    dist = np.linalg.norm(dev, axis=2)                              # (N, n)
    within = np.sqrt(np.sum(dist ** 2, axis=0) / (len(aligned) - len(labels)))
    between = np.sqrt(np.sum(np.linalg.norm(means - means.mean(axis=0), axis=2) ** 2, axis=0) / (len(labels) - 1))
    return {"within": within, "between": between, "dist": dist}


def part_table(sp: dict, parts: np.ndarray, postures: np.ndarray) -> dict:
    """Per body part: rms within and between sd (mm), and per posture the mean distance from the
    subject's mean (mm) over the part's vertices and the subjects."""
    from data_schema.skeleton import BONE_NAMES

    rows = {}
    for b, name in enumerate(BONE_NAMES):
        sel = parts == b
        if not sel.any():
            continue
        rows[name] = {"vertices": int(sel.sum()),
                      "within_mm": round(1000 * float(np.sqrt(np.mean(sp["within"][sel] ** 2))), 2),
                      "between_mm": round(1000 * float(np.sqrt(np.mean(sp["between"][sel] ** 2))), 2),
                      "per_posture_mm": [round(1000 * float(sp["dist"][postures == p][:, sel].mean()), 2)
                                         for p in range(N_POSTURES)]}
    rows["all"] = {"vertices": len(parts), "within_mm": round(1000 * float(np.sqrt(np.mean(sp["within"] ** 2))), 2),
                   "between_mm": round(1000 * float(np.sqrt(np.mean(sp["between"] ** 2))), 2),
                   "per_posture_mm": [round(1000 * float(sp["dist"][postures == p].mean()), 2)
                                      for p in range(N_POSTURES)]}
    return rows


def draw(path: Path, mean: np.ndarray, faces: np.ndarray, values: dict, title: str) -> None:
    """The mean rest body coloured by each of ``values`` ({label: (n,) meters}), front and back."""
    from matplotlib import colormaps

    from bodycorr.render import MeshLayer, Panel, render_panels

    cmap = colormaps["viridis"]
    panels = []
    for label, v in values.items():
        col = cmap(np.clip(np.asarray(v) / PNG_MAX_SD, 0, 1))[:, :3]
        for view in ("front", "back"):
            panels.append(Panel((MeshLayer(mean, faces, color=col),), title=f"{label}, {view}", view=view))
    render_panels(panels, path, panel_size=(3, 5), title=f"{title}\ncolour: 0 (purple) .. "
                  f"{1000 * PNG_MAX_SD:.0f} mm (yellow) and above")


def print_table(rows: dict, label: str) -> None:
    print(f"--- {label}: per part, within / between sd (mm); per posture 0-9 mean distance from the "
          "subject's mean (mm)")
    for name, r in rows.items():
        print(f"  {name:12s} {r['within_mm']:6.1f} / {r['between_mm']:6.1f}   "
              + " ".join(f"{x:5.1f}" for x in r["per_posture_mm"]))


def main(argv=None) -> int:
    from bodycorr.body_model.learn import align_bodies

    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("results", type=Path)
    ap.add_argument("--registrations", action="store_true", help="also the registrations carried into the "
                    "template's topology (what a perfect fit would leave)")
    ap.add_argument("--cache", type=Path, help="write the rest bodies and per-vertex arrays here (npz)")
    ap.add_argument("--png", type=Path, help="write the pictures into this folder")
    ap.add_argument("--json", type=Path)
    ap.add_argument("--rest-options", default="{}", help="JSON keywords of bodycorr.measurements.rest.rest_body")
    ap.add_argument("--label", default="main")
    ap.add_argument("--shared", type=Path,
                    default=Path(os.environ.get("BODYCORR_SHARED_DATA", REPO.parent / "shared" / "data")))
    args = ap.parse_args(argv)
    options = json.loads(args.rest_options)

    t = time.time()
    fitted, reports, tmpl = read_fits(args.results)
    groups = np.repeat(np.arange(N_SUBJECTS), N_POSTURES)
    postures = np.tile(np.arange(N_POSTURES), N_SUBJECTS)
    parts = np.asarray(tmpl.dominant_bone)
    sets = {"fits": fitted}
    res = {"data": str(args.results), "rest_options": options, "label": args.label}
    if args.registrations:
        sets["registrations"], gap = perfect_posed_bodies(fitted, args.shared)
        res["pose0_fit_to_registration_mm"] = [round(1000 * g, 2) for g in gap]
        print("pose-0 fit to its registration (mean, mm):", res["pose0_fit_to_registration_mm"])
    arrays = {}
    for name, posed in sets.items():
        rest, info = rest_bodies(posed, reports, tmpl, options)
        aligned, mean = align_bodies(rest)
        sp = spread(aligned, groups)
        res[name] = part_table(sp, parts, postures)
        res[name + "_skeleton_rms_mm"] = [round(1000 * i["skeleton_rms_m"], 2) for i in info]
        print_table(res[name], f"{name} ({args.label}), rest-posed")
        arrays.update({f"{name}_rest": rest, f"{name}_aligned": aligned, f"{name}_within": sp["within"],
                       f"{name}_between": sp["between"], f"{name}_dist": sp["dist"], f"{name}_mean": mean})
        # the posed bodies' own spread, for scale (aligned the same way)
        if name == "registrations":
            pa, _ = align_bodies(posed)
            res["registrations_posed"] = part_table(spread(pa, groups), parts, postures)
    if "registrations" in sets:
        # what the fit adds: the spread of (fit - registration) after each was aligned with its own set
        d = arrays["fits_aligned"] - arrays["registrations_aligned"]
        sp = spread(d, groups)
        arrays["fit_minus_registration_within"] = sp["within"]
        res["fit_minus_registration"] = part_table(sp, parts, postures)
        print_table(res["fit_minus_registration"], "fit - registration, both rest-posed")
    res["seconds"] = round(time.time() - t, 1)
    print(f"{res['seconds']} s")
    if args.cache:
        args.cache.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(args.cache, **arrays)
    if args.json:
        args.json.write_text(json.dumps(res, indent=1))
    if args.png:
        args.png.mkdir(parents=True, exist_ok=True)
        faces = np.asarray(tmpl.faces)
        values = {"within-subject sd": arrays["fits_within"], "between-subject sd": arrays["fits_between"]}
        if "registrations" in sets:
            values["registrations, within"] = arrays["registrations_within"]
            values["fit - registration, within"] = arrays["fit_minus_registration_within"]
        draw(args.png / f"rest_variation_{args.label}.png", arrays["fits_mean"], faces, values,
             f"FAUST, 50 fits rest-posed ({args.label}): per vertex sd across each subject's 10 postures")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
