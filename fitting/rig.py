"""Bring your own template: an automatic 17-bone rig for any human mesh with 14 landmarks.

:func:`rig` places the 18 joints from the landmarks (anatomical linear combinations of the
landmarks, then moved to the inside of the body: to the centroid of the local cross-section of the
limb or torso, or half way through the body along the inward normal), and computes skinning
weights by bone-heat diffusion as in Baran and Popovic's automatic rigging (SIGGRAPH 2007): for
each bone ``b`` solve ``(-Laplacian + H) w_b = H p_b`` on the surface, with the cotangent Laplacian,
``H_ii = 1 / d_i^2`` for the distance ``d_i`` from vertex i to its nearest visible bone, and
``p_b,i = 1`` when bone b is that bone.

:func:`template_from_mesh` wraps it into a :class:`data_schema.template.Template`.
"""
from __future__ import annotations

import logging

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from data_schema.errors import LandmarkError
from data_schema.landmarks import LANDMARK_INDEX as L
from data_schema.landmarks import EPICONDYLE_BACK_DEG, N_LANDMARKS, front_direction
from data_schema.skeleton import BONE_JOINTS, JOINT_INDEX as J, N_BONES, N_JOINTS
from data_schema.template import Template

log = logging.getLogger(__name__)

# The first guess of the joints (:func:`anatomical_joints`): fractions along segments between landmarks,
# adult proportions (the segment named first is the one the fraction is of).
#: pelvis above the crotch and spine, of crotch -> shoulders' middle
PELVIS_UP, SPINE_UP = 0.12, 0.50
#: neck above the shoulders' middle, of shoulders -> head top; head joint below the top, of head -> shoulders
NECK_TO_HEAD, HEAD_TO_SHOULDERS = 0.05, 0.06
#: each hip from the pelvis, of the shoulder width
HIP_LATERAL = 0.21
#: ankle from the heel, of heel -> toe and of heel -> knee; toe joint back from the toe tip, of toe -> heel
ANKLE_TO_TOE, ANKLE_TO_KNEE, TOE_TO_HEEL = 0.22, 0.14, 0.12
#: hand joint back from the fingertip, of hand -> elbow
HAND_TO_ELBOW = 0.06
#: Reading landmarks off a fit (:func:`reading_points`): the landmarks the data sets define as
#: the lateral point of a joint (the outer elbow and knee: the epicondyles), with the joint and the
#: joint the limb's axis comes from.
LATERAL_JOINTS = {"r_elbow": ("r_elbow", "r_shoulder"), "l_elbow": ("l_elbow", "l_shoulder"),
                  "r_knee": ("r_knee", "r_hip"), "l_knee": ("l_knee", "l_hip")}
#: ... whose cross-section loop through the joint is taken within this distance (m) of the joint.
LATERAL_REACH = 0.12
# Moving them inside (:func:`place_joints`), as fractions of the torso length (pelvis -> neck):
#: how far a trunk / limb cross-section may lie from the first guess, the deepest a shoulder goes in
TRUNK_SECTION_REACH, LIMB_SECTION_REACH, SHOULDER_MAX_DEPTH = 0.45, 0.12, 0.09


def anatomical_joints(landmarks: np.ndarray) -> np.ndarray:
    """A first guess of the 18 joints as affine combinations of the 14 landmarks (on the surface
    or near it; :func:`rig` moves them inside). Landmarks in canonical order, (14, 3)."""
    p = np.asarray(landmarks, dtype=float)
    crotch, head = p[L["crotch"]], p[L["head"]]
    rs, ls = p[L["r_shoulder"]], p[L["l_shoulder"]]
    ms = 0.5 * (rs + ls)
    up = ms - crotch
    lat = ls - rs                     # towards the subject's left
    out = np.zeros((N_JOINTS, 3))
    out[J["pelvis"]] = crotch + PELVIS_UP * up
    out[J["spine"]] = crotch + SPINE_UP * up
    out[J["neck"]] = ms + NECK_TO_HEAD * (head - ms)
    out[J["head"]] = head + HEAD_TO_SHOULDERS * (ms - head)
    out[J["r_hip"]] = out[J["pelvis"]] - HIP_LATERAL * lat
    out[J["l_hip"]] = out[J["pelvis"]] + HIP_LATERAL * lat
    for side in ("r", "l"):
        knee, heel, toe = p[L[f"{side}_knee"]], p[L[f"{side}_heel"]], p[L[f"{side}_toe"]]
        out[J[f"{side}_knee"]] = knee
        out[J[f"{side}_ankle"]] = heel + ANKLE_TO_TOE * (toe - heel) + ANKLE_TO_KNEE * (knee - heel)
        out[J[f"{side}_toe"]] = toe + TOE_TO_HEEL * (heel - toe)
        sh, el, ha = p[L[f"{side}_shoulder"]], p[L[f"{side}_elbow"]], p[L[f"{side}_hand"]]
        out[J[f"{side}_shoulder"]] = sh
        out[J[f"{side}_elbow"]] = el
        out[J[f"{side}_hand"]] = ha + HAND_TO_ELBOW * (el - ha)
    return out


def _section_centroid(mesh, point: np.ndarray, axis: np.ndarray, radius: float) -> np.ndarray | None:
    """Centroid of the cross-section loop (plane through ``point`` normal to ``axis``) nearest to
    ``point``; None if there is no loop within ``radius``."""
    axis = np.asarray(axis, float)
    n = np.linalg.norm(axis)
    if n < 1e-12:
        return None
    try:
        path = mesh.section(plane_origin=point, plane_normal=axis / n)
    except (ValueError, IndexError):
        return None
    if path is None:
        return None
    best, best_d = None, np.inf
    for loop in path.discrete:
        if len(loop) < 3:
            continue
        d = np.min(np.linalg.norm(loop - point, axis=1))
        if d < best_d:
            best, best_d = loop, d
    if best is None or best_d > radius:
        return None
    seg = np.diff(best, axis=0)
    length = np.linalg.norm(seg, axis=1)
    if length.sum() <= 0:
        return None
    if np.max(np.linalg.norm(best - best.mean(0), axis=1)) > radius:  # loop far too big (merged parts)
        return None
    mid = 0.5 * (best[1:] + best[:-1])
    return (mid * length[:, None]).sum(0) / length.sum()


def _medial(mesh, point: np.ndarray, max_depth: float = np.inf) -> np.ndarray:
    """Half way through the body along the inward normal at the surface point nearest ``point``
    (at most ``max_depth`` below the surface)."""
    import trimesh

    closest, _, tri = trimesh.proximity.closest_point(mesh, point[None])
    n = mesh.face_normals[tri[0]]
    origin = closest[0] - 1e-4 * n
    locs, _, _ = mesh.ray.intersects_location(origin[None], -n[None], multiple_hits=False)
    if len(locs) == 0:
        return closest[0]
    depth = float(np.linalg.norm(locs[0] - origin))
    return origin - min(0.5 * depth, max_depth) * n


def place_joints(vertices: np.ndarray, faces: np.ndarray, landmark_ids: np.ndarray) -> np.ndarray:
    """The 18 joints of a mesh, inside the body, from its 14 landmark vertices."""
    import trimesh

    v = np.asarray(vertices, dtype=float)
    mesh = trimesh.Trimesh(v, np.asarray(faces, dtype=np.int64), process=False)
    lm = v[np.asarray(landmark_ids)]
    g = anatomical_joints(lm)
    out = g.copy()
    torso = g[J["neck"]] - g[J["pelvis"]]
    size = float(np.linalg.norm(torso))
    # Torso joints: centroid of the horizontal (torso-normal) cross-section of the trunk.
    for name in ("pelvis", "spine", "neck"):
        c = _section_centroid(mesh, g[J[name]], torso, radius=TRUNK_SECTION_REACH * size)
        if c is not None:
            out[J[name]] = c
    # Hips: keep their lateral and vertical place, take the pelvis's front-back depth.
    front = front_direction(lm)
    for name in ("r_hip", "l_hip"):
        out[J[name]] = g[J[name]] + front * float(np.dot(out[J["pelvis"]] - g[J[name]], front))
    limb = {  # joint: (axis from, axis to) for the limb cross-section
        "r_knee": ("r_hip", "r_ankle"), "l_knee": ("l_hip", "l_ankle"),
        "r_ankle": ("r_knee", "r_ankle"), "l_ankle": ("l_knee", "l_ankle"),
        "r_toe": ("r_ankle", "r_toe"), "l_toe": ("l_ankle", "l_toe"),
        "r_elbow": ("r_shoulder", "r_hand"), "l_elbow": ("l_shoulder", "l_hand"),
        "r_hand": ("r_elbow", "r_hand"), "l_hand": ("l_elbow", "l_hand"),
        "head": ("neck", "head"),
    }
    for name, (a, b) in limb.items():
        c = _section_centroid(mesh, g[J[name]], g[J[b]] - g[J[a]], radius=LIMB_SECTION_REACH * size)
        out[J[name]] = c if c is not None else _medial(mesh, g[J[name]])
    for name in ("r_shoulder", "l_shoulder"):
        out[J[name]] = _medial(mesh, g[J[name]], max_depth=SHOULDER_MAX_DEPTH * size)
    return out


def _segment_distances(points: np.ndarray, heads: np.ndarray, tails: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distances (n, k) from points to k segments, and the closest points (n, k, 3)."""
    d = tails - heads                                             # (k,3)
    dd = np.maximum(np.einsum("kj,kj->k", d, d), 1e-300)
    t = np.clip(np.einsum("nkj,kj->nk", points[:, None, :] - heads[None], d) / dd, 0.0, 1.0)
    closest = heads[None] + t[..., None] * d[None]
    return np.linalg.norm(points[:, None, :] - closest, axis=2), closest


def bone_heat_weights(vertices: np.ndarray, faces: np.ndarray, joints: np.ndarray,
                      min_weight: float = 1e-3) -> np.ndarray:
    """Skinning weights (n, 17) by bone-heat diffusion (Baran and Popovic 2007).

    Visibility of a bone from a vertex is approximated by ``(v - c) . n_v > 0`` (the vertex's outward
    normal points away from the closest point ``c`` on the bone), instead of ray casting the segment:
    trimesh's pure-python ray intersector costs about 1 ms per ray here, and the normal test rejects the
    same cases that matter on a body (inner thigh vs. the other leg, inner arm vs. the trunk).
    """
    import potpourri3d as pp

    from data_schema.scan import vertex_normals

    v = np.asarray(vertices, dtype=float)
    f = np.asarray(faces, dtype=np.int64)
    Jt = np.asarray(joints, dtype=float)
    heads = Jt[[h for h, _ in BONE_JOINTS]]
    tails = Jt[[t for _, t in BONE_JOINTS]]
    dist, closest = _segment_distances(v, heads, tails)
    normals = vertex_normals(v, f)
    visible = np.einsum("nkj,nj->nk", v[:, None, :] - closest, normals) > 0
    dvis = np.where(visible, dist, np.inf)
    none = ~np.isfinite(dvis).any(axis=1)
    dvis[none] = dist[none]
    dmin = np.maximum(dvis.min(axis=1), 1e-4)
    nearest = dvis <= dmin[:, None] * (1 + 1e-6) + 1e-12
    p = nearest / nearest.sum(axis=1, keepdims=True)              # (n,17)
    H = 1.0 / dmin ** 2
    Lc = pp.cotan_laplacian(v, f)                                  # positive semi-definite stiffness
    M = pp.vertex_areas(v, f)
    A = (Lc + sp.diags(M * H)).tocsc()
    solve = spla.factorized(A)
    rhs = (M * H)[:, None] * p
    w = np.column_stack([solve(rhs[:, b]) for b in range(N_BONES)])
    w = np.clip(w, 0.0, None)
    w[w < min_weight] = 0.0
    s = w.sum(axis=1, keepdims=True)
    bad = s[:, 0] <= 0
    w[bad] = p[bad]
    s[bad] = 1.0
    return w / s


def rig(vertices: np.ndarray, faces: np.ndarray, landmark_vertex_ids) -> tuple[np.ndarray, np.ndarray]:
    """Rig a human mesh automatically.

    Parameters
    ----------
    vertices : (n, 3) float, meters.
    faces : (m, 3) int.
    landmark_vertex_ids : (14,) vertex id of each landmark, canonical order.

    Returns
    -------
    joints : (18, 3) joint positions inside the body.
    weights : (n, 17) skinning weights, rows summing to 1.
    """
    ids = np.asarray(landmark_vertex_ids, dtype=np.int64)
    v = np.asarray(vertices, dtype=float)
    if ids.shape != (N_LANDMARKS,) or ids.min() < 0 or ids.max() >= len(v):
        raise LandmarkError(f"need {N_LANDMARKS} landmark vertex ids within the mesh, got {ids.tolist()}")
    joints = place_joints(v, faces, ids)
    weights = bone_heat_weights(v, faces, joints)
    return joints, weights


def _canonical_rotation(landmarks: np.ndarray) -> np.ndarray:
    """The axis permutation/sign matrix (3, 3) closest to taking (front, up) of the landmarks to
    (+z, +y): the template frame wants up +y, front +z, subject's left +x."""
    p = np.asarray(landmarks, float)
    up = p[L["head"]] - 0.5 * (p[L["r_heel"]] + p[L["l_heel"]])
    front = front_direction(p)
    def snap(d):
        k = int(np.argmax(np.abs(d)))
        e = np.zeros(3)
        e[k] = np.sign(d[k])
        return e
    u, f = snap(up), snap(front)
    if abs(np.dot(u, f)) > 0.5:  # degenerate (lying body, etc.): use the exact frame, not snapped
        u = up / np.linalg.norm(up)
        f = front - np.dot(front, u) * u
        f /= np.linalg.norm(f)
    left = np.cross(u, f)
    return np.stack([left, u, f])  # rows: where x, y, z of the template come from


def reading_points(vertices: np.ndarray, faces: np.ndarray, joints: np.ndarray,
                   landmark_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Where on the template the 14 landmarks are read off a fit (``correspond``'s ``from_fit``).

    A template's landmark vertices are the fit's targets and the truth its landmark model learnt from,
    and they follow the template's landmark rule, whose elbow lies in front of the lateral
    epicondyle and whose knee above the joint (the default template: 2 cm and 4 cm). The data sets
    define the elbow and the knee as the outer (lateral) point of the joint, so those four are read
    on the limb's cross-section through the joint (perpendicular to its proximal segment): where the
    ray from the section's centre (the limb's axis; the rig's joint may lie off it) in the lateral
    direction (perpendicular to the segment and to the body's front, on the side away from the spine
    joint) turned :data:`data_schema.landmarks.EPICONDYLE_BACK_DEG` towards the back meets the
    surface. It is a point on a face, not a vertex: a 10k-vertex template's edges there are 1-2 cm
    long. The rest are the landmark vertices.

    Parameters
    ----------
    vertices : (n, 3) the template's rest vertices, meters.
    faces : (m, 3) its triangles.
    joints : (18, 3) its joints (:data:`data_schema.skeleton.JOINT_NAMES`).
    landmark_ids : (14,) its landmark vertex ids.

    Returns
    -------
    face_ids : (14,) the face each landmark is read on.
    barycentric : (14, 3) its weights on that face's corners: a fit's landmarks are
        ``(barycentric[:, :, None] * fitted[faces[face_ids]]).sum(axis=1)``.
    A joint whose limb points along the body's front, or whose section or ray finds no surface,
    keeps its landmark vertex.
    """
    import trimesh

    v = np.asarray(vertices, float)
    f = np.asarray(faces, np.int64)
    joints = np.asarray(joints, float)
    ids = np.asarray(landmark_ids, np.int64)
    face_ids = np.array([np.flatnonzero((f == i).any(axis=1))[0] for i in ids], np.int64)   # a face of each
    barycentric = (f[face_ids] == ids[:, None]).astype(float)
    mesh = trimesh.Trimesh(v, f, process=False)
    front = front_direction(v[ids])
    centre = joints[J["spine"]]
    turn = np.radians(EPICONDYLE_BACK_DEG)
    for name, (joint, parent) in LATERAL_JOINTS.items():
        c = joints[J[joint]]
        axis = c - joints[J[parent]]
        axis = axis / max(np.linalg.norm(axis), 1e-12)
        lateral = np.cross(axis, front)
        n = np.linalg.norm(lateral)
        if n < 1e-9:
            continue   # the limb points along the body's front: no lateral side to name
        lateral = lateral / n if lateral @ (c - centre) >= 0 else -lateral / n
        back = -(front - (front @ axis) * axis)
        back /= max(np.linalg.norm(back), 1e-12)
        origin = _section_centroid(mesh, c, axis, LATERAL_REACH)
        if origin is None:
            continue
        direction = np.cos(turn) * lateral + np.sin(turn) * back
        hit, _, tri = mesh.ray.intersects_location(origin[None], direction[None], multiple_hits=False)
        if len(hit) == 0:
            continue
        k = L[name]
        face_ids[k] = tri[0]
        barycentric[k] = trimesh.triangles.points_to_barycentric(v[f[tri[0]]][None], hit[:1])[0]
    return face_ids, barycentric


#: :func:`cavity_vertices`: the mesh is voxelised at this pitch (m) and its solid sealed by a closing
#: with a ball of this radius (m), which shuts openings narrower than its diameter (the lips' seam,
#: the slits of eye sockets without eyes) ...
CAVITY_PITCH = 0.004
CAVITY_SEAL = 0.012
#: ... and a vertex deeper than this (m) inside the sealed solid lies in a cavity. The gaps the
#: closing also fills (between fingers and toes, where scans do have surface) lie within about half
#: a finger's thickness of the sealed surface (on the default template 5 vertices between the toes
#: of each foot lie deeper); a mouth cavity lies 2-5 cm deep, eye sockets 1-2 cm.
CAVITY_DEPTH = 0.012


def cavity_vertices(vertices: np.ndarray, faces: np.ndarray, pitch: float = CAVITY_PITCH,
                    seal: float = CAVITY_SEAL, depth: float = CAVITY_DEPTH) -> np.ndarray:
    """(n,) bool: the vertices of a closed mesh that line a cavity behind a narrow opening.

    An artist's body mesh may go on behind the lips into a mouth and line sockets for eyes that
    were left out (the default template does both); a scan has neither, and a fit that pulls those
    vertices onto the nearest scan surface folds them out over the cheeks. Found on a voxel grid:
    the filled solid (``trimesh`` voxelisation), sealed by a morphological closing and hole filling
    (``scipy.ndimage``), and each vertex's depth inside the sealed solid (its Euclidean distance
    transform). It costs 10-20 s for the default template; run it once, when a template is built.
    """
    import trimesh
    from scipy import ndimage

    v = np.asarray(vertices, float)
    grid = trimesh.Trimesh(v, np.asarray(faces, np.int64), process=False).voxelized(pitch).fill()
    r = int(round(seal / pitch))
    pad = r + 2
    solid = np.pad(grid.matrix, pad)
    zz, yy, xx = np.mgrid[-r:r + 1, -r:r + 1, -r:r + 1]
    sealed = ndimage.binary_fill_holes(ndimage.binary_closing(solid, structure=xx ** 2 + yy ** 2 + zz ** 2 <= r * r))
    inside = ndimage.distance_transform_edt(sealed) * pitch
    idx = np.clip(np.asarray(grid.points_to_indices(v)) + pad, 0, np.array(inside.shape) - 1)
    return inside[idx[:, 0], idx[:, 1], idx[:, 2]] > depth


def data_free_vertices(template: Template, without_data: np.ndarray | None = None) -> np.ndarray | None:
    """(n,) bool: the template vertices a fit gives no data term, or None when there are none: its
    interior (:attr:`Template.interior`, the default template's mouth) and ``without_data`` (vertices the
    scan is known to lack)."""
    cavities = template.interior
    if cavities is None or not cavities.any():
        return without_data
    return cavities if without_data is None else np.asarray(without_data, bool) | cavities


def template_from_mesh(vertices: np.ndarray, faces: np.ndarray, landmark_vertex_ids, name: str = "template",
                       meta: dict | None = None) -> Template:
    """A rigged :class:`Template` from any human mesh standing roughly upright, with its landmarks.

    The mesh is turned (by a right-angle rotation, when needed) into the template frame (up +y,
    front +z, subject's left +x), then rigged with :func:`rig`.
    """
    v = np.asarray(vertices, dtype=float)
    ids = np.asarray(landmark_vertex_ids, dtype=np.int64)
    Rm = _canonical_rotation(v[ids])
    v = v @ Rm.T
    joints, weights = rig(v, faces, ids)
    m = dict(meta or {})
    m.setdefault("rig", "fitting.rig (bone heat)")
    return Template(vertices=v, faces=np.asarray(faces, dtype=np.int64), landmark_ids=ids, joints=joints,
                    weights=weights, name=name, meta=m)


__all__ = ["rig", "place_joints", "anatomical_joints", "bone_heat_weights", "reading_points", "cavity_vertices",
           "data_free_vertices", "template_from_mesh"]
