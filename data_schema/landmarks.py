"""The 14 anthropometric landmarks: the one definition used everywhere in bodycorr.

Order and names are those of the reference paper's Table 1 and of ``../shared/data``.
"Right" is the subject's own right. With ``U = head - crotch`` and
``R = r_shoulder - l_shoulder``, ``cross(U, R)`` points out of the subject's front.
"""
from __future__ import annotations

import numpy as np

LANDMARK_NAMES: tuple[str, ...] = (
    "head", "crotch",
    "r_shoulder", "r_elbow", "r_hand",
    "l_shoulder", "l_elbow", "l_hand",
    "r_knee", "r_heel", "r_toe",
    "l_knee", "l_heel", "l_toe",
)
N_LANDMARKS = len(LANDMARK_NAMES)
LANDMARK_INDEX: dict[str, int] = {n: i for i, n in enumerate(LANDMARK_NAMES)}

#: Anatomical definitions (from ../shared/data/README.md).
LANDMARK_DEFINITIONS: dict[str, str] = {
    "head": "top of the head",
    "crotch": "between the legs",
    "r_shoulder": "right acromion (top of the shoulder)",
    "r_elbow": "right outer (lateral) elbow",
    "r_hand": "tip of the right middle finger",
    "l_shoulder": "left acromion (top of the shoulder)",
    "l_elbow": "left outer (lateral) elbow",
    "l_hand": "tip of the left middle finger",
    "r_knee": "right outer (lateral) knee",
    "r_heel": "back of the right heel",
    "r_toe": "tip of the right second toe",
    "l_knee": "left outer (lateral) knee",
    "l_heel": "back of the left heel",
    "l_toe": "tip of the left second toe",
}


#: Turn (degrees) from a joint's lateral direction towards the back of the joint at which the data's
#: outer elbow and knee (the lateral epicondyles) lie, seen from the limb's axis: a relaxed arm hangs
#: with the humerus turned inwards, so the elbow's epicondyle faces out and back. 30 degrees was chosen
#: on SCAPE's hanging elbows (``lmnet.limbs.ELBOW_BACK_DEG``); the knee takes the same turn (FAUST's
#: lateral knees, the only set that marks them, read off its fits at 30 degrees: ``benchmarks/RESULTS.md``).
EPICONDYLE_BACK_DEG = 30.0


def mirror_name(name: str) -> str:
    """The landmark's left/right counterpart (itself for head and crotch)."""
    if name.startswith("r_"):
        return "l_" + name[2:]
    if name.startswith("l_"):
        return "r_" + name[2:]
    return name


#: ``MIRROR_PERMUTATION[i]`` is the index of landmark i's mirror image.
MIRROR_PERMUTATION: np.ndarray = np.array([LANDMARK_INDEX[mirror_name(n)] for n in LANDMARK_NAMES])

#: Left/right pairs as (right index, left index).
LR_PAIRS: tuple[tuple[int, int], ...] = tuple(
    (LANDMARK_INDEX[n], LANDMARK_INDEX[mirror_name(n)]) for n in LANDMARK_NAMES if n.startswith("r_")
)


def front_direction(points: np.ndarray) -> np.ndarray:
    """Unit vector out of the subject's front, from a (14, 3) landmark array.

    ``cross(head - crotch, r_shoulder - l_shoulder)``, normalised.
    """
    p = np.asarray(points, dtype=float)
    up = p[LANDMARK_INDEX["head"]] - p[LANDMARK_INDEX["crotch"]]
    right = p[LANDMARK_INDEX["r_shoulder"]] - p[LANDMARK_INDEX["l_shoulder"]]
    f = np.cross(up, right)
    n = np.linalg.norm(f)
    return f / n if n > 0 else f


def as_array(landmarks: dict[str, object]) -> np.ndarray:
    """A ``{name: [x, y, z]}`` mapping as a (14, 3) float array in canonical order."""
    from .errors import LandmarkError

    missing = [n for n in LANDMARK_NAMES if n not in landmarks]
    if missing:
        raise LandmarkError(f"missing landmarks: {', '.join(missing)}",
                            hint=f"all 14 are needed: {', '.join(LANDMARK_NAMES)}")
    arr = np.array([np.asarray(landmarks[n], dtype=float).reshape(3) for n in LANDMARK_NAMES])
    if not np.all(np.isfinite(arr)):
        raise LandmarkError("landmark coordinates are not all finite")
    return arr


def as_dict(points: np.ndarray) -> dict[str, list[float]]:
    """A (14, 3) array as an ordered ``{name: [x, y, z]}`` dict."""
    p = np.asarray(points, dtype=float).reshape(N_LANDMARKS, 3)
    return {n: [float(v) for v in p[i]] for i, n in enumerate(LANDMARK_NAMES)}
