"""The landmark model: a Markov network on canonical forms, trained from a landmark database.

``LandmarkModel(graph="paper").fit(database)`` learns, in a common canonical frame (training
canonical forms aligned to each other through their known landmarks, generalised Procrustes with
reflections allowed):

* each landmark's mean location and spread (restricts the candidates, weak location term);
* for each graph edge a Gaussian on the offset between its two landmarks (edge potential);
* for each landmark a Gaussian on its geodesic-area descriptor (node potential);
* for each landmark a Gaussian on its outward normal in the body frame (left, up, front) of
  the landmarks (:mod:`lmnet.orientation`; node potential of the second pass); for the
  shoulders and knees (``LIMB_PARTNERS``) a Gaussian conditioned on the direction of the limb
  segment that turns them (upper arm, shank), taken from each option's own first-pass landmarks;
* a reference cloud (the pooled aligned canonical samples) to align a new canonical form to.

``predict(scan)`` computes the scan's canonical form, and for each of the 8 axis flips aligns it
to the reference cloud (trimmed ICP, proper rotations only), takes the K sample points nearest to
each mean location as candidates, solves the exact MAP, re-aligns by Procrustes on the predicted
landmarks and solves again while that improves the MAP value. A second pass then adds the
oriented-normal term, in the body frame of each option's own landmarks, which puts the head,
crotch and shoulders on the correct side (front or back) of the body, and re-solves
(``orient_rounds`` times, re-deriving the frame each time). Finally each option is refined below
the sample spacing: every landmark's candidates become the K working-mesh vertices nearest (in the
canonical form) to its sample point, scored with the same potentials (vertex canonical coordinates
from the Nystrom extension, the descriptor of the vertex's nearest sample, the vertex normal), and
the MAP is solved once more. Last, when the mesh is at hand (always in :meth:`predict`), the tip landmarks
(head top, middle-finger tips, toe tips, backs of the heels) are moved to the surface extreme
their definition names, within a geodesic neighbourhood of the prediction
(:mod:`lmnet.extremes`), the elbows and knees are moved along the limb to their expected geodesic
distance from the fingertip and the heel, the crotch to the front of the saddle between the
legs, the elbow of a bent arm onto the lateral end of its hinge's axis and that of a straight
hanging arm onto its lateral side (both turned towards the back of the elbow), and the shoulders along
the arm and half-way around it to the top of the arm's root (:mod:`lmnet.limbs`); all after the
ranking, so the ranking and the automatic choice are those of the network alone. The 8 options are ranked by
``score = map_score + chirality_weight * chirality + floor gain`` where ``chirality`` (see
:mod:`lmnet.chirality`) tells the body from its mirror image using the surface's orientation, and
the floor gain lifts each of the option's landmarks whose descriptor log-potential lies under
``desc_min`` up to it (:data:`DESC_MIN`): the MAP assignments are the network's, but a landmark whose
surface looks like nothing learnt costs its option no more than a bad candidate would.
"""
from __future__ import annotations

import json
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from data_schema.atomic import atomic_path
from data_schema.errors import CorruptFileError, InputError, SchemaError
from data_schema.npz_files import reading_npz
from data_schema.landmarks import LANDMARK_NAMES, MIRROR_PERMUTATION, N_LANDMARKS
from data_schema.mesh import open_edges

from .alignment import generalized_procrustes, icp, procrustes
from .canonical import FLIPS
from .chirality import chirality
from .extremes import ExtremeParams, edge_graph, refine_extremes
from .limbs import place_crotch, place_elbows, place_elbows_around, place_knees, place_shoulders, surface_scale
from .features import FeatureCache, FeatureParams, ScanFeatures, add_queries, compute_features
from .gaussians import COVARIANCES, ConditionalGaussian, Gaussian, fit_gaussian
from .graph import graph_from_edges, load_graph
from .inference import elimination_width, map_max_sum, map_pgmpy, min_fill_order
from .orientation import LIMB_PARTNER_INDEX, MIRROR_SIGNS, body_frame, limb_directions, oriented_normals

log = logging.getLogger(__name__)

MODEL_FORMAT = "lmnet-model"
MODEL_VERSION = 3
#: Model versions :meth:`LandmarkModel.load` reads (version 1 has no oriented-normal term,
#: version 2 no limb-conditioned one).
READABLE_VERSIONS = (1, 2, 3)
#: Largest clique table the MAP solver may build (entries); K is lowered for wide graphs.
MAX_TABLE = 2_000_000


@dataclass(frozen=True, eq=False)
class LandmarkOption:
    """One of the 8 predictions for a scan.

    Attributes
    ----------
    points : (14, 3) landmark positions, meters, in the scan's frame (vertices of the scan).
    score : ranking score, higher is better (``map_score + chirality_weight * chirality``, each
        landmark's descriptor term counted at least ``desc_min``).
    flip : (3,) the signs applied to the scan's principal canonical axes.
    vertex_ids : (14,) indices of the landmark vertices in the scan.
    map_score : total log-potential of the MAP assignment.
    chirality : handedness in [-1, 1]; negative means this option looks like the mirror image.
    unfloored_score : ``score`` with every descriptor term as learnt (no ``desc_min`` floor): how
        likely the model finds the body. The floor makes the ranking robust to one landmark unlike
        anything learnt, but it lifts the scores of bodies the model cannot read at all as much, so
        whether a body was read is judged on this value (:func:`readability`). None: not computed.
    """

    points: np.ndarray
    score: float
    flip: np.ndarray
    vertex_ids: np.ndarray
    map_score: float = 0.0
    chirality: float = 0.0
    unfloored_score: float | None = None

    def to_json(self, scale: float = 1.0) -> dict:
        """Dict for landmark files: points divided by ``scale`` (meters per output unit)."""
        from data_schema.landmarks import as_dict
        out = {"landmarks": as_dict(self.points / scale), "score": float(self.score),
               "flip": [int(s) for s in self.flip], "map_score": float(self.map_score),
               "chirality": float(self.chirality), "vertex_ids": [int(i) for i in self.vertex_ids]}
        if self.unfloored_score is not None:
            out["unfloored_score"] = float(self.unfloored_score)
        return out


def readability(options: list[LandmarkOption]) -> float:
    """How well the landmark model reads a body: the best unfloored score of its options (their
    ``score`` where that is not known). The MAP assignments do not depend on the floor, so this is
    the score the ranking had before the floor existed, and the thresholds measured on it hold."""
    return max(float(o.score if o.unfloored_score is None else o.unfloored_score) for o in options)


#: Variance floor of the oriented-normal Gaussians (unit vectors: a std of at least ~0.15).
ORIENT_FLOOR = 0.02
#: Variance floor of the location and edge Gaussians (canonical units, where the body's sqrt(area)
#: is 1: a std of at least 0.015), so that a landmark few training bodies vary is not pinned.
LOCATION_FLOOR = 0.015 ** 2
#: Variance floor of the descriptor Gaussians (descriptors are area ratios near 1).
DESCRIPTOR_FLOOR = 2e-3
#: Lowest descriptor log-potential a landmark of an option counts for in the ranking (``desc_min``):
#: a landmark whose surface looks like nothing the model learnt then costs its option no more than
#: a bad candidate, instead of outweighing the rest of the body. SCAPE's hands are closed mittens:
#: the descriptor log-potentials of its true hands were -150 and -198 (FAUST's and the synthetic
#: bodies' +11 and +12), so its bodies scored 5-70 (FAUST's 350) and an option with the arms and
#: legs exchanged, its "hands" on the toes, could rank first. Only the ranking: flooring inside the
#: MAP search too let point clouds with joined hands be read with arms and legs exchanged (errors
#: over 1 m where the unfloored search missed by 11-12 cm; ``benchmarks/RESULTS.md``).
DESC_MIN = -50.0
#: Points of the reference cloud new canonical forms are aligned to (a subsample of the pooled
#: training samples: ICP's nearest-neighbour queries stay cheap).
REFERENCE_CLOUD_POINTS = 4000
#: A re-solve counts as better only above this gain in MAP value (log-potentials): ties stop.
MAP_GAIN_TOL = 1e-9


@dataclass
class LandmarkModel:
    """Landmark Markov network on canonical forms (scikit-learn style: learned attributes end in ``_``).

    Parameters
    ----------
    graph : preset name (``paper``, ``tree``, ``dense``), path of a JSON edge list, or a LandmarkGraph.
    n_candidates : candidates per landmark (K); lowered automatically so the largest clique table
        of the graph stays under ``MAX_TABLE`` entries.
    features : :class:`FeatureParams` (sample size, descriptor radii, working-mesh size).
    chirality_weight : weight of the handedness term in the ranking score.
    loc_weight, desc_weight, edge_weight : weights of the location, descriptor and edge terms.
    desc_min : lowest descriptor log-potential a landmark counts for in the options' ranking
        (:data:`DESC_MIN`; None: no floor). Inference only, so model files that do not name it use it too.
    orient_limbs : condition the shoulders' and knees' oriented-normal Gaussians on the upper arm's
        and the shank's direction (``LIMB_PARTNERS``): which way a shoulder's surface faces depends
        on where the arm points. On by default (chosen on held-out synthetic bodies and SCAPE,
        ``benchmarks/RESULTS.md``).
    orient_weight : weight of the oriented-normal term (second pass; 0 switches it off). The default
        was chosen on development data only (held-out synthetic bodies and SCAPE, never FAUST;
        ``benchmarks/RESULTS.md``).
    dense_candidates : candidates per landmark of the sub-sample refinement (0 switches it off).
    orient_rounds : solves of the oriented-normal pass per option (the frame re-derived each time).
    refine : maximum Procrustes re-alignment rounds per option.
    refine_options : how many of the 8 options (the best after the first pass) are refined.
    mirror_augment : also train on the mirror image of every training body.
    extremes : move the tip landmarks to the surface extremes their definitions name
        (:mod:`lmnet.extremes`) when the mesh is given: the network places a tip within its sample
        spacing, the definition names the extreme point. Geometry only, nothing learnt, so model
        files that do not name it use it too (chosen on held-out synthetic bodies and SCAPE;
        ``benchmarks/RESULTS.md``).
    elbows : with ``extremes``, also move the elbows along the arm to their expected geodesic
        distance from the refined fingertip (:mod:`lmnet.limbs`); geometry and one constant of
        the synthetic population, so model files that do not name it use it too.
    covariance : estimator of every Gaussian's covariance at training (:data:`COVARIANCES`).
    knees : with ``extremes``, also move the knees along the leg to their expected geodesic
        distance from the refined heel (:func:`lmnet.limbs.place_knees`). Its constant is the
        template's knee on the flexion axis, so model files that do not name it (trained on a
        template whose knee landmark sat higher) leave it off.
    crotch : with ``extremes``, also move the crotch to the front end of the saddle between the
        legs (:func:`lmnet.limbs.place_crotch`); geometry only, so model files that do not name it use it too.
    shoulders : with ``extremes``, also move the shoulders along the arm (their expected share of
        the fingertip's path to the head top) and around it (half-way to the top of the arm's
        root) (:func:`lmnet.limbs.place_shoulders`); geometry and one ratio of the synthetic
        population, so model files that do not name it use it too.
    bent_elbows : with ``elbows``, also put the elbow of an arm bent at least
        :data:`~lmnet.limbs.ELBOW_MIN_BEND_DEG` on the lateral end of its hinge's axis, where the
        forearm's and the upper arm's axes meet, turned :data:`~lmnet.limbs.ELBOW_BACK_DEG` towards
        the back of the elbow (:func:`lmnet.limbs.place_bent_elbows`); geometry
        only, so model files that do not name it use it too.
    hanging_elbows : with ``elbows``, also turn the elbow of a straight arm hanging at the side
        around the arm to its lateral epicondyle, lateral and turned towards the back
        (:func:`lmnet.limbs.place_hanging_elbows`); geometry and one angle, so model files that do
        not name it use it too.
    inference : ``numpy`` (max-sum, fast) or ``pgmpy`` (reference junction tree).
    seed : for the reference-cloud subsample.
    train_features : feature parameters for the training meshes (default: ``features``). A smaller
        sample makes training cheaper: the landmarks' canonical coordinates and descriptors hardly
        depend on the sample size, while prediction keeps the denser candidate sample.
    """

    graph: object = "paper"
    n_candidates: int = 60
    features: FeatureParams = field(default_factory=FeatureParams)
    chirality_weight: float = 30.0
    loc_weight: float = 1.0
    desc_weight: float = 1.0
    desc_min: float | None = DESC_MIN
    edge_weight: float = 1.0
    orient_weight: float = 1.5
    dense_candidates: int = 60
    orient_rounds: int = 1
    orient_limbs: bool = True
    refine: int = 2
    refine_options: int = 4
    extremes: bool = True
    elbows: bool = True
    knees: bool = True
    crotch: bool = True
    shoulders: bool = True
    bent_elbows: bool = True
    hanging_elbows: bool = True
    mirror_augment: bool = True
    covariance: str = "fixed"
    inference: str = "numpy"
    seed: int = 0
    train_features: FeatureParams | None = None

    def __post_init__(self):
        self.graph = load_graph(self.graph)
        if self.covariance not in COVARIANCES:
            raise InputError(f"unknown covariance estimator {self.covariance!r}",
                             hint=f"one of {', '.join(COVARIANCES)}")
        self.info_: dict = {}
        self.orient_cond_: dict[int, ConditionalGaussian] | None = None
        self.orient_: list[Gaussian] | None = None

    # ------------------------------------------------------------------ training
    def item_features(self, item, cache: FeatureCache | None = None, landmarks: bool = True,
                      params: FeatureParams | None = None) -> ScanFeatures:
        """Features of a database item (with its landmarks as query points), cached if a cache is given."""
        params = params or self.features

        def compute_base():
            scan = item.load_scan()
            return compute_features(scan.vertices, scan.faces, scan.normals, params)

        if not landmarks:
            return compute_base() if cache is None else cache.get(item.mesh, params, compute_base)
        q = item.landmarks_m
        if cache is None:
            scan = item.load_scan()
            return compute_features(scan.vertices, scan.faces, scan.normals, params, query_points=q)

        def compute_with_queries():
            # Sample features are cached on their own (shared with prediction-only runs); the
            # landmarks only add one heat solve each.
            base = cache.get(item.mesh, params, compute_base)
            scan = item.load_scan()
            return add_queries(base, scan.vertices, scan.faces, q, params, normals=scan.normals)

        return cache.get(item.mesh, params, compute_with_queries, query_points=q)

    def fit(self, database, cache: FeatureCache | None = None, progress: bool = False) -> LandmarkModel:
        """Learn from a :class:`~data_schema.database.LandmarkDatabase` (or any iterable of items)."""
        from tqdm import tqdm

        items = list(database)
        if len(items) < 2:
            raise InputError(f"a landmark model needs at least 2 training meshes, got {len(items)}")
        params = self.train_features or self.features
        feats = [self.item_features(it, cache, params=params)
                 for it in tqdm(items, desc="training features", disable=not progress, unit="mesh")]
        self.info_ = {"n_train": len(items), "database": getattr(database, "name", ""),
                      "train_n_samples": params.n_samples}
        return self.fit_features(feats)

    def fit_features(self, feats: list[ScanFeatures]) -> LandmarkModel:
        """Learn from precomputed features whose query points are the 14 landmarks."""
        lms = np.stack([f.query_coords for f in feats])            # (M, 14, 3)
        descs = np.stack([f.query_descriptors for f in feats])     # (M, 14, R)
        clouds = [f.canonical.coords for f in feats]
        if lms.shape[1] != N_LANDMARKS:
            raise InputError("training features must have the 14 landmarks as query points")
        orient, limbs = [], []
        for f in feats:
            frame = body_frame(f.query_points)
            if frame is not None:
                orient.append(oriented_normals(f.query_normals, frame))
                limbs.append(limb_directions(f.query_points, frame))
        orient, limbs = np.stack(orient), np.stack(limbs)           # (M', 14, 3) each
        if self.mirror_augment:
            refl = np.array([-1.0, 1.0, 1.0])
            lms = np.concatenate([lms, lms[:, MIRROR_PERMUTATION] * refl])
            descs = np.concatenate([descs, descs[:, MIRROR_PERMUTATION]])
            orient = np.concatenate([orient, orient[:, MIRROR_PERMUTATION] * MIRROR_SIGNS])
            limbs = np.concatenate([limbs, limbs[:, MIRROR_PERMUTATION] * MIRROR_SIGNS])
            clouds = clouds + [c * refl for c in clouds]
        aligned, transforms, ref = generalized_procrustes(lms, allow_reflection=True)
        # Express the common frame along the mean layout's principal axes, centred (cosmetic, stable).
        c0 = ref.mean(axis=0)
        _, _, vt = np.linalg.svd(ref - c0)
        rot = vt.T
        if np.linalg.det(rot) < 0:
            rot[:, -1] *= -1
        aligned = (aligned - c0) @ rot
        self.mean_ = aligned.mean(axis=0)
        cv = self.covariance
        self.loc_ = [fit_gaussian(aligned[:, l], LOCATION_FLOOR, cv) for l in range(N_LANDMARKS)]
        self.desc_ = [fit_gaussian(descs[:, l], DESCRIPTOR_FLOOR, cv) for l in range(N_LANDMARKS)]
        self.edge_ = [fit_gaussian(aligned[:, j] - aligned[:, i], LOCATION_FLOOR, cv) for i, j in self.graph.edges]
        self.orient_ = [fit_gaussian(orient[:, l], ORIENT_FLOOR, cv) for l in range(N_LANDMARKS)]
        self.orient_cond_ = ({l: ConditionalGaussian.fit(orient[:, l], limbs[:, l], ORIENT_FLOOR, cv)
                              for l in LIMB_PARTNER_INDEX}
                             if self.orient_limbs and len(orient) > 3 else None)
        rng = np.random.default_rng(self.seed)
        pooled = np.concatenate([((c @ r + t) - c0) @ rot for c, (r, t) in zip(clouds, transforms)])
        take = rng.choice(len(pooled), size=min(REFERENCE_CLOUD_POINTS, len(pooled)), replace=False)
        self.ref_cloud_ = pooled[take]
        self._prepare()
        resid = np.linalg.norm(aligned - self.mean_, axis=2).mean()
        log.info("trained on %d bodies (%d with mirror images); mean landmark spread %.3f (canonical units)",
                 len(feats), len(lms), resid)
        return self

    def _prepare(self):
        self._tree = cKDTree(self.ref_cloud_)
        self._order = min_fill_order(N_LANDMARKS, list(self.graph.edges))
        width = elimination_width(N_LANDMARKS, list(self.graph.edges), self._order)
        self.k_ = int(min(self.n_candidates, max(2, np.floor(MAX_TABLE ** (1.0 / width)))))

    def _check_fitted(self):
        if not hasattr(self, "mean_"):
            raise InputError("the landmark model is not trained", hint="call fit() or LandmarkModel.load()")

    # ------------------------------------------------------------------ prediction
    def predict(self, scan, progress=None) -> list[LandmarkOption]:
        """The 8 options for a :class:`~data_schema.scan.Scan`, best first."""
        self._check_fitted()
        ft = compute_features(scan.vertices, scan.faces, scan.normals, self.features, progress=progress)
        return self.predict_features(ft, mesh=(scan.vertices, scan.faces))

    def predict_features(self, ft: ScanFeatures, mesh: tuple[np.ndarray, np.ndarray] | None = None
                         ) -> list[LandmarkOption]:
        """The 8 options from precomputed features, best first.

        Parameters
        ----------
        ft : the scan's features (:func:`~lmnet.features.compute_features`).
        mesh : the scan's ``(vertices (n, 3), faces (m, 3))``, the mesh ``ft`` was computed from.
            Needed for the tip refinement (``extremes``); without it the tips stay where the
            network put them.
        """
        self._check_fitted()
        y = ft.canonical.coords
        first = []
        for flip in FLIPS:
            x0 = y * flip
            r, t, _ = icp(x0, self._tree, self.ref_cloud_)
            x = x0 @ r + t
            chosen, value = self._solve(x, ft.descriptors)
            first.append((flip, x, chosen, value))
        ranked = sorted(range(len(first)), key=lambda k: -self._score(ft, *first[k][2:]))
        dense_tree = cKDTree(ft.vertex_coords) if self.dense_candidates > 0 else None
        if self.extremes and mesh is not None:
            mesh_v = np.asarray(mesh[0], float)
            graph = edge_graph(mesh_v, mesh[1])
            scale = surface_scale(mesh_v, mesh[1])
            rims = np.unique(open_edges(mesh[1]))   # a limb ending at a cut keeps its network joints
            paths: dict = {}      # fingertip -> path lengths, shared by the options (place_shoulders)
        options = []
        for rank, k in enumerate(ranked):
            flip, x, chosen, value = first[k]
            for _ in range(self.refine if rank < self.refine_options else 0):
                r2, t2 = procrustes(x[chosen], self.mean_)
                x2 = x @ r2 + t2
                c2, v2 = self._solve(x2, ft.descriptors)
                if v2 <= value + MAP_GAIN_TOL:
                    break
                x, chosen, value = x2, c2, v2
            orient_g = self._option_orient(ft.sample_points[chosen])
            if self.orient_weight > 0 and orient_g is not None:
                x, chosen, value = self._orient_pass(ft, x, chosen, orient_g)
            pts, normals, vids = ft.sample_points[chosen], ft.normals[chosen], ft.sample_vertex[chosen]
            desc = ft.descriptors[chosen]
            if dense_tree is not None:
                pts, normals, vids, value, desc = self._dense_pass(ft, y, x, chosen, dense_tree, orient_g)
            chi = chirality(pts, normals)
            if self.extremes and mesh is not None:
                pts, vids = refine_extremes(mesh_v, graph, pts, vids, ExtremeParams())
                if self.elbows:
                    pts, vids = place_elbows(mesh_v, graph, scale, pts, vids, rims=rims)
                    if self.bent_elbows or self.hanging_elbows:
                        pts, vids = place_elbows_around(mesh_v, graph, pts, vids, paths=paths, bent=self.bent_elbows,
                                                        hanging=self.hanging_elbows)
                if self.knees:
                    pts, vids = place_knees(mesh_v, graph, scale, pts, vids, rims=rims)
                if self.crotch:
                    pts, vids = place_crotch(mesh_v, graph, pts, vids)
                if self.shoulders:
                    pts, vids = place_shoulders(mesh_v, graph, pts, vids, rims, paths=paths)
            unfloored = float(value + self.chirality_weight * chi)
            options.append(LandmarkOption(points=pts.copy(), score=unfloored + self._floor_gain(desc),
                                          flip=flip.copy(), vertex_ids=vids.copy(),
                                          map_score=float(value), chirality=chi,
                                          unfloored_score=unfloored))
        options.sort(key=lambda o: -o.score)
        return options

    def _option_orient(self, points: np.ndarray) -> list[Gaussian] | None:
        """The oriented-normal Gaussians for an option whose first-pass landmarks are ``points``:
        the trained ones, with the limb-conditioned ones (if any) given that option's limb directions."""
        if self.orient_ is None:
            return None
        gauss = list(self.orient_)
        frame = body_frame(points) if self.orient_cond_ else None
        if frame is not None:
            d = limb_directions(points, frame)
            for l, cond in self.orient_cond_.items():
                gauss[l] = cond.given(d[l])
        return gauss

    def _orient_pass(self, ft: ScanFeatures, x: np.ndarray, chosen: np.ndarray, orient_g: list[Gaussian]):
        """Second pass: re-solve with the oriented-normal term (Gaussians ``orient_g``) in the frame of ``chosen``."""
        value = -np.inf
        for it in range(self.orient_rounds):
            frame = body_frame(ft.sample_points[chosen])
            if frame is None:
                break
            x2 = x
            if it:
                r2, t2 = procrustes(x[chosen], self.mean_)
                x2 = x @ r2 + t2
            c2, v2 = self._solve(x2, ft.descriptors, oriented_normals(ft.normals, frame), orient_g)
            if it and v2 <= value + MAP_GAIN_TOL:
                break
            x, chosen, value = x2, c2, v2
        if not np.isfinite(value):
            value = self._solve(x, ft.descriptors)[1]
        return x, chosen, value

    def _dense_pass(self, ft: ScanFeatures, y: np.ndarray, x: np.ndarray, chosen: np.ndarray, tree: cKDTree,
                    orient_g: list[Gaussian] | None = None):
        """Sub-sample refinement of one option (see the module docstring).

        ``y``: the sample's canonical coordinates, ``x``: the option's aligned ones (a rigid motion,
        possibly with a reflection, of ``y``), ``tree``: a KD-tree of ``ft.vertex_coords``.
        Returns (points, normals, input-mesh vertex ids, MAP value, (14, R) descriptors of the choice).
        """
        r, t = procrustes(y, x, allow_reflection=True)
        k = min(self.dense_candidates, self.k_, len(ft.vertex_coords))   # k_: the table-size cap
        _, cand = tree.query(y[chosen], k=k)               # rigid motions keep nearest neighbours
        cand = np.asarray(cand).reshape(N_LANDMARKS, k)
        xv = ft.vertex_coords[cand] @ r + t                 # (14, k, 3)
        dv = ft.descriptors[ft.vertex_cell[cand]]           # (14, k, R)
        frame = body_frame(ft.sample_points[chosen])
        use_orient = self.orient_weight > 0 and orient_g is not None and frame is not None
        on = oriented_normals(ft.vertex_normals[cand], frame) if use_orient else None
        a, value = self._map(*self._tables(xv, dv, on, orient_g))
        w = cand[np.arange(N_LANDMARKS), a]
        vids = ft.vertex_ids[w]
        return ft.vertex_points[w], ft.vertex_normals[w], vids, float(value), dv[np.arange(N_LANDMARKS), a]

    def _score(self, ft: ScanFeatures, chosen: np.ndarray, value: float) -> float:
        return value + self.chirality_weight * chirality(ft.sample_points[chosen], ft.normals[chosen])

    def potentials(self, x: np.ndarray, desc: np.ndarray, orient: np.ndarray | None = None,
                   orient_g: list[Gaussian] | None = None):
        """Candidates (14, K) and log-potential tables for canonical coordinates ``x`` (N, 3).

        ``orient``: (N, 3) oriented normals of the sample (adds the oriented-normal term, with the
        Gaussians ``orient_g``, default the trained unconditioned ones).
        """
        tree = cKDTree(x)
        k = min(self.k_, len(x))
        _, cand = tree.query(self.mean_, k=k)
        cand = np.asarray(cand).reshape(N_LANDMARKS, k)
        on = None
        if orient is not None:
            on = orient[cand]
            orient_g = orient_g if orient_g is not None else self.orient_
        return (cand, *self._tables(x[cand], desc[cand], on, orient_g))

    def _floor_gain(self, desc: np.ndarray) -> float:
        """What the ``desc_min`` floor added to the score of one assignment, whose 14 landmarks'
        descriptors are ``desc`` (14, R): zero when every one lies above the floor."""
        if self.desc_min is None:
            return 0.0
        raw = np.array([self.desc_[l].logpdf(desc[l][None])[0] for l in range(N_LANDMARKS)])
        return float(self.desc_weight * np.maximum(self.desc_min - raw, 0.0).sum())

    def _tables(self, xc: np.ndarray, dc: np.ndarray, oc: np.ndarray | None = None,
                orient_g: list[Gaussian] | None = None) -> tuple[list[np.ndarray], dict]:
        """Log-potential tables of the Markov network over given candidates.

        Parameters
        ----------
        xc : (14, K, 3) the candidates' canonical coordinates (aligned to the model's frame).
        dc : (14, K, R) their descriptors.
        oc : (14, K, 3) their oriented normals, or None (no oriented-normal term).
        orient_g : the 14 oriented-normal Gaussians to score ``oc`` with (with ``oc``).

        Returns
        -------
        unary : 14 arrays (K,); pairwise : ``{(i, j): (K, K)}`` over the graph's edges.
        """
        unary = [self.desc_weight * self.desc_[l].logpdf(dc[l]) + self.loc_weight * self.loc_[l].logpdf(xc[l])
                 for l in range(N_LANDMARKS)]
        if oc is not None:
            unary = [u + self.orient_weight * orient_g[l].logpdf(oc[l]) for l, u in enumerate(unary)]
        pairwise = {(i, j): self.edge_weight * self.edge_[e].logpdf(xc[j][None, :, :] - xc[i][:, None, :])
                    for e, (i, j) in enumerate(self.graph.edges)}
        return unary, pairwise

    def _solve(self, x: np.ndarray, desc: np.ndarray, orient: np.ndarray | None = None,
               orient_g: list[Gaussian] | None = None) -> tuple[np.ndarray, float]:
        cand, unary, pairwise = self.potentials(x, desc, orient, orient_g)
        a, value = self._map(unary, pairwise)
        return cand[np.arange(N_LANDMARKS), a], float(value)

    def _map(self, unary, pairwise) -> tuple[np.ndarray, float]:
        """Exact MAP assignment and its value with the configured solver."""
        if self.inference == "pgmpy":
            from .inference import energy
            a = map_pgmpy(unary, pairwise, self._order)
            return a, float(energy(a, unary, pairwise))
        a, value = map_max_sum(unary, pairwise, self._order)
        return a, float(value)

    # ------------------------------------------------------------------ persistence
    def _header(self) -> dict:
        return {"format": MODEL_FORMAT, "version": MODEL_VERSION, "graph": self.graph.to_json(),
                "n_candidates": self.n_candidates,
                "features": {"n_samples": self.features.n_samples, "radii": list(self.features.radii),
                             "max_vertices": self.features.max_vertices},
                "chirality_weight": self.chirality_weight, "loc_weight": self.loc_weight,
                "desc_weight": self.desc_weight, "desc_min": self.desc_min, "edge_weight": self.edge_weight,
                "orient_weight": self.orient_weight if self.orient_ is not None else 0.0,
                "orient_rounds": self.orient_rounds, "orient_limbs": self.orient_cond_ is not None,
                "dense_candidates": self.dense_candidates, "refine": self.refine, "refine_options": self.refine_options,
                "extremes": self.extremes, "elbows": self.elbows, "knees": self.knees, "crotch": self.crotch,
                "shoulders": self.shoulders, "bent_elbows": self.bent_elbows,
                "hanging_elbows": self.hanging_elbows,
                "mirror_augment": self.mirror_augment, "covariance": self.covariance, "seed": self.seed,
                "info": self.info_,
                "landmark_order": list(LANDMARK_NAMES)}

    def save(self, path: str | Path) -> Path:
        """Write the model as one NPZ (JSON header + arrays), atomically."""
        self._check_fitted()
        path = Path(path)
        arrays = {
            "header": np.frombuffer(json.dumps(self._header()).encode(), dtype=np.uint8),
            "mean": self.mean_,
            "loc_mean": np.stack([g.mean for g in self.loc_]), "loc_cov": np.stack([g.cov for g in self.loc_]),
            "desc_mean": np.stack([g.mean for g in self.desc_]), "desc_cov": np.stack([g.cov for g in self.desc_]),
            "edge_mean": np.stack([g.mean for g in self.edge_]), "edge_cov": np.stack([g.cov for g in self.edge_]),
            "ref_cloud": self.ref_cloud_.astype(np.float32),
        }
        if self.orient_ is not None:
            arrays["orient_mean"] = np.stack([g.mean for g in self.orient_])
            arrays["orient_cov"] = np.stack([g.cov for g in self.orient_])
        if self.orient_cond_:
            conds = list(self.orient_cond_.items())
            arrays["cond_landmark"] = np.array([l for l, _ in conds], dtype=np.int64)
            for key in ("mean_n", "mean_d", "gain", "cov"):
                arrays[f"cond_{key}"] = np.stack([getattr(c, key) for _, c in conds])
        # through a file object: numpy adds ".npz" to a name without it (and the file named stays empty)
        with atomic_path(path) as tmp, open(tmp, "wb") as fh:
            np.savez_compressed(fh, **arrays)
        return path

    @classmethod
    def load(cls, path: str | Path) -> LandmarkModel:
        """Read a model written by :meth:`save`; raises InputError subclasses for bad files."""
        path = Path(path)
        with reading_npz(path, "landmark model", hint="train one with 'bodycorr train DB --out MODEL'",
                         error=CorruptFileError) as a:
            header = json.loads(bytes(a["header"]).decode())
            arr = {k: np.asarray(a[k], dtype=float) for k in a.files if k != "header"}
        if header.get("format") != MODEL_FORMAT:
            raise SchemaError(f"not a landmark model (format {header.get('format')!r})", path=path)
        if header.get("version") not in READABLE_VERSIONS:
            raise SchemaError(f"landmark model version {header.get('version')} is not supported "
                              f"(this bodycorr reads version {MODEL_VERSION})", path=path,
                              hint="retrain it with 'bodycorr train'")
        g = header["graph"]
        fp = header["features"]
        m = cls(graph=graph_from_edges(g["edges"], name=g.get("name", "custom")),
                n_candidates=header["n_candidates"],
                features=FeatureParams(n_samples=fp["n_samples"], radii=tuple(fp["radii"]),
                                       max_vertices=fp["max_vertices"]),
                chirality_weight=header["chirality_weight"], loc_weight=header["loc_weight"],
                desc_weight=header["desc_weight"], desc_min=header.get("desc_min", DESC_MIN),
                edge_weight=header["edge_weight"],
                orient_weight=header.get("orient_weight", 0.0), orient_rounds=header.get("orient_rounds", 1),
                orient_limbs=header.get("orient_limbs", False),
                dense_candidates=header.get("dense_candidates", 60), refine=header["refine"],
                refine_options=header.get("refine_options", 4),
                extremes=header.get("extremes", True), elbows=header.get("elbows", True),
                knees=header.get("knees", False), crotch=header.get("crotch", True),
                shoulders=header.get("shoulders", True), bent_elbows=header.get("bent_elbows", True),
                hanging_elbows=header.get("hanging_elbows", True),
                mirror_augment=header["mirror_augment"], covariance=header.get("covariance", "fixed"),
                seed=header["seed"])
        m.info_ = header.get("info", {})
        m.mean_ = arr["mean"]
        m.loc_ = [Gaussian(mu, c) for mu, c in zip(arr["loc_mean"], arr["loc_cov"])]
        m.desc_ = [Gaussian(mu, c) for mu, c in zip(arr["desc_mean"], arr["desc_cov"])]
        m.edge_ = [Gaussian(mu, c) for mu, c in zip(arr["edge_mean"], arr["edge_cov"])]
        if len(m.edge_) != len(m.graph.edges):
            raise SchemaError("landmark model: edge tables do not match its graph", path=path)
        m.ref_cloud_ = arr["ref_cloud"]
        if "orient_mean" in arr:
            m.orient_ = [Gaussian(mu, c) for mu, c in zip(arr["orient_mean"], arr["orient_cov"])]
        if "cond_landmark" in arr and m.orient_ is not None:
            cond_fields = ("mean_n", "mean_d", "gain", "cov")
            m.orient_cond_ = {int(l): ConditionalGaussian(*(arr[f"cond_{k}"][i] for k in cond_fields))
                              for i, l in enumerate(arr["cond_landmark"])}
        m._prepare()
        return m
