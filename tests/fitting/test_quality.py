"""Fit measures on real bodies in one topology (FAUST's registrations), and on generated sheets."""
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


def test_fit_to_scan_distance_by_area_is_the_surface_s_not_its_vertices():
    """A unit square (the scan) and a copy of it 1 cm above whose left tenth is meshed 100 times more
    densely and lies 5 cm above: the vertex mean is mostly the dense strip's 5 cm, the mean weighed by
    area is the surface's (a tenth at 5 cm, the rest at 1 cm: 1.4 cm), and the scan -> fit distance is
    the same in both."""
    import trimesh

    from fitting import fit_quality, surface_distances

    scan = trimesh.creation.box(extents=(1.0, 1.0, 0.001))
    coarse = trimesh.creation.box(extents=(0.9, 1.0, 0.001))
    coarse.apply_translation((0.05, 0.0, 0.01))
    strip = trimesh.creation.box(extents=(0.1, 1.0, 0.001))
    for _ in range(4):   # each subdivision quadruples the faces: 256 times denser
        strip = strip.subdivide()
    strip.apply_translation((-0.45, 0.0, 0.05))
    fit = trimesh.util.concatenate([coarse, strip])
    plain = surface_distances(fit.vertices, fit.faces, scan.vertices, scan.faces)
    by_area = surface_distances(fit.vertices, fit.faces, scan.vertices, scan.faces, by_area=True)
    assert plain[0] > 0.045                                   # the strip's vertices outnumber the rest
    assert abs(by_area[0] - (0.1 * 0.05 + 0.9 * 0.01)) < 0.002  # weighed by area: the surface's distance
    assert by_area[1] == plain[1]
    q = fit_quality(fit.vertices, fit.faces, scan.vertices, scan.faces)
    assert q["surface_distance_fit_to_scan_by_area_m"] == by_area[0] and q["surface_distance_fit_to_scan_m"] == plain[0]
