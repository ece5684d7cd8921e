"""What a partial scan lacks: the landmarks at the rims of its holes and cuts, and the template regions
the fit had no data for.

A scan that lost a forearm or its feet still gets all 14 landmarks from the landmark model, which
puts the missing ones at the edge of what is there (a hand on the stump of the elbow, the toes on the
cut above the ankle: 10-20 cm from the truth on FAUST bodies cut that way). A landmark at a large rim
(:func:`missing_landmarks`) is reported as missing. :func:`no_data_vertices` finds the fitted template's
vertices without scan surface under them, for the report and the viewer.

A fit can follow such a scan only where it has data (``PipelineOptions.trim_rims``: the trimmed data
term of :mod:`fitting`, the missing landmarks left out: :func:`posture_settings`, :func:`left_out`).
It is not the default: on FAUST bodies cut that way the pull onto the cut, and the landmark on it, tell
the fit where the limb ends, and without them the remaining surface fitted worse. By default a missing
tip only loses the extra weight of a precise one (:func:`tip_weights`).

A body seen from one side only (a single view, ``Scan.meta["single_view"]``) gets its landmarks on the
body :mod:`data_schema.single_view` completed behind it (:func:`landmark_options`) and is fitted with
the trimmed data term (:func:`options_for`): the visible side holds the fit, the hidden side follows
the shape space; its silhouette is no cut, so no landmark is missing at it (:func:`scan_rims`).

A standing leg whose foot is cut off is fitted with its knee and heel where the template's proportions
put them from the crotch and the cut (:func:`cut_leg_targets`, ``PipelineOptions.cut_legs``): the model
puts such a knee 6-10 cm up the thigh and the heel on the stump. An arm cut near the elbow is fitted with
its elbow at the other upper arm's length from the shoulder and no hand target (:func:`cut_arm_targets`,
``PipelineOptions.cut_arms``): the model puts that hand on the stump, and the fit folded the forearm back
onto the upper arm to reach it; a hand cut at the wrist loses its data and its target goes on along the
forearm.
"""
from __future__ import annotations

from dataclasses import replace

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from data_schema.landmarks import LANDMARK_INDEX, LANDMARK_NAMES, front_direction
from data_schema.skeleton import BONE_NAMES, JOINT_NAMES
from fitting.rig import data_free_vertices
from fitting.surface import SurfaceQuery, open_edges

#: The perimeter from which a rim (a closed loop of open edges) can stand where a body part is missing:
#: a wrist is 15-18 cm around, an ankle 20-25 cm; smaller holes (armpits, scanner gaps) hide nothing
#: a landmark marks.
LARGE_RIM_M = 0.15
#: A predicted landmark this close to a large rim stands at the edge of surface that is not there...
AT_RIM_M = 0.03
#: ... and a tip (:data:`TIPS`: the model puts it at the end of what is there, the middle of a
#: stump's end, up to ~6 cm from its rim on FAUST bodies cut at the wrist) this close.
TIP_AT_RIM_M = 0.08
#: The landmarks at the body's extremities: the hands, heels and toes.
TIPS = ("r_hand", "l_hand", "r_heel", "l_heel", "r_toe", "l_toe")
#: The two landmarks of one foot: when one is missing, the other one within :data:`FOOT_REACH_M` of the
#: same rim is too (the heel and the toe of a foot cut at the ankle).
SAME_FOOT = {"r_heel": "r_toe", "r_toe": "r_heel", "l_heel": "l_toe", "l_toe": "l_heel"}
FOOT_REACH_M = 0.15
#: A fitted vertex has no data when its closest scan point lies on a rim at least this far away, or
#: when it lies this close to a missing landmark on the rest template (a hand is ~19 cm long, a foot ~25).
NO_DATA_M = 0.005
#: A single view's landmark this far (meters) from its visible side stands on the made-up side.
HIDDEN_M = 0.02
#: Landmarks a single view leaves out of its fit (reported missing): the elbows, knees and heels sit at
#: the back of the joint, which a camera in front does not see, and the model, which sees a completed
#: body, put them on the seen front; their pull bent the fitted limbs (FAUST front views, poses 1 and 7:
#: 4.7 -> 4.1 cm; the shoulders left out too: 4.5; benchmarks/RESULTS.md, "One side missing").
SINGLE_VIEW_JOINTS = ("r_elbow", "l_elbow", "r_knee", "l_knee", "r_heel", "l_heel")
MISSING_REGION_M = 0.08


def rims(vertices: np.ndarray, faces: np.ndarray) -> list[tuple[np.ndarray, float]]:
    """The closed loops of open edges of a mesh: ``[(vertex ids, perimeter in the mesh's units)]``.

    The loops are the connected components of the open edges (scipy); trimesh's ``outline`` would build
    a path object with its own vertex handling for what is two arrays here.
    """
    v = np.asarray(vertices, float)
    e = open_edges(faces)
    if len(e) == 0:
        return []
    graph = sp.coo_matrix((np.ones(len(e)), (e[:, 0], e[:, 1])), shape=(len(v), len(v)))
    _, label = connected_components(graph, directed=False)
    edge_label = label[e[:, 0]]
    length = np.linalg.norm(v[e[:, 0]] - v[e[:, 1]], axis=1)
    out = []
    for lab in np.unique(edge_label):
        mine = edge_label == lab
        out.append((np.unique(e[mine].ravel()), float(length[mine].sum())))
    return out


def scan_rims(scan) -> list[tuple[np.ndarray, float]]:
    """The :func:`rims` of a :class:`~data_schema.scan.Scan` that can stand where the body lacks a part:
    none on a single view, whose rims are its silhouette and the outlines of parts hidden behind
    nearer ones (hands on the hips hide the hips), not cuts."""
    return [] if scan.meta.get("single_view") is not None else rims(scan.vertices, scan.faces)


def landmark_options(model, scan) -> list:
    """The landmark model's options (``lmnet.LandmarkOption``, best first) for a scan.

    A single view's are predicted on its completed body (the network's features are a closed body's:
    on the visible side alone it put the head top on the chin), each vertex id on the made-up side
    moved to the scan's vertex nearest the landmark; the points stay where the model put them.
    """
    from data_schema.scan import Scan, vertex_normals

    body = scan.meta.get("single_view")
    if body is None:
        return list(model.predict(scan))
    whole = Scan(vertices=body["vertices"], faces=body["faces"], units=scan.units, path=scan.path,
                 normals=vertex_normals(body["vertices"], body["faces"]))
    n = scan.n_vertices
    return [replace(o, vertex_ids=np.where(np.asarray(o.vertex_ids) < n, o.vertex_ids,
                                           scan.kdtree.query(np.asarray(o.points, float))[1]))
            for o in model.predict(whole)]


def options_for(scan, opts):
    """The pipeline options for this scan: a single view is fitted with the trimmed data term
    (``trim_rims``), since its hidden side has no data, the dense stage told which side faces the
    camera (``facing``), and without ``cut_legs`` (its feet are there, only hidden in part)."""
    body = scan.meta.get("single_view")
    if body is None:
        return opts
    facing = [float(c) for c in body["camera"]]
    return replace(opts, trim_rims=True, cut_legs=False, shape={"facing": facing, **opts.shape})


def scan_missing_landmarks(scan, landmarks: np.ndarray, loops: list | None = None) -> tuple[str, ...]:
    """:func:`missing_landmarks`, and on a single view also the landmarks farther than
    :data:`HIDDEN_M` from the visible side (the model placed them on the made-up side, where nothing
    tells where they are) and the :data:`SINGLE_VIEW_JOINTS`."""
    missing = set(missing_landmarks(scan.vertices, scan.faces, landmarks, scan_rims(scan) if loops is None else loops))
    if scan.meta.get("single_view") is not None:
        gap = scan.kdtree.query(np.asarray(landmarks, float))[0]
        missing |= {n for n, d in zip(LANDMARK_NAMES, gap) if d > HIDDEN_M} | set(SINGLE_VIEW_JOINTS)
    return tuple(n for n in LANDMARK_NAMES if n in missing)


def missing_landmarks(vertices: np.ndarray, faces: np.ndarray, landmarks: np.ndarray,
                      loops: list | None = None) -> tuple[str, ...]:
    """Names of the landmarks (14, 3) that stand where the scan (meters) has no surface, in canonical
    order: within :data:`AT_RIM_M` (a tip: :data:`TIP_AT_RIM_M`) of a rim of at least
    :data:`LARGE_RIM_M`, with the other landmark of a foot (:data:`SAME_FOOT`).

    The rule is geometric: a scan with open soles (a standing scanner's blind spot) loses its heels
    and toes too, a hole at the top of the head its head landmark; the fit then goes by the surface
    around them. ``loops``: the scan's :func:`rims` when already found (one scan, many options).
    """
    v = np.asarray(vertices, float)
    lm = np.asarray(landmarks, float)
    reach = np.array([TIP_AT_RIM_M if n in TIPS else AT_RIM_M for n in LANDMARK_NAMES])
    missing = set()
    for ids, perimeter in (rims(v, faces) if loops is None else loops):
        if perimeter < LARGE_RIM_M:
            continue
        d = np.linalg.norm(lm[:, None, :] - v[ids][None], axis=2).min(axis=1)
        near = {LANDMARK_NAMES[i] for i in np.flatnonzero(d <= reach)}
        for name in list(near):
            other = SAME_FOOT.get(name)
            if other is not None and d[LANDMARK_INDEX[other]] <= FOOT_REACH_M:
                near.add(other)
        missing |= near
    return tuple(n for n in LANDMARK_NAMES if n in missing)


#: A leg without its foot gets :func:`cut_leg_targets` only when it points this close to the body's down
#: (cosine; 45 degrees): the template's rest proportions carry over to a standing leg, not to a raised
#: one (FAUST pose 7's raised leg: the heel 7-12 cm off, no better than the stump's end).
LEG_DOWN_COS = 0.7
#: The feet: (heel, toe, knee) landmark names per side.
FEET = (("r_heel", "r_toe", "r_knee"), ("l_heel", "l_toe", "l_knee"))


def cut_leg_targets(points: np.ndarray, missing, vertices: np.ndarray, loops: list, template
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fit targets for a scan whose feet are cut off: the knee and the heel of each standing leg without
    its foot put where the template's proportions put them, the missing toe left out, and the template's
    foot past the stump marked as without data.

    The landmark model has never seen a leg without its foot: it puts the heel on the stump's end (fitted
    there it pulls the template's heel up to the cut and shortens the shin by what was cut) and the knee
    6-10 cm up the thigh (FAUST, feet cut 8 cm above the heels). Taking the cut for the ankle, along the
    leg's axis from the crotch to the centre of the rim nearest to the predicted heel the knee goes to the
    template's share of that length (its knee's share of the crotch-to-ankle-joint distance, rest pose);
    from there the heel goes by the template's knee-to-heel offset, carried in the shin's frame (axis to
    the ankle joint / to the rim's centre, turned to face the body's front) and scaled by the legs'
    lengths (crotch to rim over crotch to ankle joint). A leg is handled only when its heel is missing,
    its knee, the crotch and the head are not, the leg points down (:data:`LEG_DOWN_COS`) and the moved
    heel lies beyond the rim along the shin. The template vertices of its shin and foot (largest skinning
    weight) farther from the knee landmark than the stump reaches (knee target to the rim's centre, scaled
    by the legs' lengths) have no data (:func:`beyond_stump`): pulled onto the cut by the fits, the
    template's foot was squashed into the stump's end and the scan above the cut was matched to the
    template's foot (FAUST, feet cut 8 cm above the heels: the ground truth within 15 cm of a heel 10 cm
    off the whole meshes' fits).

    Parameters
    ----------
    points : (14, 3) the option's predicted landmarks, meters.
    missing : names of its missing landmarks (:func:`missing_landmarks`).
    vertices : (n, 3) the scan's vertices, meters.
    loops : the scan's :func:`rims`.
    template : the template (rest landmarks and joints).

    Returns
    -------
    targets : (14, 3) the landmarks to fit (a copy of ``points``, knees and heels moved, a missing toe
        where the template's offset from the knee puts it, as the heel).
    factor : (14,) weight factor: 0 for the missing toe of a moved leg, 1 otherwise.
    without_data : (n_template,) bool, the template vertices past the stumps of the moved legs.
    """
    targets = np.array(points, float)
    factor = np.ones(len(LANDMARK_NAMES))
    without = np.zeros(len(template.vertices), bool)
    centres = large_rim_centres(vertices, loops)
    if not len(centres) or "crotch" in missing or "head" in missing:
        return targets, factor, without
    rest = np.asarray(template.vertices, float)[template.landmark_ids]
    joints = np.asarray(template.joints, float)
    cr = targets[LANDMARK_INDEX["crotch"]]
    rest_cr = rest[LANDMARK_INDEX["crotch"]]
    down = cr - targets[LANDMARK_INDEX["head"]]
    down /= max(np.linalg.norm(down), 1e-12)
    for heel, toe, knee in FEET:
        h, t, k = LANDMARK_INDEX[heel], LANDMARK_INDEX[toe], LANDMARK_INDEX[knee]
        if heel not in missing or knee in missing:
            continue
        c = centres[np.argmin(np.linalg.norm(centres - targets[h], axis=1))]
        leg = np.linalg.norm(c - cr)
        ankle = joints[JOINT_NAMES.index(knee[0] + "_ankle")]
        rest_leg = np.linalg.norm(ankle - rest_cr)
        if leg < 1e-6 or (c - cr) @ down < LEG_DOWN_COS * leg:
            continue   # a raised or folded leg: the rest pose's proportions would not carry over
        axis = (c - cr) / leg
        share = (rest[k] - rest_cr) @ (ankle - rest_cr) / rest_leg ** 2
        knee_at = targets[k] + (share * leg - (targets[k] - cr) @ axis) * axis
        rest_frame = _shin_frame(ankle - rest[k], front_direction(rest))
        frame = _shin_frame(c - knee_at, front_direction(targets))
        if rest_frame is None or frame is None:
            continue
        moved = knee_at + (leg / rest_leg) * (frame.T @ (rest_frame @ (rest[h] - rest[k])))
        if (moved - knee_at) @ frame[0] <= (c - knee_at) @ frame[0]:
            continue   # the rim lies beyond where the heel would be: not a foot cut off
        targets[k], targets[h] = knee_at, moved
        if toe in missing:
            # weight 0: the toe only places the initial skeleton, whose foot then is the template's
            # (left on the stump, it pointed the foot down)
            targets[t] = knee_at + (leg / rest_leg) * (frame.T @ (rest_frame @ (rest[t] - rest[k])))
            factor[t] = 0.0
        without |= beyond_stump(template, (knee[:2] + "shin", knee[:2] + "foot"), rest[k],
                                np.linalg.norm(c - knee_at) * rest_leg / leg)
    return targets, factor, without


def large_rim_centres(vertices: np.ndarray, loops: list) -> np.ndarray:
    """(k, 3) the centres (mean of their vertices) of the :func:`rims` ``loops`` of at least
    :data:`LARGE_RIM_M`: where a limb may have been cut off."""
    v = np.asarray(vertices, float)
    return np.array([v[ids].mean(axis=0) for ids, perimeter in loops if perimeter >= LARGE_RIM_M]).reshape(-1, 3)


def beyond_stump(template, bones, origin: np.ndarray, reach: float) -> np.ndarray:
    """(n,) bool: the template vertices whose largest skinning weight is on one of ``bones`` (names) and
    that lie farther than ``reach`` (meters, rest pose) from ``origin`` (3,): a limb's part past the end
    of its stump on the scan."""
    bone = np.argmax(np.asarray(template.weights), axis=1)
    on = np.isin(bone, [BONE_NAMES.index(b) for b in bones])
    return on & (np.linalg.norm(np.asarray(template.vertices, float) - origin, axis=1) > reach)


#: The arms: (shoulder, elbow, hand) landmark names per side.
ARMS = (("r_shoulder", "r_elbow", "r_hand"), ("l_shoulder", "l_elbow", "l_hand"))
#: :func:`cut_arm_targets` moves the elbow of an arm whose stump ends (the centre of the rim nearest its
#: predicted hand) within this share of the forearm's length (elbow to fingertip, the template's
#: proportion) of the moved elbow. A longer stump holds the forearm itself and places the elbow: a hand
#: cut at the wrist, or the rim a point cloud's trimmed surface leaves at the fingers. Measured on FAUST:
#: the forearm cut just below the elbow gives 0.10-0.38 (the best option of each of the 50 scans); point
#: clouds whose hand stands at a trimmed rim 0.33-0.47 (their elbows moved, 4 of 6 fitted 0.4-2.2 cm
#: worse). The bound is set between, and so is close to both.
SHORT_STUMP = 0.4


def cut_arm_targets(points: np.ndarray, missing, vertices: np.ndarray, loops: list, template, *,
                    long_stumps: bool = True, cut_rims=()) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fit targets for a scan whose forearm or hand is cut off: the elbow of each arm without its hand
    put at the upper arm's length from the shoulder, the missing hand left out, and the template's part
    of the arm beyond the stump marked as without data.

    The landmark model puts the hand of such an arm on the stump's end and the elbow up the upper arm
    (FAUST, the arm cut just below the elbow: the elbow 7-9 cm short of the shoulder-to-elbow length).
    Fitted there, the posture folds the template's forearm back so that its hand meets the stump, and
    the dense stage lays the folded forearm onto the upper arm (the arm 40% short, the correspondence
    near the elbow 29 cm off). And with the hand left free, the nearest scan points still draw the
    template's forearm onto the upper arm or the trunk, the upper arm lifted into the air to let it
    lie there. So the elbow slides along the line from the shoulder through it to the length of the
    other arm's upper arm (its shoulder and elbow predicted on a whole limb; without them, the
    template's length scaled by the head-to-crotch distance); the hand gets no target; and the template
    vertices of the forearm (largest skinning weight) farther from the elbow landmark than the stump
    reaches (elbow target to the centre of the large rim nearest the predicted hand, scaled to the
    template by the upper arm's length) have no data: the fits neither pull them nor let scan points
    pull them, so the forearm goes where the skeleton's regulariser puts it. An arm is handled when its
    hand is missing and its shoulder and elbow are not. A long stump (:data:`SHORT_STUMP`: a hand cut at
    the wrist) places the elbow itself, which stays, and the direction of the forearm: the hand's target
    goes on from the elbow through the stump's centre to the forearm's length (elbow to fingertip, the
    template's proportion), and the template's hand past the stump has no data (FAUST, the right hand cut
    at the wrist, against the whole meshes' fits: 2.70 -> 1.86 cm with no hand target; two hands cut off
    together, :mod:`bodycorr.joined`, crossed the forearms without one), unless
    ``long_stumps`` is off: on a surface reconstructed from points a hand stands at such a rim where
    trimming took the surface Poisson invented around its sparse points, the points being there (FAUST
    point clouds: 4 of 6 such scans 0.3-2.1 cm worse when handled), except at the rims of ``cut_rims``,
    where parts were cut off on purpose (:mod:`bodycorr.joined`: two hands the surface joined).

    Parameters
    ----------
    points : (14, 3) the option's landmarks to fit, meters.
    missing : names of its missing landmarks (:func:`missing_landmarks`).
    vertices : (n, 3) the scan's vertices, meters.
    loops : the scan's :func:`rims`.
    template : the template (rest landmarks, skinning weights).
    long_stumps : handle arms with a long stump too (off for a reconstructed point cloud).
    cut_rims : vertex ids on rims that are cuts (``Scan.meta["cut_rims"]``): their long stumps are
        handled whatever ``long_stumps``.

    Returns
    -------
    targets : (14, 3) a copy of ``points``, the elbows of arms cut near the elbow moved, the hands of long
        stumps put along the forearm.
    factor : (14,) weight factor: 0 for the missing hand of an arm cut near the elbow, 1 otherwise.
    without_data : (n_template,) bool, the template vertices beyond the stumps.
    """
    targets = np.array(points, float)
    factor = np.ones(len(LANDMARK_NAMES))
    tv = np.asarray(template.vertices, float)
    without = np.zeros(len(tv), bool)
    arms = cut_arms(missing)
    centres = large_rim_centres(vertices, loops) if arms else np.zeros((0, 3))
    if not len(centres):
        return targets, factor, without
    cut = np.zeros(len(vertices), bool)
    cut[np.asarray(cut_rims, np.int64)] = True
    is_cut = [bool(cut[ids].any()) for ids, perimeter in loops if perimeter >= LARGE_RIM_M]
    rest = tv[template.landmark_ids]
    at = LANDMARK_INDEX
    for side in arms:
        other = ARMS[1 - ARMS.index(side)]
        shoulder, elbow, hand = (at[n] for n in side)
        rest_length = np.linalg.norm(rest[elbow] - rest[shoulder])
        if any(n in missing for n in other):
            size = np.linalg.norm(targets[at["head"]] - targets[at["crotch"]])
            length = size / np.linalg.norm(rest[at["head"]] - rest[at["crotch"]]) * rest_length
        else:
            length = np.linalg.norm(targets[at[other[1]]] - targets[at[other[0]]])
        along = targets[elbow] - targets[shoulder]
        if np.linalg.norm(along) < 1e-6 or length < 1e-6:
            continue
        at_elbow = targets[shoulder] + length * along / np.linalg.norm(along)
        nearest = int(np.argmin(np.linalg.norm(centres - targets[hand], axis=1)))
        stump = centres[nearest]
        forearm = length * np.linalg.norm(rest[hand] - rest[elbow]) / rest_length
        if np.linalg.norm(stump - at_elbow) > SHORT_STUMP * forearm:
            if not (long_stumps or is_cut[nearest]):
                continue
            # the stump holds the forearm and places the elbow; the hand goes on along it
            at_elbow = targets[elbow]
            targets[hand] = at_elbow + forearm * (stump - at_elbow) / np.linalg.norm(stump - at_elbow)
        else:
            factor[hand] = 0.0
        targets[elbow] = at_elbow
        reach = np.linalg.norm(stump - at_elbow) * rest_length / length
        without |= beyond_stump(template, (side[0][:2] + "forearm",), rest[elbow], reach)
    return targets, factor, without


def cut_arms(missing) -> tuple[tuple[str, str, str], ...]:
    """The :data:`ARMS` that :func:`cut_arm_targets` handles: the hand ``missing``, the shoulder and
    the elbow not."""
    return tuple(a for a in ARMS if a[2] in missing and a[0] not in missing and a[1] not in missing)


def cut_limb_targets(points: np.ndarray, missing, vertices: np.ndarray, loops: list, template, *,
                     legs: bool = True, arms: bool = True, long_stumps: bool = True, cut_rims=()
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`cut_leg_targets` (``legs``) and :func:`cut_arm_targets` (``arms``, ``long_stumps``, ``cut_rims``) of one
    option: ``(targets (14, 3), factor (14,), without_data (n_template,) bool)``."""
    targets, factor = np.array(points, float), np.ones(len(LANDMARK_NAMES))
    without = np.zeros(len(template.vertices), bool)
    if legs:
        targets, factor, without = cut_leg_targets(targets, missing, vertices, loops, template)
    if arms:
        targets, arm_factor, arm_without = cut_arm_targets(targets, missing, vertices, loops, template,
                                                           long_stumps=long_stumps, cut_rims=cut_rims)
        factor, without = factor * arm_factor, without | arm_without
    return targets, factor, without


def _shin_frame(axis: np.ndarray, front: np.ndarray) -> np.ndarray | None:
    """(3, 3) rows: the unit shin axis, the body's front made normal to it, their cross product."""
    a = axis / max(np.linalg.norm(axis), 1e-12)
    f = front - (front @ a) * a
    if np.linalg.norm(f) < 1e-6 or np.linalg.norm(axis) < 1e-6:
        return None
    f /= np.linalg.norm(f)
    return np.stack([a, f, np.cross(a, f)])


def tip_weights(tip: float, other: float, missing=(), trim: bool = False, confidence=None) -> np.ndarray:
    """(14,) weights: ``tip`` for :data:`TIPS`, ``other`` for the rest; a ``missing`` landmark
    (at a rim of the scan, :func:`missing_landmarks`: not where the body part is, only
    where the scan of it ends) gets ``other``, or 0 in a ``trim`` fit. ``confidence``: (6,) in [0, 1]
    per tip (:func:`bodycorr.tips.tip_confidence`; None: all 1): a tip weighs
    ``other + confidence * (tip - other)``, so an unsure one pulls as an ordinary landmark."""
    w = np.full(len(LANDMARK_INDEX), float(other))
    c = np.ones(len(TIPS)) if confidence is None else np.clip(np.asarray(confidence, float), 0.0, 1.0)
    w[[LANDMARK_INDEX[n] for n in TIPS]] = other + c * (tip - other)
    w[[LANDMARK_INDEX[n] for n in missing]] = 0.0 if trim else other
    return w


def presence(missing) -> np.ndarray:
    """(14,) 1.0 for a landmark the scan has, 0.0 for a missing one (a weight factor for the fits)."""
    w = np.ones(len(LANDMARK_NAMES))
    w[[LANDMARK_INDEX[n] for n in missing]] = 0.0
    return w


def posture_settings(settings: dict, missing, trim: bool, factor=None) -> dict:
    """``fitting.fit_posture`` keywords ``settings``, with ``trim`` the trimmed data term and the missing
    landmarks' weights set to 0; ``factor`` (14,) scales the landmarks' weights (None: as they are)."""
    if factor is not None:
        settings = {**settings, "landmark_weight": factor * np.asarray(settings.get("landmark_weight", 1.0), float)}
    if not trim:
        return settings
    weight = presence(missing) * settings.get("landmark_weight", 1.0)
    return {"trim": True, **settings, "landmark_weight": weight}


def left_out(template, missing, trim: bool, without_data: np.ndarray | None = None) -> np.ndarray:
    """(n,) bool: the template vertices an option's ranking leaves out: for a ``trim`` fit, the parts
    around the missing landmarks (:func:`missing_regions`: they hang over no data and may lie anywhere);
    the template's interior (``template.interior``: the mouth); and ``without_data`` (:func:`cut_arm_targets`,
    :func:`cut_leg_targets`: a limb past its stump, which follows no data: counted, an option is ranked by
    where the skeleton let it hang)."""
    out = missing_regions(template, missing if trim else ())
    free = data_free_vertices(template, without_data)
    return out if free is None else out | free


def no_data_vertices(fitted: np.ndarray, scan_vertices: np.ndarray, scan_faces: np.ndarray, template=None,
                     missing=(), without_data: np.ndarray | None = None) -> np.ndarray:
    """(n,) bool: the fitted template vertices (n, 3) without scan data under them (meters).

    A vertex has no data when its closest scan point is on a rim of the scan at least
    :data:`NO_DATA_M` away, or when it lies within :data:`MISSING_REGION_M` (on the rest ``template``)
    of a ``missing`` landmark's vertex: the part the scan lost, wherever the fit put it (a hand cut off
    while resting on the hip lies on the hip's surface, not over the cut); and the ``without_data``
    vertices (a limb past its stump, :func:`cut_arm_targets`, :func:`cut_leg_targets`).
    """
    out = np.zeros(len(fitted), bool)
    if len(open_edges(scan_faces)):  # a closed scan has no rim to be away from
        hit = SurfaceQuery(scan_vertices, scan_faces).closest(np.asarray(fitted, float), rims=True)
        out = hit.on_boundary & (hit.distances >= NO_DATA_M)
    if template is not None and missing:
        out |= missing_regions(template, missing)
    if without_data is not None:
        out |= np.asarray(without_data, bool)
    return out


def missing_regions(template, missing) -> np.ndarray:
    """(n,) bool: the template vertices within :data:`MISSING_REGION_M` (rest template) of a missing
    landmark's vertex: the part of the body the scan lost."""
    rest = np.asarray(template.vertices, float)
    out = np.zeros(len(rest), bool)
    for name in missing:
        centre = rest[template.landmark_ids[LANDMARK_INDEX[name]]]
        out |= np.linalg.norm(rest - centre, axis=1) <= MISSING_REGION_M
    return out


def no_data_regions(mask: np.ndarray, weights: np.ndarray) -> dict[str, float]:
    """The share of each body part's vertices (by the bone of largest skinning weight, ``weights``
    (n, 17)) in ``mask``, for the parts that have any, largest first."""
    bone = np.argmax(np.asarray(weights), axis=1)
    total = np.bincount(bone, minlength=len(BONE_NAMES))
    hit = np.bincount(bone[np.asarray(mask, bool)], minlength=len(BONE_NAMES))
    share = {BONE_NAMES[b]: round(float(hit[b] / total[b]), 3) for b in np.flatnonzero(hit)}
    return dict(sorted(share.items(), key=lambda kv: -kv[1]))


__all__ = ["rims", "scan_rims", "landmark_options", "options_for",
           "missing_landmarks", "scan_missing_landmarks", "SINGLE_VIEW_JOINTS",
           "cut_leg_targets", "cut_arm_targets", "cut_arms", "cut_limb_targets", "beyond_stump",
           "large_rim_centres", "ARMS", "SHORT_STUMP",
           "tip_weights", "presence", "posture_settings", "left_out",
           "no_data_vertices",
           "missing_regions", "no_data_regions",
           "LARGE_RIM_M", "AT_RIM_M", "TIP_AT_RIM_M", "TIPS", "NO_DATA_M", "MISSING_REGION_M"]
