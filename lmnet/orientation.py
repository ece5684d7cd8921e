"""Oriented surface normals: the outward normal expressed in a body frame built from landmarks.

Geodesic descriptors and canonical forms are intrinsic: they cannot tell the front of the head
from its back, or the front of the shoulder from its top, because the surface there is nearly
symmetric. The outward normal can, once the body's own axes are known. A labelled option gives
them: ``up`` from the crotch to the head, ``front`` = ``front_direction`` (out of the chest for a
correctly labelled body), ``left`` = ``up x front`` (towards the body's left). The normal's
components along (left, up, front) are then a posture-tolerant local feature for the torso landmarks (and a weak
one for the limbs, whose orientation varies with the posture).

Under the mirror image of a body (points reflected, left and right labels swapped), ``up`` and
``front`` are reflected with the body while ``left`` changes sign relative to it: the mirrored
feature is the original one with its first component negated (see :data:`MIRROR_SIGNS`).
"""
from __future__ import annotations

import numpy as np

from data_schema.landmarks import LANDMARK_INDEX, front_direction

#: Sign change of the (left, up, front) components under a mirror image with labels swapped.
MIRROR_SIGNS = np.array([-1.0, 1.0, 1.0])


def body_frame(points: np.ndarray) -> np.ndarray | None:
    """(3, 3) rows (left, up, front) of the body frame of a (14, 3) labelled landmark set.

    Returns None when the landmarks are degenerate (head on the crotch, shoulders on the torso axis).
    """
    p = np.asarray(points, float)
    up = p[LANDMARK_INDEX["head"]] - p[LANDMARK_INDEX["crotch"]]
    n = np.linalg.norm(up)
    f = front_direction(p)
    if n == 0 or not np.any(f):
        return None
    up = up / n
    f = f - up * (f @ up)
    nf = np.linalg.norm(f)
    if nf < 1e-9:
        return None
    f = f / nf
    return np.stack([np.cross(up, f), up, f])


def oriented_normals(normals: np.ndarray, frame: np.ndarray) -> np.ndarray:
    """Normals (N, 3) expressed in ``frame`` (rows left, up, front)."""
    return np.asarray(normals, float) @ np.asarray(frame, float).T


#: Landmarks whose outward normal turns with a limb segment, and the landmark at that segment's
#: other end: the acromion's normal follows the upper arm (it faces up with the arm down, and
#: medially-up with the arm raised), the lateral knee's the shank. The model conditions these
#: landmarks' oriented-normal Gaussians on the segment's direction in the body frame (see
#: :func:`limb_directions`). Mirror-symmetric, so mirror augmentation keeps it consistent. (The
#: elbow given the forearm was tried too: better on synthetic bodies, worse on SCAPE's and
#: FAUST's real elbows, so it is not used.)
LIMB_PARTNERS = {"r_shoulder": "r_elbow", "l_shoulder": "l_elbow", "r_knee": "r_heel", "l_knee": "l_heel"}
#: The same as landmark indices.
LIMB_PARTNER_INDEX = {LANDMARK_INDEX[a]: LANDMARK_INDEX[b] for a, b in LIMB_PARTNERS.items()}


def limb_directions(points: np.ndarray, frame: np.ndarray,
                    partners: dict[int, int] = LIMB_PARTNER_INDEX) -> np.ndarray:
    """(14, 3) unit directions, in ``frame``, from landmark ``l`` to ``partners[l]`` (zeros elsewhere).

    Under the mirror image with labels swapped they change like oriented normals (``MIRROR_SIGNS``).
    """
    p = np.asarray(points, float)
    d = np.zeros((len(p), 3))
    for a, b in partners.items():
        v = (p[b] - p[a]) @ np.asarray(frame, float).T
        n = np.linalg.norm(v)
        d[a] = v / n if n > 0 else 0.0
    return d
