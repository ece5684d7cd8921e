"""Benchmarks of ``bodycorr model``: a rest-posed body model against a posed one, on real and synthetic bodies.

Parts (all by default):

* ``faust``: the 50 FAUST ``remeshed_10k`` fits of a batch folder (``--faust``, default
  ``/tmp/eval_final/results``: ``bodycorr batch`` of ``correspond`` on tr_reg_000..049, landmark-free;
  subject = id // 10, posture = id % 10). Two models with every mode: each fit put into the rest posture
  (``bodycorr.measurements.rest``) and the fits as fitted. Compactness, generalisation
  (leave-one-subject-out), specificity (200 random bodies per k), posture leakage of the first 5 modes.
* ``synth``: bodies of ``bodycorr synth``'s shape sampler in the template's topology (not written by
  ``bodycorr synth``, which writes remeshed, degraded scans): (a) 200 subjects in their rest posture
  (the exact generating bodies), (b) 40 subjects x 5 random postures of the synth library, skinned,
  then put back into the rest posture by the same rest-posing as a fit (``rest_body`` with the
  template's rest body: no posture-and-shape coefficients exist for them), against the same bodies
  posed. How much of each generating parameter (gender, age, muscle, weight, proportions, race,
  stature) the first k coefficients predict (5-fold cross-validated R^2 of a linear map).

Writes ``--out``/body_model_<part>.json and, with ``--docs DIR``, the figures
``body_model_faust.png``, ``body_model_synth.png``, ``body_model_modes_rest.png`` and
``body_model_modes_posed.png``.

Usage::

    OMP_NUM_THREADS=1 nice -n 10 python benchmarks/bench_body_model.py [--parts faust,synth] [--out DIR]
        [--docs docs] [--faust BATCH_DIR]
"""
from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from bodycorr.body_model import (collect_results, compactness, generalisation, model_from_bodies,  # noqa: E402
                                 parameters_explained, posture_leakage, read_bodies, specificity,
                                 subject_direction_leakage)
from bodycorr.body_model.inputs import TrainingBodies  # noqa: E402
from bodycorr.body_model.learn import align_bodies, learn_model  # noqa: E402

GEN_KS = (0, 1, 2, 3, 4, 5, 6, 8, 10, 15, 20, 30, 39)
SPEC_KS = (1, 2, 3, 4, 5, 6, 8, 10, 15, 20)
LEAK_MODES = 5
SYNTH_SUBJECTS, SYNTH_POSTURES, SYNTH_EXACT = 40, 5, 200
PARAM_NAMES = ("gender", "age", "muscle", "weight", "proportions", "race_african", "race_asian", "stature_m")
R2_KS = (1, 2, 3, 4, 5, 6, 8, 10, 15, 20)


def measures(bodies: TrainingBodies, groups, gen_ks, rng, label: str, folds=None) -> dict:
    """Every measure of the model of ``bodies`` (all modes kept)."""
    t = time.time()
    model, aligned = model_from_bodies(bodies, n_components=len(bodies.ids) - 1)
    g = np.asarray(groups)
    folds_g = g if folds is None else np.asarray(folds)
    gen = generalisation(bodies.vertices, folds_g, [k for k in gen_ks if k <= len(bodies.ids) - 2])
    spec = specificity(model, aligned, [k for k in SPEC_KS if k <= model.n_components], rng)
    leak = posture_leakage(model.training_coefficients, g, LEAK_MODES)
    # the same spread in meters (coefficients times each mode's standard deviation): modes weighted by size
    leak_m = posture_leakage(model.training_coefficients * model.standard_deviations, g, LEAK_MODES)
    # along the subjects' own mean directions (at most subjects - 1 of them), independent of the modes
    leak_s = subject_direction_leakage(aligned, g)
    out = {"label": label, "n_bodies": len(bodies.ids), "n_subjects": len(set(g.tolist())),
           "compactness": [float(c) for c in compactness(model)],
           "mode_sd_rms_vertex_mm": [float(1000 * s / np.sqrt(model.n_vertices)) for s in model.standard_deviations],
           "generalisation": gen, "specificity": spec, "posture_leakage": leak,
           "posture_leakage_ratio_all_weighted": leak_m["ratio_all"], "subject_direction_leakage": leak_s,
           "seconds": round(time.time() - t, 1)}
    return out, model


def _print(m: dict) -> None:
    c = m["compactness"]
    g = m["generalisation"]
    s = m["specificity"]
    lk = m["posture_leakage"]
    print(f"--- {m['label']}: {m['n_bodies']} bodies, {m['n_subjects']} subjects ({m['seconds']} s)")
    print("  compactness k=1..6:", " ".join(f"{100 * x:.1f}%" for x in c[:6]),
          f"k=10: {100 * c[min(9, len(c) - 1)]:.1f}%")
    print("  generalisation (mm):", " ".join(f"k={k}:{1000 * e:.1f}" for k, e in zip(g["k"], g["mean_m"])))
    print("  specificity (mm):", " ".join(f"k={k}:{1000 * e:.1f}" for k, e in zip(s["k"], s["mean_m"])))
    print("  posture leakage, modes 1-5 (within / between sd):", " ".join(f"{r:.3f}" for r in lk["ratio"]),
          f"| all 5: {lk['ratio_all']:.3f}, weighted by mode size: {m['posture_leakage_ratio_all_weighted']:.3f}")
    ls = m["subject_direction_leakage"]
    print("  posture leakage along the subjects' mean directions:", " ".join(f"{r:.3f}" for r in ls["ratio"]),
          f"| together: {ls['ratio_all']:.3f}; singular values (m):",
          " ".join(f"{x:.2f}" for x in ls["singular_values"]))


def faust_part(args, rng) -> dict:
    items, left_out = collect_results([args.faust])
    groups = [int(r.id[-3:]) // 10 for r in items]
    res = {"data": str(args.faust), "left_out": left_out}
    models = {}
    for posture in ("rest", "posed"):
        t = time.time()
        bodies = read_bodies(items, posture=posture, left_out=left_out)
        print(f"read {len(bodies.ids)} {posture} bodies in {time.time() - t:.1f} s")
        assert bodies.ids == [r.id for r in items], "a fit was left out"
        res[posture], models[posture] = measures(bodies, groups, GEN_KS, rng, f"FAUST {posture}")
        res[posture]["read_seconds"] = round(time.time() - t, 1)
        _print(res[posture])
    if args.docs:
        from bodycorr.body_model.picture import draw_modes

        for posture in ("rest", "posed"):
            how = "rest-posed" if posture == "rest" else "as fitted (posed)"
            draw_modes(models[posture], Path(args.docs) / f"body_model_modes_{posture}.png", n_modes=3,
                       title=f"FAUST, 50 fits ({len(set(groups))} subjects x 10 postures), {how}: "
                             "mean, modes 1-3 at -3/+3 sd")
    return res


def _synth_bodies(seed: int):
    """(rest (S, n, 3), params (S, 8)) of SYNTH_EXACT subjects, and the 40 x 5 posed bodies with their
    skeleton parameters."""
    from bodycorr.synth import postures as pl
    from bodycorr.synth.population import _context, subject_shape
    from bodycorr.synth.posing import penetration, pose_without_intersection

    ctx = _context()
    tpl = ctx.template
    rest, params, joints = [], [], []
    for s in range(SYNTH_EXACT):
        p, h = subject_shape(ctx, seed, s)
        v, j = ctx.model.body(p)
        rest.append(v)
        joints.append(j)
        params.append([p.gender, p.age, p.muscle, p.weight, p.proportions, p.race[0], p.race[1], h])
    names = pl.posture_names()
    rng = np.random.default_rng([seed, 7])
    posed, skel, subj = [], [], []
    for s in range(SYNTH_SUBJECTS):
        depth = penetration(rest[s], tpl.faces, tpl.dominant_bone)
        for _ in range(SYNTH_POSTURES):
            posture = pl.POSTURES[names[int(rng.integers(len(names)))]]
            body, _, _ = pose_without_intersection(rest[s], joints[s], tpl, posture, rng,
                                                   yaw_deg=float(rng.uniform(-30, 30)), rest_depth=depth)
            posed.append(body.vertices)
            skel.append(body.params)
            subj.append(s)
    return tpl, np.array(rest), np.array(params), np.array(posed), np.array(skel), np.array(subj)


def synth_part(args, rng) -> dict:
    from bodycorr.measurements.rest import rest_body

    t = time.time()
    tpl, rest, params, posed, skel, subj = _synth_bodies(args.seed)
    print(f"made {len(rest)} synth subjects and {len(posed)} posed bodies in {time.time() - t:.1f} s")
    res = {"seed": args.seed, "parameters": list(PARAM_NAMES)}

    def tb(vertices, ids, posture):
        return TrainingBodies(vertices=vertices, ids=ids, items=[], template=tpl, left_out=[], posture=posture)

    # (a) the exact rest bodies of 200 subjects: generalisation over 10 folds of 20 subjects
    ids = [f"synth_subject_{s:03d}" for s in range(len(rest))]
    aligned, _ = align_bodies(rest)
    exact = learn_model(aligned, tpl.faces, n_components=len(rest) - 1)
    gen = generalisation(rest, np.arange(len(rest)) % 10, GEN_KS)
    spec = specificity(exact, aligned, SPEC_KS, rng)
    r2 = parameters_explained(exact.training_coefficients, params, R2_KS)
    res["exact"] = {"label": "synth, 200 subjects, exact rest bodies", "n_bodies": len(rest),
                    "compactness": [float(c) for c in compactness(exact)],
                    "mode_sd_rms_vertex_mm": [float(1000 * s / np.sqrt(exact.n_vertices))
                                              for s in exact.standard_deviations],
                    "generalisation": gen, "specificity": spec,
                    "r2": {"k": list(R2_KS), "per_parameter": {n: [float(x) for x in r2[:, i]]
                                                                for i, n in enumerate(PARAM_NAMES)}}}
    print(f"--- exact: compactness k=1..10 {[round(100 * c, 1) for c in compactness(exact)[:10]]}")
    print("  generalisation (mm):", " ".join(f"k={k}:{1000 * e:.2f}" for k, e in zip(gen["k"], gen["mean_m"])))
    print("  specificity (mm):", " ".join(f"k={k}:{1000 * e:.1f}" for k, e in zip(spec["k"], spec["mean_m"])))
    for i, n in enumerate(PARAM_NAMES):
        print(f"  R2 {n:13s}", " ".join(f"k={k}:{r2[j, i]:.2f}" for j, k in enumerate(R2_KS)))
    del ids

    # (b) 40 subjects x 5 postures, rest-posed as a fit would be, against posed
    t = time.time()
    rp = [rest_body(v, tpl, params=x).vertices for v, x in zip(posed, skel)]
    print(f"rest-posed {len(rp)} bodies in {time.time() - t:.1f} s")
    pids = [f"s{s:03d}_{i}" for i, s in enumerate(subj)]
    for posture, verts in (("rest", np.array(rp)), ("posed", posed)):
        m, model = measures(tb(verts, pids, posture), subj, GEN_KS, rng, f"synth 40x5 {posture}")
        # the generating parameters of each body's subject from its coefficients
        r2 = parameters_explained(model.training_coefficients, params[subj],
                                  [k for k in R2_KS if k <= model.n_components])
        m["r2"] = {"k": list(R2_KS),
                   "per_parameter": {n: [float(x) for x in r2[:, i]] for i, n in enumerate(PARAM_NAMES)}}
        res[posture] = m
        _print(m)
        print("  R2 (k=5 / 10):", ", ".join(f"{n} {r2[4, i]:.2f}/{r2[6, i]:.2f}" for i, n in enumerate(PARAM_NAMES)))
    # rest-posing error: each rest-posed body against its subject's true rest body (after Procrustes)
    from lmnet.alignment import procrustes

    err = []
    for v, s in zip(rp, subj):
        r, tr = procrustes(v, rest[s], scale=True)  # the rest body keeps the fitted skeleton's scale
        err.append(np.mean(np.linalg.norm(v @ r + tr - rest[s], axis=1)))
    res["rest_posing_error_mm"] = {"mean": float(1000 * np.mean(err)), "max": float(1000 * np.max(err))}
    print(f"rest-posing error (mean vertex distance to the true rest body, similarity-aligned): "
          f"mean {1000 * np.mean(err):.1f} mm, max {1000 * np.max(err):.1f} mm")
    return res


def plot(res: dict, part: str, path: Path) -> None:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    series = [("rest", "rest-posed", "C0"), ("posed", "as fitted (posed)", "C3")]
    if part == "synth":
        series.append(("exact", "200 subjects, exact rest bodies", "C2"))
    ncol = 5 if part == "synth" else 4
    fig = Figure(figsize=(4.2 * ncol, 3.8), dpi=100)
    FigureCanvasAgg(fig)
    axes = [fig.add_subplot(1, ncol, i + 1) for i in range(ncol)]
    for key, label, color in series:
        m = res.get(key)
        if not m:
            continue
        c = m["compactness"]
        axes[0].plot(range(1, min(len(c), 30) + 1), [100 * x for x in c[:30]], "o-", ms=3, color=color, label=label)
        g = m["generalisation"]
        axes[1].plot(g["k"], [1000 * x for x in g["mean_m"]], "o-", ms=3, color=color, label=label)
        s = m["specificity"]
        axes[2].plot(s["k"], [1000 * x for x in s["mean_m"]], "o-", ms=3, color=color, label=label)
        if "posture_leakage" in m:
            r = m["posture_leakage"]["ratio"]
            axes[3].bar(np.arange(1, len(r) + 1) + (0.2 if key == "posed" else -0.2), r, width=0.4, color=color,
                        label=label)
    axes[0].set(title="compactness", xlabel="modes k", ylabel="variance explained (%)")
    axes[1].set(title="generalisation (leave one subject out)", xlabel="modes k", ylabel="mean vertex error (mm)")
    axes[2].set(title="specificity (200 samples)", xlabel="modes k", ylabel="to nearest training body (mm)")
    axes[3].set(title="posture leakage", xlabel="mode", ylabel="within / between-subject sd", yscale="log")
    axes[3].axhline(0.1, color="k", lw=0.8, ls="--")
    axes[3].text(0.6, 0.11, "goal 0.1", fontsize=8)
    if part == "synth":
        r2 = res["exact"]["r2"]
        for n, vals in r2["per_parameter"].items():
            axes[4].plot(r2["k"][:len(vals)], vals, "o-", ms=3, label=n)
        axes[4].set(title="generating parameters (exact bodies)", xlabel="modes k", ylabel="cross-validated R²",
                    ylim=(-0.05, 1.02))
        axes[4].legend(fontsize=7)
    for ax in axes[:4]:
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7)
    fig.suptitle("FAUST, 50 landmark-free fits (5 subjects x 10 postures)" if part == "faust" else
                 "synthetic bodies: 40 subjects x 5 postures (rest-posed / posed) and 200 exact rest bodies",
                 fontsize=11)
    fig.tight_layout()
    fig.savefig(path, format="png", facecolor="white")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--parts", default="faust,synth")
    ap.add_argument("--faust", type=Path, default=Path("/tmp/eval_final/results"))
    ap.add_argument("--out", type=Path, default=Path("/tmp/bench_body_model"))
    ap.add_argument("--docs", type=Path, help="write the figures into this folder (e.g. docs)")
    ap.add_argument("--seed", type=int, default=1)
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    print(f"machine: {platform.machine()}, {platform.processor() or platform.platform()}, "
          f"python {platform.python_version()}")
    for part in args.parts.split(","):
        rng = np.random.default_rng([args.seed, 11])
        t = time.time()
        res = faust_part(args, rng) if part == "faust" else synth_part(args, rng)
        res["seconds"] = round(time.time() - t, 1)
        (args.out / f"body_model_{part}.json").write_text(json.dumps(res, indent=1))
        if args.docs:
            plot(res, part, Path(args.docs) / f"body_model_{part}.png")
        print(f"{part}: {res['seconds']} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
