"""The 17-bone human skeleton (18 joints), after Pinocchio's human skeleton.

Joints are points; bone ``b`` runs from joint ``BONE_JOINTS[b][0]`` (its head, about which it
rotates) to ``BONE_JOINTS[b][1]`` (its tail). Bone 0 (pelvis -> spine) is the root bone; every
other bone's parent is ``BONE_PARENTS[b]``. Bones are listed in depth-first order, so a parent
always comes before its children.
"""
from __future__ import annotations

import numpy as np

JOINT_NAMES: tuple[str, ...] = (
    "pelvis", "spine", "neck", "head",
    "r_hip", "r_knee", "r_ankle", "r_toe",
    "l_hip", "l_knee", "l_ankle", "l_toe",
    "r_shoulder", "r_elbow", "r_hand",
    "l_shoulder", "l_elbow", "l_hand",
)
JOINT_INDEX = {n: i for i, n in enumerate(JOINT_NAMES)}
#: Parent joint of each joint (-1 for the root joint, the pelvis).
JOINT_PARENTS: tuple[int, ...] = (-1, 0, 1, 2, 0, 4, 5, 6, 0, 8, 9, 10, 2, 12, 13, 2, 15, 16)

_J = JOINT_INDEX
#: (head joint, tail joint) of each bone, depth-first from the root bone.
BONE_JOINTS: tuple[tuple[int, int], ...] = (
    (_J["pelvis"], _J["spine"]),        # 0 lower back (root bone)
    (_J["spine"], _J["neck"]),          # 1 upper back / chest
    (_J["neck"], _J["head"]),           # 2 head and neck
    (_J["pelvis"], _J["r_hip"]),        # 3 right hip
    (_J["r_hip"], _J["r_knee"]),        # 4 right thigh
    (_J["r_knee"], _J["r_ankle"]),      # 5 right shin
    (_J["r_ankle"], _J["r_toe"]),       # 6 right foot
    (_J["pelvis"], _J["l_hip"]),        # 7 left hip
    (_J["l_hip"], _J["l_knee"]),        # 8 left thigh
    (_J["l_knee"], _J["l_ankle"]),      # 9 left shin
    (_J["l_ankle"], _J["l_toe"]),       # 10 left foot
    (_J["neck"], _J["r_shoulder"]),     # 11 right clavicle
    (_J["r_shoulder"], _J["r_elbow"]),  # 12 right upper arm
    (_J["r_elbow"], _J["r_hand"]),      # 13 right forearm and hand
    (_J["neck"], _J["l_shoulder"]),     # 14 left clavicle
    (_J["l_shoulder"], _J["l_elbow"]),  # 15 left upper arm
    (_J["l_elbow"], _J["l_hand"]),      # 16 left forearm and hand
)
BONE_NAMES: tuple[str, ...] = (
    "lower_back", "upper_back", "head",
    "r_hip", "r_thigh", "r_shin", "r_foot",
    "l_hip", "l_thigh", "l_shin", "l_foot",
    "r_clavicle", "r_upper_arm", "r_forearm",
    "l_clavicle", "l_upper_arm", "l_forearm",
)
N_JOINTS = len(JOINT_NAMES)
N_BONES = len(BONE_JOINTS)


def _bone_parents() -> tuple[int, ...]:
    tail_to_bone = {t: b for b, (_, t) in enumerate(BONE_JOINTS)}
    parents = []
    for b, (h, _) in enumerate(BONE_JOINTS):
        if b == 0:
            parents.append(-1)
        elif h in tail_to_bone:
            parents.append(tail_to_bone[h])
        else:  # bones starting at the root joint hang off the root bone
            parents.append(0)
    return tuple(parents)


#: Parent bone of each bone (-1 for the root bone).
BONE_PARENTS: tuple[int, ...] = _bone_parents()


def mirror_joint_permutation() -> np.ndarray:
    """Index of each joint's left/right mirror image."""
    def m(n: str) -> str:
        return "l_" + n[2:] if n.startswith("r_") else "r_" + n[2:] if n.startswith("l_") else n
    return np.array([JOINT_INDEX[m(n)] for n in JOINT_NAMES])


def mirror_bone_permutation() -> np.ndarray:
    """Index of each bone's left/right mirror image."""
    def m(n: str) -> str:
        return "l_" + n[2:] if n.startswith("r_") else "r_" + n[2:] if n.startswith("l_") else n
    idx = {n: i for i, n in enumerate(BONE_NAMES)}
    return np.array([idx[m(n)] for n in BONE_NAMES])
