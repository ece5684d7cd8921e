"""fitting.remesh_template: an evenly meshed default template covers a real scan better."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree


@pytest.fixture(scope="module")
def templates():
    from bodycorr.assets import default_template
    from fitting import remesh_template

    t = default_template()
    return t, remesh_template(t, 0.016)


def test_remeshed_template_keeps_the_body_and_its_rig(templates):
    import trimesh

    t, e = templates
    assert 6000 < len(e.vertices) < len(t.vertices)
    assert trimesh.Trimesh(e.vertices, e.faces, process=False).is_watertight
    np.testing.assert_allclose(e.weights.sum(axis=1), 1.0, atol=1e-9)
    assert np.array_equal(e.joints, t.joints)
    # every landmark within a centimetre of the original's
    assert np.linalg.norm(e.landmarks - t.landmarks, axis=1).max() < 0.01
    # the weights agree with the original's where both have a vertex (nearest original vertex)
    _, near = cKDTree(t.vertices).query(e.vertices)
    assert np.mean(e.dominant_bone == t.dominant_bone[near]) > 0.95
    # vertices evenly spread: a surface point is nearer to a vertex than on the original (fewer vertices,
    # but where the surface is); the ratio is 0.73-0.75 over 12 sample seeds here and 0.76 in one CI
    # run's environment, ~1 for a remesh as uneven as the original
    pts = trimesh.sample.sample_surface_even(trimesh.Trimesh(t.vertices, t.faces, process=False), 5000, seed=0)[0]
    d_orig = cKDTree(t.vertices).query(pts)[0].mean()
    d_even = cKDTree(e.vertices).query(pts)[0].mean()
    assert d_even < 0.8 * d_orig, (d_even, d_orig)
    assert e.meta["remeshed_from"]["template"] == t.name
    # the mouth comes along: new vertices over the original's mouth (a few at its rim nearest a lip vertex)
    assert e.interior is not None and 0.2 * t.interior.sum() < e.interior.sum() < t.interior.sum()
    assert t.interior[near[e.interior]].mean() > 0.9 and not e.interior[e.landmark_ids].any()


def test_even_template_fits_a_real_scan_within_3mm(templates, faust_scan, faust_ids):
    """Posture + shape with the ground-truth landmarks of a FAUST scan (subject 1, pose 5): the surfaces
    within 3 mm both ways, no collapsed or flipped faces."""
    from fitting import fit_posture, fit_quality, fit_shape

    _, e = templates
    lm = faust_scan.vertices[faust_ids]
    post = fit_posture(e, faust_scan, lm)
    shp = fit_shape(post.vertices, e.faces, faust_scan, landmark_ids=e.landmark_ids, landmarks=lm)
    q = fit_quality(shp.vertices, e.faces, faust_scan.vertices, faust_scan.faces, post.vertices)
    assert q["surface_distance_fit_to_scan_m"] < 0.003 and q["surface_distance_scan_to_fit_m"] < 0.003, q
    assert q["collapsed_faces"] <= 0.005 and q["flipped_faces"] <= 0.01, q
    # and the landmarks of the fitted template sit near the scan's
    assert np.linalg.norm(shp.vertices[e.landmark_ids] - lm, axis=1).mean() < 0.02


def test_edge_length_in_meters_is_checked(templates):
    from fitting import remesh_template

    with pytest.raises(ValueError, match="meters"):
        remesh_template(templates[0], 16)
