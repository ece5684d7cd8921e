"""Crossed limbs: a posed skeleton whose left and right knees (elbows) change sides below the hips
(shoulders), the sign of landmark labels put on the wrong sides."""
from __future__ import annotations

import numpy as np

#: (root joints, middle joints, end joints, landmarks of the middle, landmarks below it) per limb pair.
_LIMB_PAIRS = (
    (("r_hip", "l_hip"), ("r_knee", "l_knee"), ("r_ankle", "l_ankle"), ("r_knee", "l_knee"),
     (("r_heel", "l_heel"), ("r_toe", "l_toe"))),
    (("r_shoulder", "l_shoulder"), ("r_elbow", "l_elbow"), ("r_hand", "l_hand"), ("r_elbow", "l_elbow"),
     (("r_hand", "l_hand"),)),
)


def crossed_limbs(joints: np.ndarray) -> list[tuple[str, str]]:
    """Limb pairs of a posed skeleton (18, 3) whose left and right cross over below their roots.

    Along the left/right axis of the limbs' roots (hips, shoulders), the middle joints (knees, elbows)
    lie in the opposite order: the thighs (upper arms) cross. If the end joints (ankles, hands) are
    back in order the limbs form an X (only the middle labels were swapped); otherwise everything from
    the middle down sits on the wrong side (the whole limb's labels were swapped). Returns the landmark
    pairs to exchange.
    """
    from data_schema.skeleton import JOINT_INDEX as J

    out = []
    for (ra, la), (rm, lm), (re, le), middle_pair, below in _LIMB_PAIRS:
        axis = joints[J[la]] - joints[J[ra]]
        n = np.linalg.norm(axis)
        if n == 0:
            continue
        axis /= n
        middle = np.dot(joints[J[lm]] - joints[J[rm]], axis)
        end = np.dot(joints[J[le]] - joints[J[re]], axis)
        if middle < 0:
            out.append(middle_pair)
            if end < 0:
                out.extend(below)
    return out


__all__ = ["crossed_limbs"]
