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


def test_reading_landmarks_at_the_lateral_points_of_elbows_and_knees():
    """On the default template (up +y, front +z): the elbows and knees are read at vertices 2-8 cm from
    their joints, within 25 degrees of the direction perpendicular to the limb and to the front, away
    from the body's midline; the right side the mirror image of the left; every other landmark is the
    template's own; a limb pointing along the body's front keeps its landmark vertex."""
    from bodycorr.assets import default_template
    from data_schema.landmarks import LANDMARK_INDEX
    from data_schema.skeleton import JOINT_INDEX
    from fitting.rig import LATERAL_JOINTS, reading_landmark_ids

    t = default_template()
    ids = reading_landmark_ids(t.vertices, t.joints, t.landmark_ids)
    changed = {n for n in LANDMARK_INDEX if ids[LANDMARK_INDEX[n]] != t.landmark_ids[LANDMARK_INDEX[n]]}
    assert changed == set(LATERAL_JOINTS)
    for name, (joint, parent) in LATERAL_JOINTS.items():
        p, c = t.vertices[ids[LANDMARK_INDEX[name]]], t.joints[JOINT_INDEX[joint]]
        limb = c - t.joints[JOINT_INDEX[parent]]
        lateral = np.cross(limb, [0.0, 0.0, 1.0])
        lateral *= np.sign(lateral[0] * c[0]) / np.linalg.norm(lateral)    # away from the midline x = 0
        d = p - c
        assert 0.02 < np.linalg.norm(d) < 0.08 and d @ lateral > np.cos(np.radians(25.0)) * np.linalg.norm(d), name
    for r, l in (("r_elbow", "l_elbow"), ("r_knee", "l_knee")):
        pr, pl = t.vertices[ids[LANDMARK_INDEX[r]]], t.vertices[ids[LANDMARK_INDEX[l]]]
        assert np.allclose(pr * [-1, 1, 1], pl, atol=0.003), (pr, pl)
    joints = t.joints.copy()
    joints[JOINT_INDEX["r_elbow"]] = joints[JOINT_INDEX["r_shoulder"]] + [0.0, 0.0, 0.3]   # arm straight ahead
    ahead = reading_landmark_ids(t.vertices, joints, t.landmark_ids)
    assert ahead[LANDMARK_INDEX["r_elbow"]] == t.landmark_ids[LANDMARK_INDEX["r_elbow"]]


def test_a_lateral_landmark_is_read_from_the_limbs_cross_section_not_the_rigs_joint():
    """The default template's knees are read on the leg's cross-section at the knee, seen from its
    centre: the leg's joints moved 2 cm forwards inside the leg (a rig whose joints lie off the
    limb's axis) read the same vertex, and that vertex lies on the side of the leg (within 25 degrees
    of the lateral direction from the section's centre)."""
    from bodycorr.assets import default_template
    from data_schema.landmarks import LANDMARK_INDEX
    from data_schema.skeleton import JOINT_INDEX
    from fitting.rig import reading_landmark_ids

    t = default_template()
    ids = reading_landmark_ids(t.vertices, t.joints, t.landmark_ids)
    joints = t.joints.copy()
    joints[[JOINT_INDEX["r_hip"], JOINT_INDEX["r_knee"]]] += [0.0, 0.0, 0.02]
    moved = reading_landmark_ids(t.vertices, joints, t.landmark_ids)
    k = LANDMARK_INDEX["r_knee"]
    assert moved[k] == ids[k]
    c = t.joints[JOINT_INDEX["r_knee"]]
    axis = c - t.joints[JOINT_INDEX["r_hip"]]
    axis /= np.linalg.norm(axis)
    section = t.vertices[np.abs((t.vertices - c) @ axis) < 0.006]
    section = section[np.linalg.norm(section - c, axis=1) < 0.12]
    d = t.vertices[ids[k]] - section.mean(axis=0)
    d -= (d @ axis) * axis
    lateral = np.cross(axis, [0.0, 0.0, 1.0])
    lateral *= np.sign(lateral[0] * c[0]) / np.linalg.norm(lateral)
    assert d @ lateral > np.cos(np.radians(25.0)) * np.linalg.norm(d)
