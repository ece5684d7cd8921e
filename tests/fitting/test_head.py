"""The head search: a known turn found back exactly, a real turned head found on FAUST."""
from __future__ import annotations

import numpy as np

import fitting
from data_schema.scan import scan_from_arrays, vertex_normals
from fitting import skeleton as sk
from fitting.head import HEAD_BONE, search_head, turned_head


def _nose(template) -> int:
    """The template's nose tip: the head vertex furthest to the front in the rest posture."""
    head = np.flatnonzero(template.weights[:, HEAD_BONE] > 0.5)
    return int(head[np.argmax(template.vertices[head, 2])])


def test_a_known_head_turn_is_found_back(default_template):
    """The template posed by a skeleton, its head turned 30 degrees about its own up and 10 about its
    front: from the unturned skeleton the search finds the turn (on its grid) and the head's place."""
    t = default_template
    x = sk.identity_params()
    x[sk.QUAT_INDEX[1:].ravel()] += np.random.default_rng(1).normal(0, 0.05, sk.QUAT_INDEX[1:].size)
    truth = turned_head(x, 30.0, 0.0, 10.0)
    posed = fitting.posture.skin_template(t, truth)
    scan = scan_from_arrays(posed, t.faces, units="m", path="turned-head")
    found, info = search_head(x, t.vertices, t.joints, t.weights, t.faces, scan.vertices,
                              vertex_normals(scan.vertices, scan.faces))
    assert info["kept"] and info["turn_deg"] == [30.0, 0.0, 10.0], info
    nose = _nose(t)
    start = fitting.posture.skin_template(t, x)[nose]
    assert np.linalg.norm(start - posed[nose]) > 0.04          # the unturned nose is centimetres off
    assert np.linalg.norm(fitting.posture.skin_template(t, found)[nose] - posed[nose]) < 1e-6
    # a head already in place stays where it is
    same, info = search_head(truth, t.vertices, t.joints, t.weights, t.faces, scan.vertices,
                             vertex_normals(scan.vertices, scan.faces))
    assert not info["kept"] and np.array_equal(same, truth)


def test_a_turned_real_head_is_found(default_template, shared_data, faust_ids):
    """FAUST tr_reg_027 (subject 2, pose 7: hands on the head, head turned): with the true landmarks the
    posture-and-shape stage alone leaves the template's nose 8 cm from the scan's (measured); with the
    search it comes within 4 cm, and the fitted surface lies as close to the scan."""
    from bodycorr.assets import default_shape_space
    from data_schema.scan import load_scan

    t, space = default_template, default_shape_space()
    scan = load_scan(shared_data / "faust_dev/remeshed_10k/tr_reg_027.ply")
    lm = scan.vertices[faust_ids]
    posture = fitting.fit_posture(t, scan, lm)
    fits = {on: fitting.fit_posture_shape(t, space, scan, lm, posture=posture, landmark_weight=0.3,
                                          head_search=on) for on in (False, True)}
    faust_nose = scan.vertices[331]       # the registration's nose tip (FAUST topology: first 6890 vertices)
    nose = {on: np.linalg.norm(f.vertices[_nose(t)] - faust_nose) for on, f in fits.items()}
    assert nose[False] > 0.06 and nose[True] < 0.04, nose
    assert fits[True].head["kept"] and abs(fits[True].head["turn_deg"][0]) >= 20
    assert fits[True].summary()["head_turn_deg"] == fits[True].head["turn_deg"]
