"""The shipped shape space and the posture-and-shape stage on generated and real bodies."""
from __future__ import annotations

import numpy as np
import pytest

import fitting
from data_schema.errors import SchemaError
from data_schema.scan import scan_from_arrays
from data_schema.shape_space import load_shape_space, save_shape_space
from fitting import skeleton as sk


@pytest.fixture(scope="module")
def space():
    from bodycorr.assets import default_shape_space

    return default_shape_space()


def test_shape_space_matches_the_default_template_and_round_trips(space, default_template, tmp_path):
    from bodycorr.assets import shape_space_for

    assert shape_space_for(default_template) is space
    assert space.n_components >= 5
    # components are one standard deviation long: the first (stature and build) moves the body by cm
    first = np.linalg.norm(space.vertex_components[0], axis=1).mean()
    assert 0.005 < first < 0.2
    # the template (MakeHuman's default body, 25 years: at the edge of the sampled adults) lies near the space
    v, _ = space.body(space.project(default_template.vertices))
    assert np.abs(v - default_template.vertices).mean() < 0.012
    p = save_shape_space(space, tmp_path / "s.shapespace.npz")
    again = load_shape_space(p)
    assert np.allclose(again.vertex_components, space.vertex_components, atol=1e-6)
    assert again.template == space.template
    # a truncated or foreign file is refused with the loader's one-line error, not a zip traceback
    data = p.read_bytes()
    for name, content in (("cut", data[: len(data) // 2]), ("foreign", b"PK\x03\x04" + bytes(200))):
        bad = tmp_path / f"{name}.shapespace.npz"
        bad.write_bytes(content)
        with pytest.raises(SchemaError, match="not a bodycorr shape space file"):
            load_shape_space(bad)


def test_posture_shape_fit_moves_towards_known_coefficients(space, default_template):
    """A body made from known coefficients, posed by a known skeleton: the stage finds both back."""
    t = default_template
    k = min(5, space.n_components)
    beta = np.array([1.5, -1.2, 0.8, -0.6, 1.0])[:k]
    V, J = space.body(beta)
    x = sk.identity_params()
    rng = np.random.default_rng(0)
    x[sk.QUAT_INDEX[1:].ravel()] += rng.normal(0, 0.08, sk.QUAT_INDEX[1:].size)
    x[sk.TRANSLATION_SLICE] = (0.2, 0.0, -0.1)
    posed = sk.skin(V, t.weights, sk.forward_kinematics(x, J))
    scan = scan_from_arrays(posed, t.faces, units="m", path="known-shape")
    landmarks = posed[t.landmark_ids]
    posture = fitting.fit_posture(t, scan, landmarks)
    both = fitting.fit_posture_shape(t, space, scan, landmarks, posture=posture, n_components=k, prior=0.0)
    # Measured: the body comes within ~6 mm of the truth (the posture fit alone: ~16 mm) and the
    # coefficients move most of the way towards the true ones, the largest first; the rest is traded
    # against the posture (closest-point targets converge like ICP).
    err_posture = np.linalg.norm(posture.vertices - posed, axis=1).mean()
    err_both = np.linalg.norm(both.vertices - posed, axis=1).mean()
    assert err_both < 0.008 and err_both < 0.5 * err_posture, (err_posture, err_both)
    assert np.linalg.norm(both.coefficients - beta) < 0.85 * np.linalg.norm(beta), (both.coefficients, beta)
    assert np.sign(both.coefficients[0]) == np.sign(beta[0]) and np.sign(both.coefficients[1]) == np.sign(beta[1])


def test_real_faust_fit_is_faithful(default_template, shared_data):
    """A FAUST scan (true landmarks): posture, posture-and-shape, dense. No collapsed or snapped
    vertices, surface within 2 mm both ways (fit -> scan weighed by area: the template's densely meshed
    face follows its neighbours rather than each vertex the scan; its plain vertex mean within 2.5 mm)."""
    from bodycorr.assets import default_shape_space
    from data_schema.landmark_io import read_vertex_id_table
    from data_schema.scan import load_scan

    ids, _ = read_vertex_id_table(shared_data / "faust_dev/landmarks.json")
    scan = load_scan(shared_data / "faust_dev/remeshed_10k/tr_reg_021.ply")
    t = default_template
    lm = scan.vertices[ids]
    posture = fitting.fit_posture(t, scan, lm)
    both = fitting.fit_posture_shape(t, default_shape_space(), scan, lm, posture=posture)
    shape = fitting.fit_shape(both.vertices, t.faces, scan, landmark_ids=t.landmark_ids, landmarks=lm)
    q = fitting.fit_quality(shape.vertices, t.faces, scan.vertices, scan.faces, both.vertices)
    assert q["collapsed_faces"] <= 0.005 and q["snapped_vertices"] <= 0.05, q
    assert q["flipped_faces"] <= 0.03, q
    assert q["surface_distance_fit_to_scan_by_area_m"] < 0.002 and q["surface_distance_scan_to_fit_m"] < 0.002, q
    assert q["surface_distance_fit_to_scan_m"] < 0.0025, q
