"""Posture fitting on real FAUST bodies, and its limits."""
import numpy as np
import pytest

from fitting import PostureLimits, fit_posture, initial_skeleton, shape_distance, skin_template
from fitting import skeleton as sk
from fitting.posture import head_angle


def test_initial_skeleton_of_the_template_itself(faust_template):
    T = faust_template
    init = initial_skeleton(T, T.landmarks)
    assert np.allclose(init.joints, T.joints, atol=1e-9)          # regressor exact on the template
    assert np.allclose(init.regressor.sum(1), 1.0)                # affine combinations
    assert np.max(np.abs(skin_template(T, init.params) - T.vertices)) < 1e-6


def test_initial_skeleton_follows_a_rigid_motion(faust_template):
    T = faust_template
    ang = np.radians(70)
    R = np.array([[np.cos(ang), 0, np.sin(ang)], [0, 1, 0], [-np.sin(ang), 0, np.cos(ang)]])
    lm = 1.05 * T.landmarks @ R.T + (1.0, 2.0, -0.5)
    init = initial_skeleton(T, lm)
    want = 1.05 * T.vertices @ R.T + (1.0, 2.0, -0.5)
    assert np.max(np.linalg.norm(skin_template(T, init.params) - want, axis=1)) < 1e-6


def test_posture_fit_gets_near(faust_posture, faust_scan, faust_ids, faust_template):
    P = faust_posture
    init = skin_template(faust_template, P.initial.params)
    d0 = shape_distance(init, faust_scan.vertices)
    d1 = shape_distance(P.vertices, faust_scan.vertices)
    assert d1 < 0.02 and d1 < 0.6 * d0, (d0, d1)
    # Same topology as the ground truth (the first 6890 remeshed vertices): mean vertex error.
    err = np.linalg.norm(P.vertices - faust_scan.vertices[:6890], axis=1).mean()
    assert err < 0.04, err
    lm_err = np.linalg.norm(P.vertices[faust_ids] - faust_scan.vertices[faust_ids], axis=1).mean()
    assert lm_err < 0.03, lm_err
    assert P.energies["nearest"][-1] < P.energies["nearest"][0]
    assert 1.4 <= P.height <= 2.1 and P.active_constraints == ()
    assert set(P.timings) >= {"landmarks", "nearest", "total"}


@pytest.mark.parametrize("height, bound", [(3.0, "height_max"), (1.0, "height_min")])
def test_height_bounds_hold(faust_template, faust_scan, faust_ids, height, bound):
    v = faust_scan.vertices
    k = height / np.ptp(v[:, 1])
    scaled = (v - v.mean(0)) * k
    P = fit_posture(faust_template, (scaled, faust_scan.faces), scaled[faust_ids], nn_rounds=2, nn_maxeval=30)
    want = 2.10 if bound == "height_max" else 1.40
    assert abs(P.height - want) < 1e-6
    assert bound in P.active_constraints
    loose = fit_posture(faust_template, (scaled, faust_scan.faces), scaled[faust_ids], nn_rounds=1,
                        nn_maxeval=20, limits=PostureLimits(height=None))
    assert bound not in loose.active_constraints and abs(loose.height - want) > 0.2


def _twisted_head_scan(T, twist_deg):
    """The template with its head turned about the neck's axis, and that body's landmarks."""
    x = sk.identity_params()
    a = np.radians(twist_deg) / 2
    x[sk.quat_slice(2)] = (np.cos(a), 0.0, np.sin(a), 0.0)       # about +y (the neck axis at rest)
    v = skin_template(T, x)
    return v, v[T.landmark_ids], x


def test_head_never_faces_backwards(faust_template):
    """A body whose head is turned round 150 degrees, fitted from that very posture: the
    unconstrained optimum faces backwards, the constrained fit stops at the 90-degree limit."""
    from fitting import InitialSkeleton

    T = faust_template
    v, lm, x_true = _twisted_head_scan(T, 150.0)
    assert head_angle(x_true) == pytest.approx(150.0)
    init = initial_skeleton(T, lm)
    start = InitialSkeleton(joints=init.joints, params=x_true, regressor=init.regressor)
    P = fit_posture(T, (v, T.faces), lm, initial=start, nn_rounds=3, nn_maxeval=60)
    assert P.head_angle <= 90.0 + 0.5
    assert "head_backward" in P.active_constraints
    free = fit_posture(T, (v, T.faces), lm, initial=start, nn_rounds=3, nn_maxeval=60,
                       limits=PostureLimits(forbid_head_backward=False))
    assert free.head_angle > 140.0 and "head_backward" not in free.active_constraints
    assert shape_distance(free.vertices, v) < shape_distance(P.vertices, v)
    # From the landmarks alone the initial skeleton is legal too.
    assert head_angle(init.params) <= 90.0


def test_no_fit_ends_with_the_head_backwards(faust_template, shared_data, faust_ids):
    from data_schema.scan import load_scan

    rng = np.random.default_rng(7)
    for name in ("tr_reg_002", "tr_reg_038", "tr_reg_049"):
        scan = load_scan(shared_data / f"faust_dev/remeshed_10k/{name}.ply")
        lm = scan.vertices[faust_ids] + rng.normal(0, 0.03, (14, 3))   # noisy, like predicted ones
        P = fit_posture(faust_template, scan, lm, nn_rounds=3, nn_maxeval=40)
        assert P.head_angle <= 90.0 + 0.5, (name, P.head_angle)


def test_a_landmark_of_weight_zero_does_not_pull(faust_template, faust_scan, faust_ids):
    """A landmark the scan lacks (here the right hand's, put 30 cm off) with weight 0 leaves the posture
    where the true landmarks put it; with its weight it drags the hand away."""
    from data_schema.landmarks import LANDMARK_INDEX

    lm = faust_scan.vertices[faust_ids].copy()
    r = LANDMARK_INDEX["r_hand"]
    wrong = lm.copy()
    wrong[r] += (0.0, -0.3, 0.0)
    w = np.ones(len(lm))
    w[r] = 0.0
    true_hand = lm[r]
    hand_v = faust_ids[r]
    kw = dict(nn_rounds=3, max_points=1500)
    ignored = fit_posture(faust_template, faust_scan, wrong, landmark_weight=w, **kw)
    trusted = fit_posture(faust_template, faust_scan, wrong, **kw)
    d_ignored = np.linalg.norm(ignored.vertices[hand_v] - true_hand)
    d_trusted = np.linalg.norm(trusted.vertices[hand_v] - true_hand)
    assert d_ignored < 0.05 and d_trusted > d_ignored + 0.03, (d_ignored, d_trusted)
    with pytest.raises(ValueError):
        fit_posture(faust_template, faust_scan, lm, landmark_weight=np.zeros(len(lm)))


def test_the_elbows_bend_on_their_hinges(default_template, shared_data, faust_ids):
    """FAUST tr_reg_017 (pose 7: arms raised, elbows bent), true landmarks: with ball joints the posture
    fit bends both elbows far out of their hinges (the surface fits the arm about as well that way;
    measured 64 and 67 degrees); the hinge term at its default weight takes 18 degrees off each
    (measured 46 and 49; weight 10: 21 and 22)."""
    from data_schema.scan import load_scan
    from data_schema.skeleton import BONE_NAMES
    from fitting.energies import hinge_frames, out_of_hinge_degrees
    from fitting.posture import HINGE_JOINTS, HINGE_WEIGHT

    t = default_template
    scan = load_scan(shared_data / "faust_dev/remeshed_10k/tr_reg_017.ply")
    lm = scan.vertices[faust_ids]
    frames = hinge_frames(t.joints, HINGE_JOINTS)
    assert len(frames) == 2                       # the shipped template's elbows are bent at rest
    forearms = sk.QUAT_INDEX[[BONE_NAMES.index("r_forearm"), BONE_NAMES.index("l_forearm")]]
    out = {w: out_of_hinge_degrees(fit_posture(t, scan, lm, hinge_weight=w).params[forearms], frames)
           for w in (0.0, HINGE_WEIGHT)}
    assert out[0.0].min() > 50.0, out
    assert np.all(out[HINGE_WEIGHT] < out[0.0] - 12.0), out
