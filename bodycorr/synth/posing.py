"""Posing a shaped body: skinning (``fitting.skeleton``), floor placement, self-intersection check.

The skinning is ``fitting``'s linear blend skinning with the template's weights; here we only
turn a :class:`~bodycorr.synth.postures.Posture` into its 72 parameters, and check the result.

Self-intersection test (cheap: 0.05-0.15 s, see ``benchmarks/RESULTS.md``). Body parts are the
vertices' dominant bones. For every vertex ``p`` of a part, ``q`` is its nearest vertex (within
3 cm) among the parts that are not neighbours in the skeleton (bone-tree distance > 2: forearm vs.
trunk, hand vs. head, thigh vs. the other thigh...), found with one kd-tree per part; ``p`` is
*inside* by ``-(p - q) . n_q`` (``n_q`` the outward normal at ``q``). Depths are taken relative to
the same body in its rest pose, where distant parts already meet (the crotch, heavy thighs). A
posture fails when more than 5 vertices are inside by more than the tolerance (default 6 mm);
it is then redrawn, and finally repaired by blending towards the A-pose
(:func:`pose_without_intersection`). Known blind spot: a part that passes entirely through another
one (deeper than 3 cm everywhere) is not seen; the limb limits make that rare.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial import cKDTree

from data_schema import skeleton as sk
from data_schema.scan import vertex_normals

from . import postures as pl


def _bone_distance() -> np.ndarray:
    """(17, 17) int: bones between two bones along the skeleton tree (scipy's shortest paths)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import shortest_path

    n = sk.N_BONES
    child = [b for b, p in enumerate(sk.BONE_PARENTS) if p >= 0]
    parent = [sk.BONE_PARENTS[b] for b in child]
    tree = coo_matrix((np.ones(len(child)), (child, parent)), shape=(n, n))
    return shortest_path(tree, directed=False, unweighted=True).astype(int)


BONE_DISTANCE = _bone_distance()
#: The repair's blend towards the A-pose grows by this share per step, for at most this many steps
#: (the last one reaches the A-pose itself).
REPAIR_STEP = 0.15
REPAIR_STEPS = 7


@dataclass(frozen=True)
class PosedBody:
    """A posed body: vertices (n, 3) on the template's faces, joints (18, 3), the 72 parameters."""

    vertices: np.ndarray
    joints: np.ndarray
    params: np.ndarray
    used: dict


def pose_body(vertices: np.ndarray, joints: np.ndarray, weights: np.ndarray, posture: pl.Posture,
              yaw_deg: float = 0.0) -> PosedBody:
    """Skin a shaped rest body into ``posture``, turned by ``yaw_deg`` about +y, feet on y = 0.

    The pelvis joint ends at x = z = 0 and the lowest vertex at y = 0.
    """
    from fitting.skeleton import forward_kinematics, posed_joints, skin

    R_local, used = pl.local_rotations(posture, joints)
    yaw = pl._rot([0.0, 1.0, 0.0], yaw_deg)
    x = pl.pose_params(R_local, root_rotation=yaw)
    G = forward_kinematics(x, joints)
    v = skin(vertices, weights, G)
    j = posed_joints(x, joints, G)
    pelvis = j[sk.JOINT_INDEX["pelvis"]]
    shift = np.array([-pelvis[0], -v[:, 1].min(), -pelvis[2]])
    x[5:8] += shift
    return PosedBody(v + shift, j + shift, x, used)


def penetration(vertices: np.ndarray, faces: np.ndarray, part: np.ndarray, radius: float = 0.03,
                min_bone_distance: int = 3, skip_pairs: frozenset = frozenset(),
                normals: np.ndarray | None = None) -> np.ndarray:
    """Per-vertex depth (m) inside a distant body part (0 where none), see the module docstring.

    For every vertex ``p`` of part A, ``q`` is its nearest vertex among the parts far enough from
    A in the skeleton (one kd-tree per part over those parts); the depth is ``-(p - q) . n_q``.
    """
    n = vertex_normals(vertices, faces) if normals is None else normals
    allowed = BONE_DISTANCE >= min_bone_distance
    for i, j in skip_pairs:
        allowed[i, j] = allowed[j, i] = False
    out = np.zeros(len(vertices))
    order = np.argsort(part, kind="stable")
    bounds = np.searchsorted(part[order], np.arange(sk.N_BONES + 1))
    members = [order[bounds[b]:bounds[b + 1]] for b in range(sk.N_BONES)]
    for a in range(sk.N_BONES):
        ids_a = members[a]
        if len(ids_a) == 0:
            continue
        others = np.concatenate([members[b] for b in range(sk.N_BONES) if allowed[a, b]])
        if len(others) == 0:
            continue
        # only candidates near part A's bounding box are worth a tree
        lo, hi = vertices[ids_a].min(0) - radius, vertices[ids_a].max(0) + radius
        near = others[np.all((vertices[others] >= lo) & (vertices[others] <= hi), axis=1)]
        if len(near) == 0:
            continue
        d, k = cKDTree(vertices[near]).query(vertices[ids_a], distance_upper_bound=radius)
        hit = np.isfinite(d)
        if not hit.any():
            continue
        p, q = ids_a[hit], near[k[hit]]
        out[p] = np.maximum(out[p], -((vertices[p] - vertices[q]) * n[q]).sum(1))
    return out


def intersection_report(posed: np.ndarray, rest_depth: np.ndarray, faces: np.ndarray, part: np.ndarray,
                        tol: float = 0.006, max_vertices: int = 5) -> dict:
    """Whether a posed body intersects itself beyond ``tol``: counts and depth of inside vertices.

    Depths are relative to the body's own rest pose (``rest_depth = penetration(rest, ...)``):
    where distant parts meet on the rest surface (the crotch, heavy thighs) the test would
    otherwise fire in every posture.
    """
    depth = penetration(posed, faces, part) - rest_depth
    bad = depth > tol
    pairs = {}
    if bad.any():
        worst = np.flatnonzero(bad)
        for b in np.unique(part[worst]):
            pairs[sk.BONE_NAMES[b]] = int((part[worst] == b).sum())
    return {"ok": bool(bad.sum() <= max_vertices), "vertices_inside": int(bad.sum()),
            "max_depth_m": float(max(depth.max(), 0.0)), "tol_m": tol, "parts": pairs}




def pose_without_intersection(vertices: np.ndarray, joints: np.ndarray, template, posture: pl.Posture,
                              rng: np.random.Generator, *, yaw_deg: float = 0.0, perturbation: float = 1.0,
                              attempts: int = 4, tol: float = 0.006,
                              rest_depth: np.ndarray | None = None) -> tuple[PosedBody, pl.Posture, dict]:
    """A random perturbation of ``posture`` on a shaped body, free of self-intersection beyond ``tol``.

    Up to ``attempts`` perturbations are drawn; if all intersect, the last one is *repaired* by
    blending it towards the A-pose in steps of 15% until the test passes (the blend is recorded).
    Returns the posed body, the posture used and a report for the item's meta.
    """
    faces, part = template.faces, template.dominant_bone
    rest_depth = penetration(vertices, faces, part) if rest_depth is None else rest_depth
    safe = pl.POSTURES["a_pose"]
    p = posture
    rep: dict = {}
    for k in range(attempts):
        p = pl.perturb(posture, rng, perturbation)
        body = pose_body(vertices, joints, template.weights, p, yaw_deg)
        rep = intersection_report(body.vertices, rest_depth, faces, part, tol)
        if rep["ok"]:
            return body, p, {"attempts": k + 1, "repair_blend": 0.0, **rep}
    last = p
    for t in np.arange(1, REPAIR_STEPS + 1) * REPAIR_STEP:
        p = pl.blend(last, safe, float(min(t, 1.0)))
        body = pose_body(vertices, joints, template.weights, p, yaw_deg)
        rep = intersection_report(body.vertices, rest_depth, faces, part, tol)
        if rep["ok"]:
            break
    return body, p, {"attempts": attempts, "repair_blend": round(float(min(t, 1.0)), 2), **rep}
