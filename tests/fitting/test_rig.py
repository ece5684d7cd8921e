"""Automatic rigging (bone heat) of a FAUST registration."""
import numpy as np
import trimesh

from data_schema.landmarks import LANDMARK_NAMES
from data_schema.skeleton import BONE_NAMES, JOINT_NAMES


def test_joints_inside_and_weights_sane(faust_template):
    T = faust_template
    mesh = trimesh.Trimesh(T.vertices, T.faces, process=False)
    inside = mesh.contains(T.joints)
    assert inside.all(), [JOINT_NAMES[i] for i in np.flatnonzero(~inside)]
    assert np.allclose(T.weights.sum(1), 1) and T.weights.min() >= 0
    # Template frame: up +y, front +z, subject's left at +x.
    j = {n: T.joints[i] for i, n in enumerate(JOINT_NAMES)}
    assert j["head"][1] > j["neck"][1] > j["pelvis"][1] > j["r_knee"][1] > j["r_ankle"][1]
    assert j["l_shoulder"][0] > j["r_shoulder"][0]
    assert j["r_toe"][2] > j["r_ankle"][2]


def test_landmarks_move_with_the_right_bones(faust_template):
    T = faust_template
    dom = T.dominant_bone[T.landmark_ids]
    expect = {"head": {"head"}, "r_hand": {"r_forearm"}, "l_hand": {"l_forearm"},
              "r_elbow": {"r_upper_arm", "r_forearm"}, "l_elbow": {"l_upper_arm", "l_forearm"},
              "r_knee": {"r_thigh", "r_shin"}, "l_knee": {"l_thigh", "l_shin"},
              "r_toe": {"r_foot"}, "l_toe": {"l_foot"}, "r_heel": {"r_foot", "r_shin"}, "l_heel": {"l_foot", "l_shin"}}
    for name, bones in expect.items():
        got = BONE_NAMES[dom[LANDMARK_NAMES.index(name)]]
        assert got in bones, (name, got)
    # Every bone drives some part of the body, and the legs are not glued together.
    counts = np.bincount(T.dominant_bone, minlength=17)
    assert (counts[[1, 2, 4, 5, 8, 9, 12, 13, 15, 16]] > 50).all(), counts
    left_leg = np.isin(T.dominant_bone, [8, 9, 10])
    assert np.all(T.vertices[left_leg & (T.vertices[:, 1] < T.joints[9, 1]), 0] > T.joints[0, 0])


def test_rig_any_mesh_scape(shared_data):
    """Another person and mesh (SCAPE, 12500 vertices) becomes a template too."""
    from data_schema.landmark_io import read_vertex_id_table
    from fitting import template_from_mesh

    m = trimesh.load(shared_data / "scape/mesh000.ply", process=False)
    ids, _ = read_vertex_id_table(shared_data / "scape/landmarks.json")
    T = template_from_mesh(np.asarray(m.vertices), np.asarray(m.faces), ids, name="scape000")
    mesh = trimesh.Trimesh(T.vertices, T.faces, process=False)
    assert mesh.contains(T.joints).sum() >= 17          # one end joint may sit on a thin part's skin
    assert 1.6 < T.height < 2.0                         # turned upright (+y) when needed
    j = {n: T.joints[i] for i, n in enumerate(JOINT_NAMES)}
    assert j["l_shoulder"][0] > j["r_shoulder"][0] and j["head"][1] > j["pelvis"][1]
    counts = np.bincount(T.dominant_bone, minlength=17)
    assert (counts[[1, 2, 4, 5, 8, 9, 12, 13, 15, 16]] > 50).all(), counts


def _read(template, joints=None):
    from bodycorr.evaluation import surface_points
    from fitting.rig import reading_points

    on, w = reading_points(template.vertices, template.faces, template.joints if joints is None else joints,
                           template.landmark_ids)
    return surface_points(template.vertices, template.faces, on, w)


def test_reading_landmarks_at_the_lateral_points_of_elbows_and_knees():
    """On the default template (up +y, front +z): the elbows and knees are read on the surface of
    their limb's cross-section through the joint (perpendicular to the proximal segment), 2-8 cm
    from its centre, in the direction perpendicular to the limb and to the front, away from the
    body's midline, turned 30 degrees back (within 5 degrees); the right side the mirror image of the
    left; every other landmark is the template's own vertex; a limb pointing along the body's front
    keeps its landmark vertex."""
    from bodycorr.assets import default_template
    from data_schema.landmarks import LANDMARK_INDEX
    from data_schema.skeleton import JOINT_INDEX
    from fitting.rig import LATERAL_JOINTS

    t = default_template()
    read = _read(t)
    own = t.vertices[t.landmark_ids]
    changed = {n for n, i in LANDMARK_INDEX.items() if not np.allclose(read[i], own[i], atol=1e-9)}
    assert changed == set(LATERAL_JOINTS)
    surface = trimesh.Trimesh(t.vertices, t.faces, process=False)
    assert np.abs(trimesh.proximity.signed_distance(surface, read)).max() < 1e-6
    for name, (joint, parent) in LATERAL_JOINTS.items():
        p, c = read[LANDMARK_INDEX[name]], t.joints[JOINT_INDEX[joint]]
        axis = c - t.joints[JOINT_INDEX[parent]]
        axis /= np.linalg.norm(axis)
        assert abs((p - c) @ axis) < 1e-6, name                               # on the section's plane
        lateral = np.cross(axis, [0.0, 0.0, 1.0])
        lateral *= np.sign(lateral[0] * c[0]) / np.linalg.norm(lateral)    # away from the midline x = 0
        back = np.cross(axis, lateral)
        back *= -np.sign(back[2]) / np.linalg.norm(back)
        ring = surface.section(plane_origin=c, plane_normal=axis).discrete
        loop = min(ring, key=lambda x: np.linalg.norm(x - c, axis=1).min())
        mid, length = 0.5 * (loop[1:] + loop[:-1]), np.linalg.norm(np.diff(loop, axis=0), axis=1)
        d = p - (mid * length[:, None]).sum(axis=0) / length.sum()     # from the centre of the loop's perimeter
        angle = np.degrees(np.arctan2(d @ back, d @ lateral))
        assert 0.02 < np.linalg.norm(d) < 0.08 and abs(angle - 30.0) < 5.0, (name, angle)
    for r, l in (("r_elbow", "l_elbow"), ("r_knee", "l_knee")):
        pr, pl = read[LANDMARK_INDEX[r]], read[LANDMARK_INDEX[l]]
        assert np.allclose(pr * [-1, 1, 1], pl, atol=0.003), (pr, pl)
    joints = t.joints.copy()
    joints[JOINT_INDEX["r_elbow"]] = joints[JOINT_INDEX["r_shoulder"]] + [0.0, 0.0, 0.3]   # arm straight ahead
    i = LANDMARK_INDEX["r_elbow"]
    assert np.allclose(_read(t, joints)[i], own[i])


def test_a_lateral_landmark_is_read_from_the_limbs_cross_section_not_the_rigs_joint():
    """The default template's knees are read on the leg's cross-section at the knee, seen from its
    centre: the leg's joints moved 2 cm forwards inside the leg (a rig whose joints lie off the
    limb's axis) read the knee within 1 mm of where they did."""
    from bodycorr.assets import default_template
    from data_schema.landmarks import LANDMARK_INDEX
    from data_schema.skeleton import JOINT_INDEX

    t = default_template()
    joints = t.joints.copy()
    joints[[JOINT_INDEX["r_hip"], JOINT_INDEX["r_knee"]]] += [0.0, 0.0, 0.02]
    k = LANDMARK_INDEX["r_knee"]
    assert np.linalg.norm(_read(t, joints)[k] - _read(t)[k]) < 0.001
