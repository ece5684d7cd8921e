"""The whole landmark-free pipeline: 8 landmark options, posture and shape fitting, the best one kept.

:func:`correspond` is the Python entry point; :func:`correspond_file` loads a scan, runs it and writes
the outputs of ``bodycorr correspond`` into a folder (atomically: a temporary folder renamed at the end).

Beyond the paper:

* options whose posture fit is far worse than the best one are **pruned** before the (costlier) shape
  fit, and the report says so;
* the result carries a **confidence** (how clearly the chosen option beats the runner-up that differs in
  orientation) and **flags** for likely failures (large shape distance, a limit hit, an ambiguous mirror
  choice, landmarks that disagree with the fit) instead of returning a bad result silently.
"""
from __future__ import annotations

import copy
import logging
import time
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

import fitting
from data_schema.errors import InputError, NotHumanError
from data_schema.landmarks import LANDMARK_INDEX, LANDMARK_NAMES, front_direction
from data_schema.scan import Scan, load_scan
from data_schema.template import Template
from lmnet.extremes import edge_graph

from . import joined, partial, tips
from .assessment import assess  # the confidence and flags of the choice (kept importable from here)
from .human import check_human  # the human check shared by every command (kept importable from here)
from .limbs import crossed_limbs
from .partial import tip_weights

log = logging.getLogger(__name__)


#: The landmarks the model predicts to a few millimetres (FAUST, 50 scans: hands 3.4 / 4.0 mm, heels 3.5 /
#: 4.3, toes 1.9 / 1.7, where the joints lie 24-43 mm off): they may pull on the fit harder than the rest,
#: each as far as the scan supports it (:func:`bodycorr.tips.tip_confidence`; SCAPE's hands lie 22 mm off).
TIP_LANDMARKS = partial.TIPS

#: Factor on the shoulders' landmark weights in the posture and posture-and-shape fits
#: (:attr:`PipelineOptions.shoulder_weight`). The acromion is the network's least certain landmark (FAUST
#: 33 mm, SCAPE 47, the held-out synthetic bodies 39; a bony point under a surface with no extreme to
#: find it by), and the posture stage's E_lnd weighs every landmark alike, so a shoulder 6-8 cm down the
#: arm (FAUST's pose 2) turns the upper body after it; at half the weight the scan's surface places the
#: shoulders. Landmark-free, 0.5 against 1: FAUST inter- / intra-subject 1.531 / 1.875 against 1.566 /
#: 1.893 cm (0.3: 1.525 / 1.871, but a FAUST body with a hand cut off then takes a worse option),
#: SCAPE and TOSCA: benchmarks/RESULTS.md, "Issue 15, session 17"; with the elbows' hinge term
#: (session 19) 1.520 / 1.844 against 1.547 / 1.869.
SHOULDER_WEIGHT = 0.5
SHOULDER_LANDMARKS = ("r_shoulder", "l_shoulder")

#: Landmark-score margin beyond which an option is not fitted (:attr:`PipelineOptions.score_margin`): the
#: option that went on to win lay at most 176 below the best-scored one on FAUST remeshed_10k, and the
#: option with the truest landmarks at most 11 on SCAPE (70 scans) and 31 on TOSCA (19) (the shipped model;
#: benchmarks/RESULTS.md, "Ten seconds a scan").
SCORE_MARGIN = 300.0

#: A fit with more than this share of its edges stretched 3 times (``fitting.quality.stretched_fraction``)
#: is flagged as torn: whole FAUST meshes 0.1-0.6%, the 70 SCAPE meshes 0.2-1.3%; the wrong fits of FAUST
#: point clouds (body parts that touch joined) 0.5-5.7%, 9 of the 18 over this bound (benchmarks/RESULTS.md,
#: "Scans as they come"; with the reconstruction's handles and the contacts cut apart, 14 of the 15 wrong
#: results are flagged and 19 of the 85 right ones: "touching parts").
STRETCH_FLAG = 0.017

#: The posture fit that screens every landmark option (keyword arguments of ``fitting.fit_posture``): a
#: coarse E_nn (an even subsample of 500 template vertices, 3 rounds) ranks the options as the full fit
#: does at a third of its cost; the posture-and-shape stage then refines the survivors' postures on the
#: scan's surface (benchmarks/RESULTS.md, "Ten seconds a scan").
SCREENING_POSTURE = {"max_points": 500, "nn_rounds": 3, "landmark_maxeval": 150}


@dataclass(frozen=True)
class PipelineOptions:
    """Settings of :func:`correspond`.

    Attributes
    ----------
    max_options : how many of the model's landmark options (best-ranked first) to fit (1-8).
    score_margin : an option whose landmark score lies more than this below the best option's is not
        posture-fitted at all (pruned by the ranking; None fits every option): see :data:`SCORE_MARGIN`.
    prune_ratio, prune_margin : an option is pruned after posture fitting when its posture distance
        exceeds ``prune_ratio * best + prune_margin`` (meters).
    min_shape_fits, max_shape_fits : at least / at most this many options (best posture distance
        first) get the full posture fit.
    refit_ratio : after the full posture fit, an option beyond the best one gets the posture-and-shape
        fit only when its posture distance is within this factor of the best one's (the option with the
        best full posture fit went on to win on every FAUST scan where the runner-up lay farther than
        1.06 x; see ``benchmarks/RESULTS.md``).
    shape_space : fit the template's shape space together with the skeleton (the posture-and-shape
        stage) when the template has one.
    dense_fits : the options (by least surface distance after the posture-and-shape stage) that get
        the dense fit; the least surface distance after it wins.
    flag_distance : a chosen vertex-to-vertex shape distance above this (meters) flags the result.
    flag_surface_distance : a chosen symmetric surface distance above this (meters) flags it.
    flag_collapsed, flag_flipped : fractions of collapsed / flipped faces above which it is flagged.
    flag_stretched : the fraction of edges stretched (``fitting.quality.stretched_fraction``) above
        which it is flagged as torn.
    flag_no_data : the fraction of template vertices without scan data under them
        (:func:`bodycorr.partial.no_data_vertices`) above which it is flagged as a partial scan (a
        missing hand, heel or toe flags it too).
    trim_rims : fit a partial scan only where it has data: the trimmed data term (no pull towards the
        rims of holes and cuts) in every stage, the missing landmarks left out of the fit and of the
        option ranking. Off by default: on FAUST bodies with a forearm or the feet cut off it kept the
        template's shape there but put the remaining surface 0.3-1.0 cm farther from the truth (the pull
        onto a cut tells the fit where the limb ends; benchmarks/RESULTS.md, "Scans as they come").
    cut_legs : fit a standing leg without its foot by the template's shape, the foot past the stump without
        data in every stage (:func:`bodycorr.partial.cut_leg_targets`).
    cut_arms : fit an arm without its hand with no hand target and the template's hand or forearm past
        the stump without data in every stage, and, cut near the elbow, its elbow at the other upper arm's
        length from the shoulder (:func:`bodycorr.partial.cut_arm_targets`).
    mirror_margin : the chosen option must beat the best differently-oriented option by this
        relative margin of shape distance, else the result is flagged as an ambiguous mirror choice.
    repair_crossed_limbs : when a posture fit crosses a pair of limbs (the knees, or elbows, in the
        opposite left/right order from the hips, or shoulders: the landmark model put those labels on
        the wrong sides), refit with the offending labels exchanged and keep the refit unless its
        posture distance exceeds ``repair_tolerance`` times the crossed one.
    tip_weight : weight of each tip landmark (:data:`TIP_LANDMARKS`) in the posture-and-shape stage's
        E_lnd, where the other landmarks keep ``fitting.posture_shape.LANDMARK_WEIGHT``.
    tip_gamma : weight of the tip landmarks in the dense stage (0: no landmark term there).
    shoulder_weight : factor on the shoulder landmarks' weights in the posture and posture-and-shape
        stages (:data:`SHOULDER_WEIGHT`; 1: as every other landmark).
    tip_check : scale each tip's ``tip_weight`` and ``tip_gamma`` by its confidence on this scan
        (:func:`bodycorr.tips.tip_confidence`: an unsure tip pulls as an ordinary landmark); off: every
        tip at full weight (on SCAPE and TOSCA that pulled the fit off the scans' imprecise tips).
    posture, posture_shape, shape : extra keyword arguments for ``fitting.fit_posture`` (over
        :data:`SCREENING_POSTURE`) / ``fitting.fit_posture_shape`` / ``fitting.fit_shape``.
    """

    max_options: int = 8
    score_margin: float | None = SCORE_MARGIN
    prune_ratio: float = 1.3
    prune_margin: float = 0.003
    min_shape_fits: int = 2
    max_shape_fits: int = 2
    refit_ratio: float = 1.1
    shape_space: bool = True
    dense_fits: int = 1
    flag_distance: float = 0.01
    flag_surface_distance: float = 0.005
    flag_collapsed: float = 0.005
    flag_flipped: float = 0.05
    flag_stretched: float = STRETCH_FLAG
    flag_no_data: float = 0.02
    trim_rims: bool = False
    cut_legs: bool = True
    cut_arms: bool = True
    mirror_margin: float = 0.05
    repair_crossed_limbs: bool = True
    repair_tolerance: float = 1.25
    tip_weight: float = 3.0
    tip_gamma: float = 10.0
    tip_check: bool = True
    shoulder_weight: float = SHOULDER_WEIGHT
    posture: dict = field(default_factory=dict)
    posture_shape: dict = field(default_factory=dict)
    shape: dict = field(default_factory=dict)


@dataclass(frozen=True, eq=False)
class OptionOutcome:
    """What became of one landmark option."""

    index: int
    flip: tuple
    landmark_score: float
    predicted: np.ndarray           # (14, 3) the model's landmarks of this option, meters
    landmarks: np.ndarray           # (14, 3) the posed template's landmark vertices, meters
    posture: object | None = None
    posture_shape: object | None = None
    shape: object | None = None
    quality: dict | None = None
    posture_distance: float = float("inf")
    surface_distance: float = float("inf")
    shape_distance: float = float("inf")
    screen_distance: float = float("inf")
    refined: bool = False
    pruned: bool = False
    note: str = ""
    seconds: float = 0.0
    missing: tuple = ()             # names of the predicted landmarks the scan lacks (bodycorr.partial)
    no_data: np.ndarray | None = None  # (n,) bool: fitted vertices without scan data under them
    tip_confidence: np.ndarray | None = None  # (6,) per tip of TIP_LANDMARKS (bodycorr.tips); None: all 1
    targets: np.ndarray | None = None  # (14, 3) the landmarks the posture stages fit (None: ``predicted``)
    target_factor: np.ndarray | None = None  # (14,) their weight factors (None: all 1)
    without_data: np.ndarray | None = None  # (n,) bool: template vertices the scan lacks (a limb past its stump)

    @property
    def start_vertices(self) -> np.ndarray:
        """The dense stage's start: the posture-and-shape fit, else the posture fit."""
        return (self.posture_shape or self.posture).vertices

    @property
    def facing(self) -> np.ndarray:
        """Unit front direction of the posed template (from its fitted landmarks)."""
        return front_direction(self.landmarks)

    def summary(self) -> dict:
        return {
            "index": self.index,
            "flip": [int(s) for s in self.flip],
            "landmark_score": float(self.landmark_score),
            "posture_distance_m": _finite(self.posture_distance),
            "shape_distance_m": _finite(self.shape_distance),
            "screen_distance_m": _finite(self.screen_distance),
            "surface_distance_m": _finite(self.surface_distance),
            "refined": bool(self.refined),
            "pruned": bool(self.pruned),
            "note": self.note,
            "seconds": round(float(self.seconds), 3),
            "tip_confidence": _tip_dict(self.tip_confidence),
        }


def _tip_dict(confidence) -> dict | None:
    return None if confidence is None else {n: round(float(c), 3) for n, c in zip(TIP_LANDMARKS, confidence)}


@dataclass(frozen=True, eq=False)
class PipelineResult:
    """The result of :func:`correspond` (everything in meters, in the scan's frame)."""

    scan: Scan
    template: Template
    options: tuple
    chosen: int
    confidence: float
    flags: tuple
    timings: dict

    @property
    def best(self) -> OptionOutcome:
        return self.options[self.chosen]

    def save(self, out_dir, picture: bool = False, overwrite: bool = False) -> dict:
        """Write the result folder of ``bodycorr correspond`` into ``out_dir`` (new, empty, or a bodycorr
        result with ``overwrite``; never a folder bodycorr did not write); returns the report."""
        from .outputs import write_correspondence

        return write_correspondence(self, out_dir, picture=picture, overwrite=overwrite)

    def to_trimesh(self):
        """The fitted template as a ``trimesh.Trimesh`` (meters, the scan's frame, the template's faces)."""
        import trimesh

        return trimesh.Trimesh(np.asarray(self.fitted_vertices, float), np.asarray(self.template.faces), process=False)

    @property
    def fitted_vertices(self) -> np.ndarray:
        return self.best.shape.vertices

    @property
    def landmarks(self) -> np.ndarray:
        """The chosen option's predicted landmarks (meters)."""
        return self.best.predicted

    @property
    def shape_distance(self) -> float:
        return float(self.best.shape_distance)

    @property
    def flagged(self) -> bool:
        return bool(self.flags)

    def no_data_summary(self) -> dict:
        """The template vertices without scan data under them: their share, the share of each body
        part, and their ids."""
        mask = np.zeros(len(self.template.vertices), bool) if self.best.no_data is None else self.best.no_data
        return {"fraction": round(float(np.mean(mask)), 4),
                "regions": partial.no_data_regions(mask, self.template.weights),
                "vertices": np.flatnonzero(mask).tolist()}

    def report(self) -> dict:
        b = self.best
        return {
            "status": "flagged" if self.flagged else "ok",
            "scan": str(Path(self.scan.path).resolve()) if self.scan.path else "",
            "scan_units": self.scan.units,
            "scan_vertices": int(self.scan.n_vertices),
            "scan_repairs": list(self.scan.report),
            "template": self.template.name,
            "chosen_option": int(self.chosen),
            "shape_distance_m": float(b.shape_distance),
            "shape_distance_mm": float(1000 * b.shape_distance),
            "posture_distance_m": float(b.posture_distance),
            "surface_distance_m": _finite(b.surface_distance),
            "quality": {k: (float(v) if isinstance(v, float) else v) for k, v in (b.quality or {}).items()},
            "landmarks_missing": list(b.missing),
            "no_data": self.no_data_summary(),
            "posture_shape": None if b.posture_shape is None else b.posture_shape.summary(),
            "tip_confidence": _tip_dict(b.tip_confidence),
            "confidence": float(self.confidence),
            "flagged": self.flagged,
            "flags": list(self.flags),
            "options": [o.summary() for o in self.options],
            "timings": {k: round(float(v), 3) for k, v in self.timings.items()},
        }


def _finite(x: float):
    return None if x is None or not np.isfinite(x) else float(x)


def _progress(iterable, enabled: bool, **kw):
    if not enabled:
        return iterable
    from tqdm import tqdm
    return tqdm(iterable, **kw)


@contextmanager
def _stage(timings: dict, name: str):
    """Record a stage's wall time as ``timings[name]`` and its CPU time as ``timings[name + "_cpu"]``."""
    t0, c0 = time.perf_counter(), time.process_time()
    try:
        yield
    finally:
        timings[name] = timings.get(name, 0.0) + time.perf_counter() - t0
        timings[name + "_cpu"] = timings.get(name + "_cpu", 0.0) + time.process_time() - c0


def as_scan(scan, units: str = "auto") -> Scan:
    """A :class:`~data_schema.scan.Scan` from a path, a ``trimesh.Trimesh`` / ``trimesh.PointCloud`` or a
    Scan (returned as is), validated and repaired as ``bodycorr`` commands do."""
    if isinstance(scan, Scan):
        return scan
    if isinstance(scan, (str, Path)):
        return load_scan(scan, units=units)
    vertices = getattr(scan, "vertices", None)
    if vertices is None:
        raise InputError(f"cannot read a scan from a {type(scan).__name__}",
                         hint="give a file path, a trimesh.Trimesh or a data_schema.scan.Scan")
    from data_schema.scan import scan_from_arrays

    return scan_from_arrays(np.asarray(vertices), getattr(scan, "faces", None), units=units,
                            path=f"<{type(scan).__name__}>")


def correspond(scan, template: Template | None = None, model=None,
               options: PipelineOptions | None = None, progress: bool = False, shape_space=None,
               units: str = "auto") -> PipelineResult:
    """Landmark-free correspondence of a scan and a rigged template.

    The stages, each one function: :func:`predict_options` (the landmark model's 8 options),
    :func:`screen_postures` (a coarse posture fit of every option, crossed limbs repaired),
    :func:`prune` (keep the options that can win), :func:`refine_posture` (the full posture fit of
    the survivors), :func:`prune_refined` (drop those it leaves clearly behind),
    :func:`fit_posture_shape_stage` (skeleton and
    shape space of each survivor), :func:`fit_dense_stage` (the closest survivor's detailed shape),
    then the fit closest to the scan is chosen and :func:`assess` flags likely failures.

    Parameters
    ----------
    scan : a file path, a ``trimesh.Trimesh`` (or point cloud) or a loaded :class:`~data_schema.scan.Scan`
        (see :func:`as_scan`).
    template : the rigged template (default: the shipped MakeHuman template).
    model : a fitted ``lmnet.LandmarkModel`` (default: the shipped model).
    options : :class:`PipelineOptions`.
    progress : show progress bars.
    shape_space : the template's :class:`~data_schema.shape_space.ShapeSpace` (default: the shipped
        one when the template is the default template; none for other templates).
    units : units of a scan given as a path or mesh: ``auto`` (from its extent), m, cm, mm, in.

    Returns
    -------
    PipelineResult with every option's outcome, the chosen one, a confidence and failure flags;
    ``.save(folder)`` writes what ``bodycorr correspond`` writes, ``.to_trimesh()`` the fitted template.
    """
    from .assets import default_template, shape_space_for
    from .model_assets import default_model

    scan = as_scan(scan, units)
    check_human(scan)
    opts = partial.options_for(scan, options or PipelineOptions())
    template = template or default_template()
    space = shape_space if shape_space is not None else shape_space_for(template)
    model = model or default_model()
    timings: dict[str, float] = {}
    with _stage(timings, "total"):
        with _stage(timings, "landmarks"):
            scan, predicted = predict_options(scan, model, opts)
        with _stage(timings, "posture"):
            outcomes = screen_postures(predicted, template, scan, opts, progress)
        outcomes = prune(outcomes, opts)
        survivors = [o.index for o in outcomes if not o.pruned]
        with _stage(timings, "posture"):
            for i in survivors:
                outcomes[i] = refine_posture(outcomes[i], template, scan, opts)
        outcomes = prune_refined(outcomes, survivors, opts)
        survivors = [i for i in survivors if not outcomes[i].pruned]
        with _stage(timings, "posture_shape"):
            if opts.tip_check and survivors:
                graph = edge_graph(scan.vertices, scan.faces)  # the scan's edge graph once for all options
                for i in survivors:
                    outcomes[i] = with_tip_confidence(outcomes[i], scan, opts, graph)
            for i in _progress(survivors, progress, desc="posture+shape", unit="option", leave=False):
                outcomes[i] = fit_posture_shape_stage(outcomes[i], template, space, scan, opts)
        # the dense fit of the options whose posture-and-shape fit lies closest to the scan (surface
        # to surface: a measure that cannot be won by landing on scan vertices)
        ranked = sorted(survivors, key=lambda i: outcomes[i].screen_distance)[: max(1, opts.dense_fits)]
        with _stage(timings, "shape"):
            for i in _progress(ranked, progress, desc="dense", unit="option", leave=False):
                outcomes[i] = fit_dense_stage(outcomes[i], template, scan, opts)
        chosen = min(ranked, key=lambda i: outcomes[i].surface_distance)
        confidence, flags = assess(outcomes, chosen, opts)
    # Warnings of the loader (e.g. a second large component: two people in one file) flag the result.
    flags += [f"scan: {line[len('warning: '):]}" for line in scan.report if line.startswith("warning: ")]
    return PipelineResult(scan=scan, template=template, options=tuple(outcomes), chosen=chosen,
                          confidence=confidence, flags=tuple(flags), timings=timings)


def fitting_model(model):
    """The landmark model as the fit uses it: without the elbow steps around the arm (``bent_elbows``,
    ``hanging_elbows``).

    That step puts a bent arm's elbow on the lateral end of its hinge's axis, a point of the upper
    arm's bone, while the template's elbow vertex is skinned to the forearm (96%), so the fit turns
    the forearm about its axis to bring that vertex to the landmark: on FAUST (50 scans) the 16 scans
    whose elbows the step moved came out at 1.87 cm inter-subject instead of 1.71 (tr_reg_041's
    forearms 2.3 and 1.5 -> 5.1 and 6.4 cm). The hanging arms' step turns the elbow around the arm
    to the lateral epicondyle, behind the template's elbow vertex (which is 20 mm in front of the
    lateral end), and would turn the forearm the same way. The fit keeps the network's elbows;
    ``bodycorr landmarks`` and :meth:`lmnet.LandmarkModel.predict` give the steps'.
    """
    steps = [k for k in ("bent_elbows", "hanging_elbows") if getattr(model, k, False)]
    if not steps:
        return model
    fit_model = copy.copy(model)   # shares the learnt tables, which prediction only reads
    for k in steps:
        setattr(fit_model, k, False)
    return fit_model


def predict_options(scan: Scan, model, opts: PipelineOptions) -> tuple[Scan, list]:
    """The landmark model's options (:func:`fitting_model`), best-ranked first, at most
    ``opts.max_options``, and the scan they were predicted on: a reconstructed scan whose joined parts
    had to be cut off for the model to read it (:func:`bodycorr.joined.read_joined`) is fitted without
    them."""
    scan, predicted = joined.read_joined(fitting_model(model), scan)
    predicted = predicted[: max(1, opts.max_options)]
    if not predicted:
        raise NotHumanError("no landmark option could be predicted", path=scan.path,
                            hint="is this a scan of one whole human body?")
    return scan, predicted


def screen_postures(predicted: list, template: Template, scan: Scan, opts: PipelineOptions,
                    progress: bool = False) -> list[OptionOutcome]:
    """A screening posture fit (:data:`SCREENING_POSTURE` updated by ``opts.posture``) of every option,
    with crossed limbs repaired; each outcome's ``posture_distance`` ranks it for :func:`prune`."""
    settings = {**SCREENING_POSTURE, **opts.posture}
    loops = partial.scan_rims(scan)  # once for the scan, not per option
    best_score = max(float(opt.score) for opt in predicted)
    outcomes = []
    for k, opt in enumerate(_progress(predicted, progress, desc="posture", unit="option", leave=False)):
        if opts.score_margin is not None and float(opt.score) < best_score - opts.score_margin:
            points = np.asarray(opt.points, float)
            outcomes.append(OptionOutcome(
                index=k, flip=tuple(opt.flip), landmark_score=float(opt.score), predicted=points,
                landmarks=points, pruned=True,
                note=f"not fitted: landmark score {float(opt.score):.0f}, more than {opts.score_margin:g} "
                     f"below the best option's {best_score:.0f}"))
            continue
        ts = time.perf_counter()
        posture, plan = _fit_posture_partial(template, scan, opt.points, settings, opts, loops)
        o = OptionOutcome(index=k, flip=tuple(opt.flip), landmark_score=float(opt.score),
                          predicted=np.asarray(opt.points, float),
                          landmarks=np.asarray(posture.vertices)[template.landmark_ids], posture=posture,
                          posture_distance=_posture_distance(posture, template, scan, plan, opts),
                          seconds=time.perf_counter() - ts, **plan)
        if opts.repair_crossed_limbs:
            o = repair_crossed_limbs(o, template, scan, opts, settings)
        outcomes.append(o)
    return outcomes


def _posture_distance(posture, template: Template, scan: Scan, plan: dict, opts: PipelineOptions) -> float:
    """The shape distance of a posture fit, over the template without the parts
    :func:`bodycorr.partial.left_out` leaves out (``plan``: :func:`_fit_posture_partial`'s)."""
    keep = ~partial.left_out(template, plan["missing"], opts.trim_rims, plan["without_data"])
    return float(fitting.shape_distance(np.asarray(posture.vertices)[keep], scan))


def _fit_posture_partial(template: Template, scan: Scan, points: np.ndarray, settings: dict,
                         opts: PipelineOptions, loops=None):
    """``fitting.fit_posture`` and the landmarks the scan lacks (:func:`bodycorr.partial.missing_landmarks`;
    left out of the fit with ``opts.trim_rims``): ``(posture, plan)``, ``plan`` the
    :class:`OptionOutcome` fields ``missing`` (names), ``targets``, ``target_factor`` and ``without_data``:
    ``targets`` and ``without_data`` None unless ``opts.cut_legs`` or ``opts.cut_arms``
    (:func:`bodycorr.partial.cut_limb_targets`), ``target_factor`` the landmarks' weight factors (the
    shoulders' :attr:`PipelineOptions.shoulder_weight`, times a cut limb's factors)."""
    loops = partial.scan_rims(scan) if loops is None else loops
    missing = partial.scan_missing_landmarks(scan, points, loops)
    targets, factor, without = (partial.cut_limb_targets(points, missing, scan.vertices, loops, template,
                                                         legs=opts.cut_legs, arms=opts.cut_arms,
                                                         long_stumps=not scan.meta.get("reconstructed"),
                                                         cut_rims=scan.meta.get("cut_rims", ()))
                                if (opts.cut_legs or opts.cut_arms) and missing else (None, None, None))
    if without is not None and not without.any():
        without = None
    trust = np.ones(len(LANDMARK_NAMES))
    trust[[LANDMARK_INDEX[n] for n in SHOULDER_LANDMARKS]] = opts.shoulder_weight
    factor = trust if factor is None else factor * trust
    settings = partial.posture_settings(settings, missing, opts.trim_rims, factor)
    posture = fitting.fit_posture(template, scan, points if targets is None else targets,
                                  **_lacking(settings, without))
    return posture, {"missing": missing, "targets": targets, "target_factor": factor, "without_data": without}


def _lacking(settings: dict, without_data) -> dict:
    """A fit's keyword arguments with ``without_data`` (template vertices the scan lacks), when any."""
    return settings if without_data is None else {**settings, "without_data": without_data}


def _plan(o: OptionOutcome) -> dict:
    """The fields of an option that :func:`_fit_posture_partial` set."""
    return {"missing": o.missing, "targets": o.targets, "target_factor": o.target_factor,
            "without_data": o.without_data}


def refine_posture(o: OptionOutcome, template: Template, scan: Scan, opts: PipelineOptions) -> OptionOutcome:
    """The full posture fit (``opts.posture`` over the defaults of ``fitting.fit_posture``) of a surviving
    option, from its (possibly repaired) landmarks: the posture-and-shape stage started from the
    screening fit instead ends 0.1 cm worse in correspondence (benchmarks/RESULTS.md)."""
    ts = time.perf_counter()
    settings = partial.posture_settings(opts.posture, o.missing, opts.trim_rims, o.target_factor)
    posture = fitting.fit_posture(template, scan, o.predicted if o.targets is None else o.targets,
                                  **_lacking(settings, o.without_data))
    return replace(o, posture=posture, landmarks=np.asarray(posture.vertices)[template.landmark_ids],
                   posture_distance=_posture_distance(posture, template, scan, _plan(o), opts),
                   seconds=o.seconds + time.perf_counter() - ts)


def prune(outcomes: list[OptionOutcome], opts: PipelineOptions) -> list[OptionOutcome]:
    """Mark the options that cannot win as pruned: all but the ``max_shape_fits`` with the least
    posture distance, and of those any beyond the first ``min_shape_fits`` that lie farther than
    ``prune_ratio * best + prune_margin``."""
    order = sorted((i for i, o in enumerate(outcomes) if not o.pruned), key=lambda i: outcomes[i].posture_distance)
    best = outcomes[order[0]].posture_distance
    limit = opts.prune_ratio * best + opts.prune_margin
    keep = [i for rank, i in enumerate(order)
            if rank < max(1, opts.min_shape_fits) or outcomes[i].posture_distance <= limit]
    keep = keep[: max(1, opts.max_shape_fits)]
    out = list(outcomes)
    for i, o in enumerate(outcomes):
        if i not in keep and not o.pruned:
            out[i] = replace(o, pruned=True, note=(
                f"pruned after posture fitting: distance {1000 * o.posture_distance:.1f} mm, best "
                f"{1000 * best:.1f} mm (kept: within {opts.prune_ratio:g} x best + "
                f"{1000 * opts.prune_margin:g} mm, at most {opts.max_shape_fits})"))
    return out


def prune_refined(outcomes: list[OptionOutcome], survivors: list[int], opts: PipelineOptions) -> list[OptionOutcome]:
    """Mark as pruned the fully posture-fitted options whose posture distance exceeds
    ``refit_ratio`` times the best one's: they do not get the posture-and-shape fit."""
    best = min(outcomes[i].posture_distance for i in survivors)
    out = list(outcomes)
    for i in survivors:
        if outcomes[i].posture_distance > opts.refit_ratio * best:
            out[i] = replace(outcomes[i], pruned=True, note=(
                f"pruned after the full posture fit: distance {1000 * outcomes[i].posture_distance:.1f} mm, "
                f"best {1000 * best:.1f} mm (kept: within {opts.refit_ratio:g} x best)"))
    return out


def symmetric_surface_distance(vertices: np.ndarray, faces: np.ndarray, scan: Scan,
                               keep: np.ndarray | None = None) -> float:
    """Mean of the two point-to-surface distances (fit -> scan, scan -> fit), meters; ``keep`` (n,) bool:
    the fitted vertices counted fit -> scan (a partial scan verifies only those with data under them)."""
    return 0.5 * sum(fitting.surface_distances(vertices, faces, scan.vertices, scan.faces, keep))


def with_tip_confidence(o: OptionOutcome, scan: Scan, opts: PipelineOptions, graph=None) -> OptionOutcome:
    """The option with its ``tip_confidence`` (:func:`bodycorr.tips.tip_confidence`, when
    ``opts.tip_check`` and not yet set); ``graph``: the scan's edge graph if already built."""
    if not opts.tip_check or o.tip_confidence is not None:
        return o
    return replace(o, tip_confidence=tips.tip_confidence(scan.vertices, scan.faces, o.predicted, graph))


def fit_posture_shape_stage(o: OptionOutcome, template: Template, space, scan: Scan,
                            opts: PipelineOptions) -> OptionOutcome:
    """The posture-and-shape stage of one option (skipped without a shape space); sets its
    ``screen_distance`` (the surface distance the options are ranked by)."""
    ts = time.perf_counter()
    o = with_tip_confidence(o, scan, opts)
    ps = None
    start = o.posture.vertices
    if space is not None and opts.shape_space:
        w = tip_weights(opts.tip_weight, fitting.posture_shape.LANDMARK_WEIGHT, o.missing, opts.trim_rims,
                        o.tip_confidence) * (1.0 if o.target_factor is None else o.target_factor)
        kw = _lacking({"landmark_weight": w, "trim": opts.trim_rims, **opts.posture_shape}, o.without_data)
        ps = fitting.fit_posture_shape(template, space, scan, o.predicted if o.targets is None else o.targets,
                                       posture=o.posture, **kw)
        start = ps.vertices
    keep = ~partial.left_out(template, o.missing, opts.trim_rims, o.without_data)
    d = symmetric_surface_distance(start, template.faces, scan, keep)
    return replace(o, posture_shape=ps, screen_distance=d, seconds=o.seconds + time.perf_counter() - ts)


def fit_dense_stage(o: OptionOutcome, template: Template, scan: Scan, opts: PipelineOptions) -> OptionOutcome:
    """The dense fit of one option from its posture-and-shape fit, with its quality measures."""
    ts = time.perf_counter()
    o = with_tip_confidence(o, scan, opts)
    start = o.start_vertices
    # The template's mouth gets no data term either: the closest scan surface to it is the cheeks', onto
    # which the dense stage would fold it (fitting.data_free_vertices). The posture stages keep it: there
    # it only follows the skeleton (left out there as well, the mouth and the eye sockets cost FAUST
    # 0.006 / 0.012 cm of correspondence, benchmarks/RESULTS.md).
    kw = _lacking({"trim": opts.trim_rims, **opts.shape}, fitting.data_free_vertices(template, o.without_data))
    if opts.tip_gamma > 0 and "landmarks" not in kw:
        kw.update(landmark_ids=template.landmark_ids, landmarks=o.predicted,
                  gamma=tip_weights(opts.tip_gamma, 0.0, o.missing, opts.trim_rims, o.tip_confidence))
    shape = fitting.fit_shape(start, template.faces, scan, **kw)
    no_data = partial.no_data_vertices(shape.vertices, scan.vertices, scan.faces, template, o.missing,
                                       o.without_data)
    # a partial scan: the fit -> scan measures count the vertices with data under them, never the mouth
    keep = ~fitting.data_free_vertices(template, no_data)
    quality = fitting.fit_quality(shape.vertices, template.faces, scan.vertices, scan.faces, start, keep,
                                  template.vertices)
    surface = 0.5 * (quality["surface_distance_fit_to_scan_m"] + quality["surface_distance_scan_to_fit_m"])
    d = fitting.shape_distance(shape.vertices[keep], scan)
    return replace(o, shape=shape, shape_distance=float(d), surface_distance=float(surface), quality=quality,
                   refined=True, no_data=no_data, seconds=o.seconds + time.perf_counter() - ts)


def repair_crossed_limbs(o: OptionOutcome, template: Template, scan: Scan, opts: PipelineOptions,
                         settings: dict | None = None) -> OptionOutcome:
    """Refit an option whose posture crosses limbs in an X with the offending labels exchanged
    (``settings``: the keyword arguments of ``fitting.fit_posture``, default ``opts.posture``)."""
    from data_schema.landmarks import LANDMARK_INDEX

    pairs = crossed_limbs(np.asarray(o.posture.joints))
    if not pairs:
        return o
    ts = time.perf_counter()
    pts = np.array(o.predicted, float)
    for a, b in pairs:
        ia, ib = LANDMARK_INDEX[a], LANDMARK_INDEX[b]
        pts[[ia, ib]] = pts[[ib, ia]]
    posture, plan = _fit_posture_partial(template, scan, pts, opts.posture if settings is None else settings, opts)
    d = _posture_distance(posture, template, scan, plan, opts)
    names = ", ".join(f"{a}/{b}" for a, b in pairs)
    # Crossed limbs are not a human posture, so the uncrossed refit is kept unless it fits clearly
    # worse (on FAUST a crossed fit can score a slightly smaller distance: 16.7 vs 17.3 mm).
    if d < o.posture_distance * opts.repair_tolerance and not crossed_limbs(np.asarray(posture.joints)):
        log.info("option %d: limbs crossed; exchanged %s (posture distance %.1f -> %.1f mm)",
                 o.index, names, 1000 * o.posture_distance, 1000 * d)
        return replace(o, predicted=pts, landmarks=np.asarray(posture.vertices)[template.landmark_ids],
                       posture=posture, posture_distance=d, **plan, seconds=o.seconds + time.perf_counter() - ts,
                       note=f"repaired: the posture crossed limbs; labels {names} exchanged")
    return replace(o, seconds=o.seconds + time.perf_counter() - ts,
                   note=f"posture crosses limbs ({names}); exchanging the labels did not help")


def correspond_file(scan_path, out_dir, *, template=None, model=None, units: str = "auto", progress: bool = False,
                    options: PipelineOptions | None = None, picture: bool = True, overwrite: bool = False) -> dict:
    """Load a scan, run :func:`correspond` and write the outputs into ``out_dir``; returns the report.

    ``out_dir`` is checked before any work (it must be new, empty, or a bodycorr result with
    ``overwrite``; see :func:`data_schema.result_folder.check_output_folder`).
    """
    from data_schema.result_folder import check_output_folder

    from .outputs import write_correspondence

    check_output_folder(out_dir, overwrite=overwrite)
    if isinstance(template, (str, Path)):
        from data_schema.template import load_template
        template = load_template(template)
    if isinstance(model, (str, Path)):
        from .model_assets import load_model
        model = load_model(model)
    scan = load_scan(scan_path, units=units)
    result = correspond(scan, template=template, model=model, options=options, progress=progress)
    return write_correspondence(result, out_dir, picture=picture, overwrite=overwrite)


__all__ = ["PipelineResult", "OptionOutcome", "PipelineOptions", "as_scan", "check_human", "correspond",
           "correspond_file"]
