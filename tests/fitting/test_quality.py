"""Fit measures on real bodies in one topology: FAUST's registrations."""
from __future__ import annotations

import numpy as np


def _registration(shared_data, k: int):
    import trimesh

    m = trimesh.load(shared_data / f"faust_dev/registrations/tr_reg_{k:03d}.ply", process=False)
    return np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)


def test_stretched_edges_find_a_torn_body_and_not_a_posed_or_taller_one(shared_data, faust_ids):
    from bodycorr.pipeline import STRETCH_FLAG
    from data_schema.landmarks import LANDMARK_INDEX
    from fitting.quality import stretched_fraction

    rest, faces = _registration(shared_data, 0)
    assert stretched_fraction(rest, rest, faces) == 0.0
    assert stretched_fraction(1.2 * rest, rest, faces) == 0.0      # a taller body is not stretched
    # another person in another posture (subject 2 on one leg, hands over the head): under the flag
    posed, _ = _registration(shared_data, 27)
    assert stretched_fraction(posed, rest, faces) < 0.5 * STRETCH_FLAG
    # the hands and a foot torn 30 cm away from the limbs: the edges of the wrists and the ankle stretch
    torn = posed.copy()
    for tip in ("r_hand", "l_hand", "r_toe"):
        torn[np.linalg.norm(posed - posed[faust_ids[LANDMARK_INDEX[tip]]], axis=1) < 0.1] += [0.0, 0.3, 0.0]
    assert stretched_fraction(torn, rest, faces) > STRETCH_FLAG
