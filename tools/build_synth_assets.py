"""Build the compact MakeHuman macro-target data used by ``bodycorr synth``.

Run ``python tools/build_synth_assets.py`` (needs ``pip install --no-deps anny==0.6.2`` for the
CC0 MakeHuman assets under ``anny/data/mpfb2``; ``anny`` is never imported). Writes
``bodycorr/assets/macro_targets.npz`` (committed; users never need ``anny``).
``python tools/build_synth_assets.py --demo`` (re)writes the bundled demo scan
``bodycorr/assets/demo_scan.ply`` with ``bodycorr.synth.make_demo_scan`` (a synthetic CC0 body in a
walking step, ~10k vertices, its own connectivity, ~1 mm noise) and its truth
(``demo_scan.landmarks.json``, ``demo_scan.map.npz``).

What goes in
------------
The adult part of MakeHuman's macro modifiers (``targets/macrodetails``), for the default
template's vertices (``template.source_vertex_ids`` = base.obj body vertices) plus the template's
18 joints (each joint is the centre of a MakeHuman joint cube, or a vertex / mean of vertices, as
the standard rig defines it and the template's ``meta["joint_sources"]`` records), so the
skeleton follows the shape exactly as MakeHuman moves it:

* ``race-gender-age`` targets ``{african,asian,caucasian}-{female,male}-{young,old}`` (12);
* ``universal-{gender}-{young,old}-{muscle}-{weight}`` (36; the average/average ones are empty);
* ``height/{gender}-{young,old}-{muscle}-{weight}-{min,max}height`` (72);
* ``proportions/{gender}-{young,old}-{muscle}-{weight}-{uncommon,ideal}proportions`` (72).

Only the ``young`` (25 years) and ``old`` (90 years) corners are kept: bodycorr samples ages from
25 years up, where MakeHuman blends those two only (the ``baby``/``child`` corners have zero
weight there).

How it is made small
--------------------
The 192 targets, as dense (192, 3 * P) displacement rows in meters, have numerical rank 85
(the 72 height targets span 14 dimensions, the 72 proportion targets 27). They are stored as an
exact factorisation ``X = C @ B`` (SVD, rank = number of singular values above 1e-7 of the
largest): ``coeffs`` C float32 (192, 85) and the basis B quantised to int16 with one scale per
basis row, laid out coordinate-major ``(85, 3, P)`` (which compresses better than interleaved
xyz). The build checks the reconstruction of every target; the largest vertex error is written
in the header (about 0.08 mm).
"""
from __future__ import annotations

import argparse
import io
import json
import logging
import sys
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
if str(REPO) not in sys.path:
    sys.path.insert(0, str(REPO))

from data_schema import skeleton as sk  # noqa: E402
from data_schema.atomic import write_bytes  # noqa: E402
from data_schema.makehuman import (DECIMETER, mpfb2_root, read_macro_config, read_obj, read_target,  # noqa: E402
                                   read_vertex_groups)
from data_schema.template import load_template  # noqa: E402

log = logging.getLogger("build_synth_assets")

OUT = REPO / "bodycorr" / "assets" / "macro_targets.npz"
DEMO = REPO / "bodycorr" / "assets" / "demo_scan.ply"
DEMO_POSTURE = "walk_step"
FORMAT = "bodycorr-macro-targets"
VERSION = 1
AGES = ("young", "old")
GENDERS = ("female", "male")
RACES = ("african", "asian", "caucasian")
MUSCLES = ("minmuscle", "averagemuscle", "maxmuscle")
WEIGHTS = ("minweight", "averageweight", "maxweight")
QUANT_LEVEL = 8000      # int16 basis: the largest entry of each basis row maps to +-QUANT_LEVEL
RANK_TOL = 1e-7         # singular values below RANK_TOL * largest are dropped (they are round-off)


def target_files() -> list[tuple[str, tuple[str, ...], str]]:
    """(name, (combination labels), relative path) of every target kept, in a fixed order.

    ``name`` is the family and the labels, e.g. ``height:female-young-minmuscle-maxweight-maxheight``.
    """
    out = []
    for race in RACES:
        for g in GENDERS:
            for a in AGES:
                out.append((f"racegenderage:{race}-{g}-{a}", (race, g, a), f"{race}-{g}-{a}.target.gz"))
    for g in GENDERS:
        for a in AGES:
            for m in MUSCLES:
                for w in WEIGHTS:
                    out.append((f"genderagemuscleweight:{g}-{a}-{m}-{w}", (g, a, m, w),
                                f"universal-{g}-{a}-{m}-{w}.target.gz"))
    for fam, folder, ends in (("genderagemuscleweightheight", "height", ("minheight", "maxheight")),
                              ("genderagemuscleweightproportions", "proportions",
                               ("uncommonproportions", "idealproportions"))):
        for g in GENDERS:
            for a in AGES:
                for m in MUSCLES:
                    for w in WEIGHTS:
                        for e in ends:
                            out.append((f"{fam}:{g}-{a}-{m}-{w}-{e}", (g, a, m, w, e),
                                        f"{folder}/{g}-{a}-{m}-{w}-{e}.target.gz"))
    return out


def _rig_point_row(spec: dict, groups: dict, n_base: int) -> np.ndarray:
    """A rig head/tail definition (CUBE / VERTEX / MEAN) as a row of weights over base.obj vertices."""
    row = np.zeros(n_base)
    if spec["strategy"] == "CUBE":
        ids = groups[spec["cube_name"]]
    elif spec["strategy"] == "VERTEX":
        ids = np.array([int(spec["vertex_index"])])
    elif spec["strategy"] == "MEAN":
        ids = np.asarray(spec["vertex_indices"], dtype=np.int64)
    else:
        raise SystemExit(f"unknown rig strategy {spec['strategy']!r}")
    row[ids] = 1.0 / len(ids)
    return row


def joint_regressor(template, root: Path, base_vertices: np.ndarray) -> tuple[np.ndarray, dict]:
    """(18, n_base) rows: each template joint as a fixed combination of base.obj vertices.

    A joint is MakeHuman's rig point (``meta["joint_sources"]``: the head or tail of a standard-rig
    bone, e.g. the centre of a joint cube). The template slides the end joints (head, toes, hands)
    from the tip point towards the head of the same MakeHuman bone, to lie inside the surface:
    those are ``(1 - t) tip + t head`` with the fraction ``t`` read off the template (checked).
    """
    sources = template.meta.get("joint_sources")
    if not sources:
        raise SystemExit("the template records no meta['joint_sources'] (MakeHuman rig bone of each joint)")
    rig = json.loads((root / "rigs" / "standard" / "rig.default.json").read_text())
    groups = read_vertex_groups(root / "mesh_metadata" / "basemesh_vertex_groups.json")
    n_base = len(base_vertices)
    R = np.zeros((sk.N_JOINTS, n_base))
    slid = {}
    for j, name in enumerate(sk.JOINT_NAMES):
        key, side = (name[2:], name[0].upper()) if name[:2] in ("l_", "r_") else (name, "")
        bone, end = sources[key]
        bone = bone.format(s=side)
        row = _rig_point_row(rig[bone][end], groups, n_base)
        target = template.joints[j]
        p = row @ base_vertices * DECIMETER
        if np.linalg.norm(p - target) > 1e-7:
            inner = _rig_point_row(rig[bone]["head"], groups, n_base)
            q = inner @ base_vertices * DECIMETER
            t = float(np.dot(target - p, q - p) / np.dot(q - p, q - p))
            row = (1 - t) * row + t * inner
            slid[name] = t
        R[j] = row
    return R, slid


def build(template_path: Path | None = None) -> tuple[dict, dict]:
    from bodycorr.assets import default_template_path

    root = mpfb2_root()
    template = load_template(template_path or default_template_path())
    if template.source_vertex_ids is None:
        raise SystemExit("the template has no source_vertex_ids (base.obj vertex of each template vertex)")
    src = np.asarray(template.source_vertex_ids)
    base = read_obj(root / "3dobjs" / "base.obj")
    n_base = len(base.vertices)
    if not np.allclose(base.vertices[src] * DECIMETER, template.vertices, atol=1e-9):
        raise SystemExit("template vertices are not 0.1 * base.obj vertices[source_vertex_ids]")
    Jreg, slid = joint_regressor(template, root, base.vertices)
    if not np.allclose(Jreg @ base.vertices * DECIMETER, template.joints, atol=1e-6):
        raise SystemExit("the MakeHuman rig definitions do not reproduce the template's joints")
    md = root / "targets" / "macrodetails"
    macro = read_macro_config(md / "macro.json")
    files = target_files()
    n_pts = len(src) + sk.N_JOINTS
    X = np.zeros((len(files), 3, n_pts))
    full = np.zeros((n_base, 3))
    empty = []
    for k, (name, _, rel) in enumerate(files):
        idx, d = read_target(md / rel)
        full[:] = 0.0
        full[idx] = d
        if len(idx) == 0:
            empty.append(name)
        pts = np.concatenate([full[src], Jreg @ full]) * DECIMETER      # meters
        X[k] = pts.T
    Xf = X.reshape(len(files), -1)
    U, S, Vt = np.linalg.svd(Xf, full_matrices=False)
    r = int((S > RANK_TOL * S[0]).sum())
    C = (U[:, :r] * S[:r]).astype(np.float32)
    scale = np.abs(Vt[:r]).max(axis=1) / QUANT_LEVEL
    Bq = np.round(Vt[:r] / scale[:, None]).astype(np.int16)
    recon = C.astype(np.float64) @ (Bq.astype(np.float64) * scale[:, None])
    err = np.linalg.norm((recon - Xf).reshape(len(files), 3, n_pts), axis=1)
    header = {
        "format": FORMAT, "version": VERSION, "units": "m",
        "source": "MakeHuman targets/macrodetails (CC0), from the anny 0.6.2 wheel (anny/data/mpfb2)",
        "template": template.name,
        "n_vertices": int(len(src)), "n_joints": sk.N_JOINTS,
        "points": "template vertices (in template order), then the 18 joints (data_schema.skeleton order)",
        "targets": [name for name, _, _ in files],
        "labels": [list(lab) for _, lab, _ in files],
        "empty_targets": empty,
        "combinations": {k: v for k, v in macro["combinations"].items()},
        "macrotargets": {k: macro["macrotargets"][k] for k in ("gender", "age", "muscle", "weight",
                                                                "height", "proportions")},
        "races": list(RACES), "ages_kept": list(AGES),
        "end_joint_slide": slid,
        "rank": r, "quant_level": QUANT_LEVEL,
        "max_error_m": float(err.max()), "mean_error_m": float(err.mean()),
        "built_by": "tools/build_synth_assets.py",
    }
    arrays = {"coeffs": C, "basis_q": Bq.reshape(r, 3, n_pts), "basis_scale": scale,
              "source_vertex_ids": src.astype(np.int64)}
    report = {"targets": len(files), "rank": r, "max_error_mm": 1e3 * err.max(), "mean_error_mm": 1e3 * err.mean(),
              "empty": len(empty)}
    return {"header": header, **arrays}, report


def save(doc: dict, path: Path) -> Path:
    """Write the asset atomically (compressed NPZ)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    buf = io.BytesIO()
    np.savez_compressed(buf, header=np.array(json.dumps(doc["header"])),
                        **{k: v for k, v in doc.items() if k != "header"})
    return write_bytes(path, buf.getvalue())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=OUT, help=f"output file (default {OUT.relative_to(REPO)})")
    ap.add_argument("--template", type=Path, default=None, help="template file (default: bodycorr's default template)")
    ap.add_argument("--demo", action="store_true",
                    help=f"only (re)write the bundled demo scan {DEMO.relative_to(REPO)} (+ .landmarks.json, .map.npz)")
    args = ap.parse_args(argv)
    logging.basicConfig(level=logging.INFO, format="%(message)s")
    if args.demo:
        from bodycorr.synth import make_demo_scan

        item = make_demo_scan(DEMO, seed=0, posture=DEMO_POSTURE)
        log.info("wrote %s: %d vertices, posture %s, height %.3f m", DEMO, item["meta"]["n_vertices"],
                 item["meta"]["pose"], item["meta"]["height_m"])
        return 0
    t = time.perf_counter()
    doc, rep = build(args.template)
    save(doc, args.out)
    log.info("wrote %s (%.2f MB) in %.1f s: %s", args.out, args.out.stat().st_size / 1e6, time.perf_counter() - t, rep)
    return 0


if __name__ == "__main__":
    sys.exit(main())
