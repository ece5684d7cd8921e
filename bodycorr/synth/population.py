"""The synthetic population: plan the items, make each one, write a landmark database.

Determinism: the plan (which subject, which posture) depends only on ``(seed, n, variation)``;
a subject's shape only on ``(seed, subject)``; everything else of an item only on
``(seed, item index)``, through ``numpy.random.default_rng([seed, stream, index])``. Items are
therefore identical whether they are made in one process or in several, in any order, and the
files are written byte-deterministically (:mod:`bodycorr.synth.writer`).

The three ``variation`` modes mirror the reference paper's Section 7.1 training sets:

* ``shape``: every item a different subject, in one of a few standard standing postures
  (A-pose, scanner stance, arms down, attention, wide stance, T-pose), lightly perturbed;
* ``posture``: 7 subjects (fewer if ``n < 7``), postures cycling through the whole library;
* ``both``: about 43 subjects per 200 items (at least 7, or ``n`` if fewer), postures cycling
  through the library.
"""
from __future__ import annotations

import functools
import logging
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from data_schema.landmarks import LANDMARK_NAMES

from . import postures as pl
from .degrade import degrade, template_regions
from .geometry import MeshProjector
from .posing import penetration, pose_without_intersection
from .shape import ShapeModel
from .writer import save_npz, save_ply

log = logging.getLogger(__name__)

VARIATIONS = ("shape", "posture", "both")
STANDARD_POSTURES = ("a_pose", "scan_pose", "arms_down", "attention", "wide_stance", "t_pose")
GENERATOR = "bodycorr synth"
GENERATOR_VERSION = 1
_STREAM_PLAN, _STREAM_SUBJECT, _STREAM_ITEM = 11, 12, 13
#: The reference paper's training sets: 'posture' has this many subjects, 'both' about
#: ``BOTH_SUBJECTS_PER_SCAN`` subjects per scan (43 per 200), at least as many as 'posture'.
POSTURE_SUBJECTS = 7
BOTH_SUBJECTS_PER_SCAN = 43 / 200
#: Largest turn (degrees) of a body about the vertical axis, drawn uniformly in +- this.
MAX_YAW_DEG = 30.0
#: The demo scan's vertex count is drawn within this share of the one asked for.
DEMO_VERTEX_TOLERANCE = 0.03


@dataclass(frozen=True)
class ItemSpec:
    """What one item is: its position, id, subject number and posture name."""

    index: int
    id: str
    subject: int
    posture: str
    perturbation: float


def plan(n: int, seed: int, variation: str = "both") -> list[ItemSpec]:
    """The items of a population of ``n`` (see the module docstring for the variations)."""
    if variation not in VARIATIONS:
        raise ValueError(f"variation must be one of {VARIATIONS}, got {variation!r}")
    if n < 1:
        raise ValueError("n must be at least 1")
    rng = np.random.default_rng([seed, _STREAM_PLAN])
    names = pl.posture_names()
    if variation == "shape":
        subjects = np.arange(n)
        base = list(STANDARD_POSTURES)
        postures = [base[i % len(base)] for i in rng.permutation(n)]
        scale = 0.5
    else:
        n_subj = min(POSTURE_SUBJECTS, n)
        if variation == "both":
            n_subj = max(n_subj, int(round(n * BOTH_SUBJECTS_PER_SCAN)))
        order = list(rng.permutation(len(names)))
        postures = [names[order[i % len(names)]] for i in range(n)]
        subjects = np.concatenate([np.arange(n_subj), rng.integers(0, n_subj, max(0, n - n_subj))])[:n]
        subjects = subjects[rng.permutation(n)]
        scale = 1.0
    width = max(4, len(str(n - 1)))
    return [ItemSpec(i, f"synth_{i:0{width}d}", int(subjects[i]), postures[i], scale) for i in range(n)]


@dataclass(frozen=True)
class Context:
    """What every item needs: template, shape model, hole regions, rest-pose data (one per process)."""

    template: object
    model: ShapeModel
    regions: dict


@functools.lru_cache(maxsize=2)
def _context(asset_path: str | None = None, template_path: str | None = None) -> Context:
    from bodycorr.assets import default_template
    from data_schema.template import load_template

    template = load_template(template_path) if template_path else default_template()
    model = ShapeModel(asset_path, template)
    return Context(template, model, template_regions(template))


def subject_shape(ctx: Context, seed: int, subject: int):
    """(ShapeParams, standing height) of subject ``subject`` of the population ``seed``."""
    return ctx.model.sample(np.random.default_rng([seed, _STREAM_SUBJECT, subject]))


def make_item(spec: ItemSpec, seed: int, out: str | Path | None, asset_path: str | None = None,
              template_path: str | None = None, vertex_range: tuple[int, int] | None = None,
              method: str | None = None, holes: bool = True, debris: bool = True,
              mesh_name: str | None = None) -> dict:
    """Make one item; write ``meshes/<id>.ply`` and ``maps/<id>.npz`` under ``out`` (if given).

    Returns the manifest item (``id``, ``mesh``, ``landmarks`` (14, 3), ``meta``) plus the arrays
    (``vertices``, ``faces``, ``face``, ``bary``) under ``"_arrays"``.
    """
    ctx = _context(asset_path, template_path)
    tpl = ctx.template
    rng = np.random.default_rng([seed, _STREAM_ITEM, spec.index])
    params, height = subject_shape(ctx, seed, spec.subject)
    v_rest, j_rest = ctx.model.body(params)
    posture = pl.POSTURES[spec.posture]
    mirrored = bool(not posture.symmetric and rng.random() < 0.5)
    if mirrored:
        posture = posture.mirrored()
    yaw = float(rng.uniform(-MAX_YAW_DEG, MAX_YAW_DEG))
    rest_depth = penetration(v_rest, tpl.faces, tpl.dominant_bone)
    body, used, isect = pose_without_intersection(v_rest, j_rest, tpl, posture, rng, yaw_deg=yaw,
                                                  perturbation=spec.perturbation, rest_depth=rest_depth)
    kw = {} if vertex_range is None else {"vertex_range": vertex_range}
    deg = degrade(body.vertices, tpl, rng, regions=ctx.regions, method=method, holes=holes, debris=debris, **kw)
    # what the file will hold (float32), and the landmarks projected onto that surface (debris excluded)
    V = deg.vertices.astype(np.float32).astype(np.float64)
    F = deg.faces
    body_faces = F[(deg.template_face[F] >= 0).all(axis=1)]
    lm_posed = body.vertices[tpl.landmark_ids]
    lm = MeshProjector(V, body_faces).project(lm_posed)
    name = mesh_name or spec.id
    mesh_rel, map_rel = f"meshes/{name}.ply", f"maps/{name}.npz"
    meta = {
        "subject": f"synth_subject_{spec.subject:03d}",
        "pose": spec.posture,
        "mirrored": mirrored,
        "shape": params.as_dict(),
        "height_m": round(float(height), 4),
        "posture": {"perturbation_scale": spec.perturbation, "yaw_deg": round(yaw, 3),
                    "angles": _rounded(_posture_values(used)), "self_intersection": _rounded(isect)},
        "skeleton_params": [round(float(x), 6) for x in body.params],
        "degradations": _rounded(deg.meta),
        "landmark_projection_m": {"mean": round(float(lm.distance.mean()), 6),
                                  "max": round(float(lm.distance.max()), 6)},
        "n_vertices": int(len(V)), "n_faces": int(len(F)),
        "template": tpl.name,
        "template_map": map_rel,
        "template_map_note": "face = -1 (bary 0) for debris vertices, which come from no template face",
        "generator": {"name": GENERATOR, "version": GENERATOR_VERSION, "seed": int(seed), "index": spec.index},
    }
    if out is not None:
        out = Path(out)
        save_ply(out / mesh_rel, V, F)
        save_npz(out / map_rel, face=deg.template_face.astype(np.int32), bary=deg.template_bary.astype(np.float32))
    return {"id": spec.id, "mesh": mesh_rel, "landmarks": lm.points, "meta": meta,
            "_arrays": {"vertices": V, "faces": F, "face": deg.template_face, "bary": deg.template_bary,
                        "posed": body.vertices}}


def _posture_values(p: pl.Posture) -> dict:
    return {f: getattr(p, f) for f in ("lower_back", "upper_back", "head", "l_clav", "r_clav", "l_arm", "r_arm",
                                       "l_leg", "r_leg", "l_ankle", "r_ankle", "l_rot", "r_rot")}


def _rounded(x, nd: int = 6):
    """JSON-friendly copy with floats rounded (tuples become lists)."""
    if isinstance(x, dict):
        return {str(k): _rounded(v, nd) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_rounded(v, nd) for v in x]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return round(float(x), nd)
    return x


def _work(args):
    spec, seed, out, asset_path, template_path = args
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    item = make_item(spec, seed, out, asset_path, template_path)
    item.pop("_arrays")
    return item


def synthesize(n: int, out: str | Path, seed: int = 0, variation: str = "both", workers: int = 1,
               progress: bool = True, asset_path: str | None = None, template_path: str | None = None) -> Path:
    """Generate a synthetic landmark database of ``n`` items under ``out``; returns the manifest path.

    Parameters
    ----------
    n : number of items.
    out : output folder (created); ``manifest.json``, ``meshes/*.ply``, ``maps/*.npz``.
    seed : population seed; the same seed gives the same bytes.
    variation : ``"shape"``, ``"posture"`` or ``"both"`` (see the module docstring).
    workers : processes (items are independent; the result does not depend on it).
    progress : show a tqdm progress bar.
    """
    from tqdm import tqdm

    from data_schema.database import write_manifest

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    specs = plan(n, seed, variation)
    jobs = [(s, seed, str(out), asset_path, template_path) for s in specs]
    results: list[dict | None] = [None] * n
    bar = tqdm(total=n, desc="synth", unit="scan", disable=not progress)
    if workers <= 1:
        for i, job in enumerate(jobs):
            results[i] = _work(job)
            bar.update(1)
    else:
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor, as_completed

        with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as ex:
            futures = {ex.submit(_work, job): i for i, job in enumerate(jobs)}
            for fut in as_completed(futures):
                results[futures[fut]] = fut.result()
                bar.update(1)
    bar.close()
    items = [{"id": r["id"], "mesh": r["mesh"], "landmarks": r["landmarks"], "meta": r["meta"]} for r in results]
    extra = {"generator": {"name": GENERATOR, "version": GENERATOR_VERSION, "seed": int(seed), "n": int(n),
                           "variation": variation, "postures": pl.posture_names(),
                           "landmark_names": list(LANDMARK_NAMES),
                           "source": "MakeHuman CC0 base mesh and macro targets (bodycorr/assets)"}}
    return write_manifest(out, items, units="m", extra=extra)


def make_demo_scan(path: str | Path, seed: int = 0, posture: str = "walk_step", vertices: int = 10_000) -> dict:
    """Write one synthetic scan (binary PLY, meters) and its landmarks next to it.

    The body is subject 0 of population ``seed`` in ``posture`` (perturbed), remeshed isotropically
    to about ``vertices`` vertices, with noise and no holes or debris. Writes ``path`` and
    ``<path stem>.landmarks.json`` and ``<path stem>.map.npz`` (the dense truth: ``face``, ``bary``
    per vertex, as in a database's ``template_map``); returns the item (id, landmarks, meta).
    """
    from data_schema.landmark_io import write_landmarks

    path = Path(path)
    spec = ItemSpec(0, path.stem, 0, posture, 1.0)
    lo, hi = int(vertices * (1 - DEMO_VERTEX_TOLERANCE)), int(vertices * (1 + DEMO_VERTEX_TOLERANCE))
    item = make_item(spec, seed, None, vertex_range=(lo, hi), method="isotropic", holes=False, debris=False)
    arr = item.pop("_arrays")
    save_ply(path, arr["vertices"], arr["faces"])
    save_npz(path.with_name(path.stem + ".map.npz"), face=arr["face"].astype(np.int32),
             bary=arr["bary"].astype(np.float32))
    write_landmarks(path.with_name(path.stem + ".landmarks.json"), item["landmarks"], "m",
                    source="bodycorr.synth.make_demo_scan", seed=int(seed), posture=posture)
    return item
