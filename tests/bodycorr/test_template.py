"""The default rigged template: mesh, frame, landmarks, skeleton and skinning weights."""
from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from matplotlib.image import imread

from bodycorr.assets import default_template_path
from bodycorr.cli import main
from data_schema import skeleton as sk
from data_schema.errors import SchemaError
from data_schema.landmarks import LANDMARK_INDEX, LANDMARK_NAMES, MIRROR_PERMUTATION, front_direction
from data_schema.template import Template, load_template, save_template

B = {n: i for i, n in enumerate(sk.BONE_NAMES)}
J = sk.JOINT_INDEX


def winding_numbers(vertices, faces, points):
    """Generalised winding number of each point w.r.t. a closed triangle mesh (1 inside, 0 outside).

    Written out here (van Oosterom-Strackee solid angles) so that the test does not rely on the
    ray-casting backends trimesh may or may not have.
    """
    tri = vertices[faces]
    out = []
    for p in points:
        a, b, c = (tri[:, k] - p for k in range(3))
        la, lb, lc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
        num = np.einsum("ij,ij->i", a, np.cross(b, c))
        den = la * lb * lc + np.einsum("ij,ij->i", a, b) * lc + np.einsum("ij,ij->i", b, c) * la \
            + np.einsum("ij,ij->i", c, a) * lb
        out.append(2.0 * np.arctan2(num, den).sum() / (4 * np.pi))
    return np.array(out)


def lbs_identity(t: Template) -> np.ndarray:
    """Linear blend skinning with every bone at the identity transform: sum_b w_ib * (R_b x_i + t_b)."""
    R = np.repeat(np.eye(3)[None], sk.N_BONES, axis=0)
    T = np.zeros((sk.N_BONES, 3))
    per_bone = np.einsum("bij,nj->nbi", R, t.vertices) + T[None]
    return np.einsum("nb,nbi->ni", t.weights, per_bone)


def test_mesh_is_one_closed_surface(default_template):
    t = default_template
    m = trimesh.Trimesh(t.vertices, t.faces, process=False)
    assert m.is_watertight and m.is_winding_consistent
    assert m.volume > 0.03  # outward-facing, a body's volume in m^3
    assert len(trimesh.graph.connected_components(m.face_adjacency, nodes=np.arange(len(t.faces)))) == 1
    assert len(np.unique(t.faces)) == len(t.vertices)  # no unreferenced vertices
    assert t.vertices.dtype == np.float64 and t.faces.dtype == np.int64
    # a resolution fit for a scan template: 13380 MakeHuman body vertices, centimetre-scale edges
    assert 5000 < len(t.vertices) < 20000
    assert 1 < len(t.faces) / len(t.vertices) < 2.1


def test_frame_and_height(default_template):
    t = default_template
    lm = {n: t.landmarks[i] for i, n in enumerate(LANDMARK_NAMES)}
    assert 1.6 <= t.height <= 1.9
    assert lm["head"][1] > lm["crotch"][1] > lm["l_knee"][1] > lm["l_heel"][1]
    assert lm["head"][1] - max(lm["l_heel"][1], lm["r_heel"][1]) > 1.5
    for s in ("l_", "r_"):
        assert lm[s + "toe"][2] > lm[s + "heel"][2] + 0.15  # facing +z
    for name in ("shoulder", "elbow", "hand", "knee", "heel", "toe"):
        assert lm["l_" + name][0] > 0.03 and lm["r_" + name][0] < -0.03  # subject's left at +x
    assert np.allclose(front_direction(t.landmarks), [0, 0, 1], atol=0.15)
    assert t.meta["closed_surface"]["watertight"]


def test_landmarks_are_surface_vertices_at_their_anatomical_places(default_template):
    t = default_template
    ids = t.landmark_ids
    assert ids.shape == (14,) and len(set(ids.tolist())) == 14
    assert np.all(np.isin(ids, t.faces))  # on the surface: used by faces
    # ... and on the outside of the body: 2 mm out along the normal is outside, 2 mm in is inside
    n = trimesh.Trimesh(t.vertices, t.faces, process=False).vertex_normals[ids]
    assert np.all(winding_numbers(t.vertices, t.faces, t.landmarks + 0.002 * n) < 0.5)
    assert np.all(winding_numbers(t.vertices, t.faces, t.landmarks - 0.002 * n) > 0.5)
    v, L = t.vertices, t.landmarks
    lm = {n: L[i] for i, n in enumerate(LANDMARK_NAMES)}
    jt = {n: t.joints[i] for i, n in enumerate(sk.JOINT_NAMES)}
    assert lm["head"][1] == pytest.approx(v[:, 1].max(), abs=0.005)  # top of the head
    for s in ("l_", "r_"):
        side = 1.0 if s == "l_" else -1.0
        # hand = middle fingertip: the arm's far end, next to the hand joint
        assert np.linalg.norm(lm[s + "hand"] - jt[s + "hand"]) < 0.02
        assert np.linalg.norm(lm[s + "hand"] - jt[s + "shoulder"]) > 0.55
        # toe = tip of the 2nd toe: near the front of the foot; heel = back of the heel
        foot = v[(np.sign(v[:, 0]) == side) & (v[:, 1] < jt[s + "ankle"][1])]
        assert lm[s + "toe"][2] > foot[:, 2].max() - 0.02
        assert lm[s + "heel"][2] < foot[:, 2].min() + 0.005
        # acromion: above the shoulder joint and lateral of it
        assert lm[s + "shoulder"][1] > jt[s + "shoulder"][1] + 0.02
        assert side * (lm[s + "shoulder"][0] - jt[s + "shoulder"][0]) > 0.005
        # elbow and knee lateral of their joints; the knee a little above (femoral epicondyle)
        assert side * (lm[s + "elbow"][0] - jt[s + "elbow"][0]) > 0.02
        assert side * (lm[s + "knee"][0] - jt[s + "knee"][0]) > 0.03
        assert 0.0 < lm[s + "knee"][1] - jt[s + "knee"][1] < 0.07
    # proportions like the real landmark sets' (FAUST biacromial 0.23 x height, knee 0.61-0.69 of crotch height)
    assert 0.20 < np.linalg.norm(lm["l_shoulder"] - lm["r_shoulder"]) / t.height < 0.25
    floor = v[:, 1].min()
    assert 0.58 < (lm["l_knee"][1] - floor) / (lm["crotch"][1] - floor) < 0.70
    # crotch between the legs: on the midline, between hips and knees
    assert abs(lm["crotch"][0]) < 1e-6
    assert jt["l_knee"][1] < lm["crotch"][1] < jt["l_hip"][1]


def test_mirrored_landmarks_agree_within_1cm(default_template):
    L = default_template.landmarks
    reflected = L * np.array([-1.0, 1.0, 1.0])
    err = np.linalg.norm(reflected[MIRROR_PERMUTATION] - L, axis=1)
    assert err.max() < 0.01


def test_weights_are_a_partition_of_unity(default_template):
    w = default_template.weights
    assert w.shape == (len(default_template.vertices), 17)
    assert w.min() >= 0.0
    assert np.allclose(w.sum(axis=1), 1.0, atol=1e-9)
    # every bone that moves a body part carries weight; the hip bones carry a little
    mass = w.sum(axis=0)
    for name in sk.BONE_NAMES:
        assert mass[B[name]] > 10, name
    assert mass[B["l_hip"]] < mass[B["l_thigh"]] and mass[B["r_hip"]] < mass[B["r_thigh"]]
    assert np.allclose(mass[sk.mirror_bone_permutation()], mass, rtol=1e-6)


def test_skinning_with_identity_pose_reproduces_rest_mesh(default_template):
    assert np.allclose(lbs_identity(default_template), default_template.vertices, atol=1e-12, rtol=0)


def test_dominant_bones_are_plausible(default_template):
    t = default_template
    dom = t.dominant_bone
    expect = {
        "head": {"head"}, "crotch": {"lower_back", "l_hip", "r_hip", "l_thigh", "r_thigh"},
        "r_shoulder": {"r_clavicle", "r_upper_arm"}, "l_shoulder": {"l_clavicle", "l_upper_arm"},
        "r_elbow": {"r_upper_arm", "r_forearm"}, "l_elbow": {"l_upper_arm", "l_forearm"},
        "r_hand": {"r_forearm"}, "l_hand": {"l_forearm"},
        "r_knee": {"r_thigh", "r_shin"}, "l_knee": {"l_thigh", "l_shin"},
        "r_heel": {"r_foot"}, "l_heel": {"l_foot"}, "r_toe": {"r_foot"}, "l_toe": {"l_foot"},
    }
    for name, bones in expect.items():
        got = sk.BONE_NAMES[dom[t.landmark_ids[LANDMARK_INDEX[name]]]]
        assert got in bones, (name, got)
    # no vertex is dominated by a bone far from it (an arm vertex coloured as torso, a foot as a hand)
    seg = np.stack([t.joints[[h for h, _ in sk.BONE_JOINTS]], t.joints[[e for _, e in sk.BONE_JOINTS]]], 1)
    a, b = seg[dom, 0], seg[dom, 1]
    tt = np.clip(np.einsum("ij,ij->i", t.vertices - a, b - a) / np.einsum("ij,ij->i", b - a, b - a), 0, 1)
    d = np.linalg.norm(t.vertices - (a + tt[:, None] * (b - a)), axis=1)
    assert d.max() < 0.2
    limb = ~np.isin(dom, [B["lower_back"], B["upper_back"], B["head"]])
    assert d[limb].max() < 0.13
    # left bones dominate only at +x, right bones only at -x
    left = np.isin(dom, [i for i, n in enumerate(sk.BONE_NAMES) if n.startswith("l_")])
    right = np.isin(dom, [i for i, n in enumerate(sk.BONE_NAMES) if n.startswith("r_")])
    assert t.vertices[left, 0].min() > -0.01 and t.vertices[right, 0].max() < 0.01


def test_skeleton_is_inside_the_body_and_symmetric(default_template):
    t = default_template
    wn = winding_numbers(t.vertices, t.faces, t.joints)
    assert np.all(wn > 0.5), dict(zip(sk.JOINT_NAMES, wn.round(2)))
    mirrored = t.joints[sk.mirror_joint_permutation()] * np.array([-1.0, 1.0, 1.0])
    assert np.abs(mirrored - t.joints).max() < 1e-6
    j = {n: t.joints[i] for i, n in enumerate(sk.JOINT_NAMES)}
    assert j["head"][1] > j["neck"][1] > j["spine"][1] > j["pelvis"][1] > j["l_knee"][1] > j["l_ankle"][1]
    assert j["l_toe"][2] > j["l_ankle"][2] + 0.1


def test_source_vertex_ids_map_to_makehuman(default_template):
    t = default_template
    src = t.source_vertex_ids
    assert src is not None and src.shape == (len(t.vertices),) and src.dtype == np.int64
    assert len(np.unique(src)) == len(src)
    assert t.meta["source_scale"] == pytest.approx(0.1)


def test_save_load_round_trip(default_template, tmp_path):
    t = default_template
    p = save_template(t, tmp_path / "x.template.npz")
    u = load_template(p)
    for name in ("vertices", "faces", "landmark_ids", "joints", "weights", "source_vertex_ids", "interior"):
        assert np.array_equal(getattr(u, name), getattr(t, name)), name
    assert u.name == t.name and u.meta["bone_map"] == t.meta["bone_map"]
    # without the optional array
    bare = Template(t.vertices, t.faces, t.landmark_ids, t.joints, t.weights, name="bare")
    v = load_template(save_template(bare, tmp_path / "bare.template.npz"))
    assert v.source_vertex_ids is None and v.interior is None and np.array_equal(v.vertices, t.vertices)
    with pytest.raises(SchemaError):
        Template(t.vertices, t.faces, t.landmark_ids, t.joints, t.weights, source_vertex_ids=np.arange(3))
    with pytest.raises(SchemaError, match="interior"):
        Template(t.vertices, t.faces, t.landmark_ids, t.joints, t.weights, interior=np.ones(len(t.vertices)))


def test_the_mouth_is_the_interior(default_template):
    """MakeHuman's body goes on behind the lips into a mouth and lines the eye sockets; the cavities found
    are those (and a few vertices deep between the toes), and the template's interior is the mouth."""
    from fitting import cavity_vertices

    t = default_template
    inside = t.interior
    assert inside is not None and 200 < inside.sum() < 400
    assert np.all(t.dominant_bone[inside] == B["head"])
    cavities = cavity_vertices(t.vertices, t.faces)
    assert np.all(cavities[inside]) and 500 < cavities.sum() < 1000
    bones = t.dominant_bone[cavities]
    assert (bones == B["head"]).sum() > 0.97 * cavities.sum() and set(bones) <= {B["head"], B["l_foot"], B["r_foot"]}
    # the mouth lies below the eyes' cavities, between the lips' height and the ears
    eyes = cavities & ~inside & (t.dominant_bone == B["head"])
    assert t.vertices[inside, 1].max() < t.vertices[eyes, 1].min()
    # symmetric: the mirror image of each interior vertex is (next to) an interior vertex
    mirrored = t.vertices[inside] * np.array([-1.0, 1.0, 1.0])
    near = np.argmin(np.linalg.norm(t.vertices[None, :, :] - mirrored[:, None, :], axis=2), axis=1)
    assert inside[near].mean() > 0.98
    # behind the face: every interior vertex lies behind the tip of the nose, and none is a landmark
    head = t.vertices[t.dominant_bone == B["head"]]
    assert t.vertices[inside, 2].max() < head[:, 2].max()
    assert not inside[t.landmark_ids].any()
    # a ball has no cavity
    ball = trimesh.creation.icosphere(subdivisions=3, radius=0.1)
    assert not cavity_vertices(ball.vertices, ball.faces).any()


def test_asset_is_small():
    assert default_template_path().stat().st_size < 3_000_000


def test_template_command_writes_mesh_landmarks_and_picture(tmp_path):
    out = tmp_path / "t"
    assert main(["template", "--out", str(out), "-q"]) == 0
    m = trimesh.load(out / "template.ply", process=False)
    t = load_template(default_template_path())
    assert np.allclose(m.vertices, t.vertices) and len(m.faces) == len(t.faces)
    doc = json.loads((out / "landmarks.json").read_text())
    assert doc["units"] == "m" and list(doc["landmarks"]) == list(LANDMARK_NAMES)
    assert np.allclose([doc["landmarks"][n] for n in LANDMARK_NAMES], t.landmarks)
    img = imread(out / "template.png")
    assert img.shape[1] > 2 * img.shape[0]  # several panels side by side
    assert img[..., :3].var() > 1e-3
    # a template given with --template is used; a missing one is a one-line error (exit 2)
    assert main(["template", "--out", str(tmp_path / "u"), "--template", str(default_template_path()), "-q"]) == 0
    assert main(["template", "--out", str(tmp_path / "v"), "--template", str(tmp_path / "nope.npz"), "-q"]) == 2
    assert main(["template", "--out", str(out / "template.ply"), "-q"]) == 2  # --out is a file


def test_template_command_remeshes_evenly(tmp_path):
    out = tmp_path / "even"
    assert main(["template", "--out", str(out), "--edge-length", "20", "-q"]) == 0
    even = load_template(out / "template.template.npz")
    t = load_template(default_template_path())
    assert len(even.vertices) < len(t.vertices)
    m = trimesh.load(out / "template.ply", process=False)
    assert len(m.vertices) == len(even.vertices)
    doc = json.loads((out / "landmarks.json").read_text())
    assert np.allclose([doc["landmarks"][n] for n in LANDMARK_NAMES], even.landmarks)
    assert main(["template", "--out", str(tmp_path / "bad"), "--edge-length", "0.016", "-q"]) == 2  # meters given


def test_template_command_rigs_a_users_own_mesh(tmp_path):
    """``--from-mesh``: the demo scan (a generated body) becomes a template whose landmarks are its true
    ones, whose skeleton lies inside it, and which every command can load with --template."""
    from bodycorr.assets import demo_scan_paths
    from data_schema.landmark_io import read_landmarks

    scan_path = demo_scan_paths()[0]
    out = tmp_path / "mine"
    assert main(["template", "--from-mesh", str(scan_path), "--out", str(out), "-q"]) == 0
    t = load_template(out / "template.template.npz")
    mesh = trimesh.load(scan_path, process=False)
    assert len(t.vertices) == len(mesh.vertices) and len(t.faces) == len(mesh.faces)
    # the landmarks found are the scan's true ones (compared rotation-free, by their pairwise distances)
    truth = read_landmarks(scan_path.with_name("demo_scan.landmarks.json"))[0]
    d_new = np.linalg.norm(t.landmarks[:, None] - t.landmarks[None], axis=-1)
    d_true = np.linalg.norm(truth[:, None] - truth[None], axis=-1)
    assert np.median(np.abs(d_new - d_true)) < 0.02
    # a rig: weights a partition of unity, joints inside the body, the template frame (up +y)
    assert np.allclose(t.weights.sum(axis=1), 1.0, atol=1e-6)
    assert (winding_numbers(t.vertices, t.faces, t.joints) > 0.5).mean() >= 0.9
    assert np.ptp(t.vertices, axis=0).argmax() == 1
    # bad input: one line, exit 2
    assert main(["template", "--from-mesh", str(tmp_path / "none.ply"), "--out", str(tmp_path / "x"), "-q"]) == 2
