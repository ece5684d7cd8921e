"""Rest-posing (fitting.rest_pose) on the default template skinned with known parameters."""
from __future__ import annotations

import numpy as np
import pytest

from data_schema.skeleton import BONE_NAMES
from fitting import rest_pose as rp
from fitting import skeleton as sk


def _random_params(rng, angle=0.5, skip=()):
    """Parameters turning every bone (but ``skip``) by up to ``angle`` radians, scaled and moved."""
    x = sk.identity_params()
    for b in range(sk.N_BONES):
        if b in skip:
            continue
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        a = rng.uniform(0.2, 1.0) * angle
        x[sk.QUAT_INDEX[b]] = np.r_[np.cos(a / 2), np.sin(a / 2) * axis]
    x[sk.SCALE_INDEX] = 1.07
    x[sk.TRANSLATION_SLICE] = [0.3, -0.2, 1.1]
    return x


def test_unpose_inverts_skinning_exactly(default_template):
    t = default_template
    x = _random_params(np.random.default_rng(0))
    G = sk.forward_kinematics(x, t.joints)
    posed = sk.skin(t.vertices, t.weights, G)
    assert np.abs(posed - t.vertices).max() > 0.1  # really posed
    back = rp.unpose(posed, t.weights, G)
    assert np.abs(back - t.vertices).max() < 1e-9


def test_rest_pose_of_a_skinned_body_is_the_scaled_rest_body(default_template):
    t = default_template
    x = _random_params(np.random.default_rng(1))
    posed = sk.skin(t.vertices, t.weights, sk.forward_kinematics(x, t.joints))
    v, j = rp.rest_pose(posed, t.weights, t.joints, x)
    c = t.joints[sk.ROOT_JOINT]
    assert np.abs(v - (c + 1.07 * (t.vertices - c))).max() < 1e-9
    assert np.abs(j - (c + 1.07 * (t.joints - c))).max() < 1e-9
    v1, _ = rp.rest_pose(posed, t.weights, t.joints, x, keep_scale=False)
    assert np.abs(v1 - t.vertices).max() < 1e-9


def test_rest_params_keep_a_bone_turn_and_its_children_upright():
    rng = np.random.default_rng(2)
    x = _random_params(rng)
    hip = BONE_NAMES.index("l_hip")
    r = rp.rest_params(x, keep_bones=[hip])
    R = sk.global_rotations(r)
    kept = sk.quat_to_matrix(x[sk.QUAT_INDEX[hip]])
    assert np.allclose(R[hip], kept, atol=1e-9)             # the hip keeps its turn (relative to an upright root)
    assert np.allclose(R[BONE_NAMES.index("l_thigh")], np.eye(3), atol=1e-9)   # the thigh hangs as at rest
    others = [b for b in range(sk.N_BONES) if b != hip]
    assert np.allclose(R[others], np.eye(3), atol=1e-9)
    assert r[sk.SCALE_INDEX] == pytest.approx(1.07)
    with pytest.raises(ValueError):
        rp.rest_params(x, keep_bones=[0])


def test_fit_skeleton_recovers_a_posture(default_template):
    t = default_template
    rng = np.random.default_rng(3)
    x = _random_params(rng, angle=0.4)
    posed = sk.skin(t.vertices, t.weights, sk.forward_kinematics(x, t.joints))
    start = x.copy()
    start[sk.QUAT_INDEX[1:]] += rng.normal(scale=0.05, size=(sk.N_BONES - 1, 4))  # a few degrees off
    start[sk.TRANSLATION_SLICE] += 0.02
    fit = rp.fit_skeleton(posed, t.vertices, t.joints, t.weights, start, regularizer=0.0)
    assert fit.rms < 1e-4
    v, _ = rp.rest_pose(posed, t.weights, t.joints, fit.params)
    c = t.joints[sk.ROOT_JOINT]
    assert np.abs(v - (c + 1.07 * (t.vertices - c))).max() < 2e-3


def test_mirror_tie_makes_the_hip_turns_mirror_images(default_template):
    t = default_template
    rng = np.random.default_rng(4)
    x = _random_params(rng, angle=0.3)
    posed = sk.skin(t.vertices, t.weights, sk.forward_kinematics(x, t.joints))
    r, l = BONE_NAMES.index("r_hip"), BONE_NAMES.index("l_hip")
    fit = rp.fit_skeleton(posed, t.vertices, t.joints, t.weights, x, mirror_pairs=[(r, l)], mirror_weight=1.0)
    qr, ql = (fit.params[sk.QUAT_INDEX[b]] for b in (r, l))
    assert np.abs(qr - ql * [1, 1, -1, -1]).max() < 0.02
    free = rp.fit_skeleton(posed, t.vertices, t.joints, t.weights, x)
    qr, ql = (free.params[sk.QUAT_INDEX[b]] for b in (r, l))
    assert np.abs(qr - ql * [1, 1, -1, -1]).max() > 0.05   # untied, the random turns stay different


def test_unpose_refuses_a_collapsed_blend():
    w = np.zeros((1, sk.N_BONES))
    w[0, 0] = w[0, 1] = 0.5
    x = sk.identity_params()
    x[sk.QUAT_INDEX[1]] = [0.0, 1.0, 0.0, 0.0]  # 180 degrees: the blend of the two bones is singular
    G = sk.forward_kinematics(x, np.zeros((18, 3)) + np.arange(18)[:, None] * 0.01)
    with pytest.raises(ValueError):
        rp.unpose(np.zeros((1, 3)), w, G)
