"""``bodycorr model``: a posture-free statistical body model from fitted scans (build, show, sample, project)."""
from __future__ import annotations

import json
import logging
import sys
from pathlib import Path

from ._outputs import check_target

NAME = "model"
HELP = "a statistical body model (PCA) of fitted scans, each put back into the rest posture: build/show/sample/project"
ORDER = 47
DESCRIPTION = """\
Learn a statistical shape model from fitted scans: every fitted body ('correspond' / 'fit' result
folders, or every finished scan of a 'batch' folder) is put back into the template's rest posture
(its skeleton refitted, its skinning inverted, as 'bodycorr measure' does), the bodies are aligned
by generalised Procrustes (rotation and translation; --scale also a uniform scale) and a PCA
(scikit-learn) of them is the model: a mean body and modes, coefficients in standard deviations.
Flagged results (likely failures) are left out unless --include-flagged; the model's header lists
the results used and those left out, with the reason.

  build RESULTS... --out MODEL.npz [--components K | --variance 0.98]   learn the model
  show MODEL [--out modes.png]     print the model's summary (JSON); draw the mean and modes at -3/+3 sd
  sample MODEL --n N --out DIR     N random bodies of the model as PLY (DIR/coefficients.json beside)
  project RESULT MODEL [--out FILE.json]   one fitted body's coefficients and residual (JSON)

The model file's format is in docs/formats.md (bodycorr-body-model, version 1).

examples:
  bodycorr model build batch_out/ --out bodies.npz
  bodycorr model show bodies.npz --out modes.png
  bodycorr model sample bodies.npz --n 10 --out samples/ --seed 1
  bodycorr model project batch_out/tr_reg_007 bodies.npz
"""

log = logging.getLogger(__name__)


def _verbosity(p) -> None:
    """-q / -v after the action too (SUPPRESS keeps one given before it)."""
    import argparse

    from ..cli import _add_verbosity

    _add_verbosity(p, argparse.SUPPRESS, argparse.SUPPRESS)


def add_arguments(p) -> None:
    import argparse

    sub = p.add_subparsers(dest="action", metavar="ACTION", title="actions")
    sub.required = True
    fmt = argparse.RawDescriptionHelpFormatter

    b = sub.add_parser("build", help="learn a model from result / batch folders", formatter_class=fmt,
                       description="Learn a body model from result folders and batch folders.")
    b.add_argument("results", nargs="+", metavar="RESULT", help="'correspond' / 'fit' result folders, 'batch' folders")
    b.add_argument("--out", required=True, metavar="MODEL.npz", help="the model file to write")
    k = b.add_mutually_exclusive_group()
    k.add_argument("--components", type=int, metavar="K", help="keep K modes (at most the number of bodies - 1)")
    k.add_argument("--variance", type=float, metavar="F",
                   help="keep the fewest modes that explain this share of the variance (default 0.98)")
    b.add_argument("--scale", action="store_true",
                   help="align the bodies with a uniform scale too (the model then holds proportions, not size)")
    b.add_argument("--posed", action="store_true",
                   help="learn from the fits as fitted, not put into the rest posture (posture then leaks into the "
                        "modes; for comparison)")
    b.add_argument("--include-flagged", action="store_true", help="also learn from results flagged as likely failures")
    b.add_argument("--template", metavar="PATH", help="the template of the fits, if not the default one")
    b.add_argument("--overwrite", action="store_true", help="replace --out if it is a body model bodycorr wrote")
    b.set_defaults(_action=_build)

    s = sub.add_parser("show", help="the model's summary; a picture of its mean and modes", formatter_class=fmt,
                       description="Print the model's summary (JSON) and, with --out, draw the mean body and each "
                                   "of the first modes at -3 and +3 standard deviations.")
    s.add_argument("model", metavar="MODEL", help="a model written by 'bodycorr model build'")
    s.add_argument("--out", metavar="modes.png", help="the picture to write")
    s.add_argument("--modes", type=int, default=3, metavar="K", help="modes drawn (default 3)")
    s.add_argument("--overwrite", action="store_true", help="replace --out if 'bodycorr model show' wrote it")
    s.set_defaults(_action=_show)

    m = sub.add_parser("sample", help="random bodies of the model as PLY files", formatter_class=fmt,
                       description="Write N random bodies of the model (coefficients drawn from N(0, 1)) as PLY "
                                   "files in meters, and their coefficients (coefficients.json).")
    m.add_argument("model", metavar="MODEL")
    m.add_argument("--n", type=int, required=True, metavar="N", help="number of bodies")
    m.add_argument("--out", required=True, metavar="DIR", help="a new (or empty) folder")
    m.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    m.add_argument("--components", type=int, metavar="K", help="use only the first K modes")
    m.set_defaults(_action=_sample)

    j = sub.add_parser("project", help="one fitted body's coefficients in the model (JSON)", formatter_class=fmt,
                       description='Print {"coefficients": [...], "residual_m": ...} for one result\'s fitted body: '
                                   "put into the model's posture, aligned to its mean, projected onto its modes. "
                                   "residual_m: the root-mean-square vertex distance the modes leave unexplained.")
    j.add_argument("result", metavar="RESULT", help="a 'correspond' / 'fit' result folder")
    j.add_argument("model", metavar="MODEL")
    j.add_argument("--out", metavar="FILE.json", help="write the JSON here instead of stdout")
    j.add_argument("--components", type=int, metavar="K", help="use only the first K modes")
    j.add_argument("--template", metavar="PATH", help="the template of the fit, if not the default one")
    j.add_argument("--overwrite", action="store_true", help="replace --out if 'bodycorr model project' wrote it")
    j.set_defaults(_action=_project)
    for parser in (b, s, m, j):
        _verbosity(parser)


def run(args) -> int:
    return int(args._action(args) or 0)


def _positive(value, option: str, low: int = 1):
    from data_schema.errors import InputError

    if value is not None and value < low:
        raise InputError(f"{option} must be at least {low}, got {value}")


def _load(path):
    from data_schema.body_model import load_body_model

    return load_body_model(path)


def _build(args) -> int:
    from data_schema.body_model import is_body_model_file, save_body_model
    from data_schema.errors import InputError

    from ..body_model import build_model

    _positive(args.components, "--components")
    if args.variance is not None and not 0.0 < args.variance <= 1.0:
        raise InputError(f"--variance must be in (0, 1], got {args.variance}")
    out = check_target(args.out, "--out", args.overwrite, is_body_model_file)
    model, bodies = build_model(args.results, posture="posed" if args.posed else "rest", scale=args.scale,
                                n_components=args.components, variance=args.variance,
                                include_flagged=args.include_flagged, template=args.template,
                                progress=args.progress)
    save_body_model(model, out)
    for e in bodies.left_out:
        log.warning("left out %s: %s", e["id"], e["reason"])
    if not args.quiet:
        share = float(model.explained_variance_ratio.sum()) if model.n_components else 0.0
        print(f"{out}: {model.n_components} modes explain {100 * share:.1f}% of the variance of {len(bodies.ids)} "
              f"{bodies.posture}-posture bodies; {len(bodies.left_out)} results left out"
              + (" (see the warnings)" if bodies.left_out else ""))
    return 0


def _summary(model, path) -> dict:
    h = model.header()
    keep = ("format", "version", "template", "n_vertices", "n_components", "posture", "alignment",
            "explained_variance_ratio", "total_variance", "n_training", "created", "source")
    doc = {k: h[k] for k in keep if k in h}
    doc["model"] = str(path)
    doc["explained_variance_total"] = float(model.explained_variance_ratio.sum()) if model.n_components else 0.0
    doc["mode_sd_rms_vertex_m"] = [float(s) for s in model.standard_deviations / model.n_vertices ** 0.5]
    doc["training"] = [t.get("id") for t in h.get("training", [])]
    doc["left_out"] = h.get("left_out", [])
    return doc


def _show(args) -> int:
    from ..body_model.picture import draw_modes, is_modes_picture

    _positive(args.modes, "--modes")
    out = check_target(args.out, "--out", args.overwrite, is_modes_picture) if args.out else None
    model = _load(args.model)
    if not args.quiet or out is None:
        sys.stdout.write(json.dumps(_summary(model, args.model), indent=1) + "\n")
    if out is not None:
        draw_modes(model, out, n_modes=args.modes)
        log.info("wrote %s", out)
    return 0


def _sample(args) -> int:
    import numpy as np

    from data_schema.atomic import write_json
    from data_schema.errors import InputError
    from data_schema.result_folder import check_output_folder, writing

    from ..synth.writer import save_ply

    _positive(args.n, "--n")
    _positive(args.components, "--components")
    check_output_folder(args.out)
    model = _load(args.model)
    if args.components is not None and args.components > model.n_components:
        raise InputError(f"--components {args.components}: the model has {model.n_components} modes")
    if model.n_components == 0:
        raise InputError("the model has no modes to sample", path=args.model)
    bodies, beta = model.sample(args.n, np.random.default_rng(args.seed), args.components)
    width = max(3, len(str(args.n - 1)))
    names = [f"sample_{i:0{width}d}.ply" for i in range(args.n)]
    with writing(args.out, "model-samples") as tmp:
        for name, v in zip(names, bodies):
            save_ply(Path(tmp) / name, v, model.faces)
        write_json(Path(tmp) / "coefficients.json",
                   {"format": "bodycorr-model-samples", "version": 1, "model": str(args.model), "units": "m",
                    "seed": args.seed, "samples": {n: [round(float(x), 6) for x in b] for n, b in zip(names, beta)}})
    if not args.quiet:
        print(f"wrote {args.n} bodies: {args.out}")
    return 0


def _is_projection_file(path) -> bool:
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return False
    return isinstance(doc, dict) and doc.get("format") == "bodycorr-model-projection"


def _project(args) -> int:
    from data_schema.atomic import write_json
    from data_schema.errors import InputError

    from ..body_model import project_result

    _positive(args.components, "--components")
    out = check_target(args.out, "--out", args.overwrite, _is_projection_file) if args.out else None
    model = _load(args.model)
    if args.components is not None and args.components > model.n_components:
        raise InputError(f"--components {args.components}: the model has {model.n_components} modes")
    p = project_result(args.result, model, template=args.template, n_components=args.components)
    doc = {"format": "bodycorr-model-projection", "version": 1, "result": str(args.result), "model": str(args.model),
           "posture": model.meta.get("posture", "rest"), "units": "m",
           "coefficients": [round(float(c), 6) for c in p.coefficients], "residual_m": round(p.residual_m, 6)}
    if out is None:
        sys.stdout.write(json.dumps(doc) + "\n")
    else:
        write_json(out, doc)
        log.info("wrote %s", out)
    return 0
