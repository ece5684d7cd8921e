"""The head's orientation, searched over its bone's rotation.

Only one landmark (the head top) holds the head, and a head is nearly round: turned 15-40 degrees
about its own axis it still lies close to the scan everywhere except at the face, so the
closest-point fits (:func:`fitting.fit_posture`, :func:`fitting.fit_posture_shape`) stop in that
local minimum, and the dense stage then wraps the template's face around the scan's cheek (FAUST
pose 7, hands on the head: the fitted head 14-33 degrees off; ``benchmarks/RESULTS.md``, "A faithful
fit" -> "Session 9 (lead, 2026-12-22): the head's turn, searched"). :func:`search_head` tries
rotations of the head bone about the neck joint (yaw and roll on a grid, then the nod, then a finer
step) and keeps the one whose head lies closest to the scan by a truncated distance (a wrong turn is
then measured by the face alone, not by the hair-to-hand gaps that far points would add).
"""
from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree
from scipy.spatial.transform import Rotation

from . import skeleton as sk

#: The head bone (neck joint -> head joint) and the skinning weight above which a vertex is the head's.
HEAD_BONE, HEAD_WEIGHT = 2, 0.5
#: At most this many head vertices are scored (an even subsample of the head's).
HEAD_POINTS = 800
#: Distances are truncated here (meters): beyond it a point says only that it is off the scan.
TRUNCATION = 0.01
#: A template point pairs with its nearest scan vertex only if their normals differ by < 90 degrees.
NORMAL_GATE_COS = 0.0
#: The coarse sweeps (degrees about the head's own up, side and front axes), then the fine step, which
#: only refines a turn the coarse steps found (alone it nodded most FAUST heads by 5 degrees, for worse):
#: 77 + 7 + 6 head scores, ~0.1 s.
YAW_SWEEP = np.arange(-50.0, 50.1, 10.0)
TILT_SWEEP = np.arange(-30.0, 30.1, 10.0)
FINE_STEP = 5.0
#: A turned head is kept only if it lowers the score by this fraction (else the fit's own head stays).
MIN_GAIN = 0.05


def _quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of (w, x, y, z) quaternions."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def turned_head(params: np.ndarray, yaw: float, pitch: float, roll: float) -> np.ndarray:
    """``params`` with the head bone turned by yaw / pitch / roll degrees about its rest frame's up (y),
    side (x) and front (z) axes, i.e. about the neck joint in the head's own frame."""
    x = np.array(params, float)
    q = Rotation.from_euler("yxz", [yaw, pitch, roll], degrees=True).as_quat()   # (x, y, z, w)
    x[sk.quat_slice(HEAD_BONE)] = _quat_mul(x[sk.quat_slice(HEAD_BONE)], np.array([q[3], q[0], q[1], q[2]]))
    return x


def head_score(params: np.ndarray, rest_vertices: np.ndarray, rest_normals: np.ndarray, weights: np.ndarray,
               rest_joints: np.ndarray, tree: cKDTree, scan_normals: np.ndarray) -> float:
    """Mean truncated squared distance (m^2) of skinned head points to their nearest scan vertices.

    ``rest_vertices`` / ``rest_normals`` / ``weights`` (k, 3) / (k, 3) / (k, 17): the head points of
    the rest body; a point whose nearest scan vertex faces away counts as truncated.
    """
    G = sk.forward_kinematics(params, rest_joints)
    A = np.einsum("nb,bij->nij", weights, G)
    p = np.einsum("nij,nj->ni", A[:, :, :3], rest_vertices) + A[:, :, 3]
    nrm = np.einsum("nij,nj->ni", A[:, :, :3], rest_normals)
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
    d, nn = tree.query(p, distance_upper_bound=TRUNCATION)     # farther points are truncated anyway
    near = np.isfinite(d)
    ok = np.zeros(len(p), bool)
    ok[near] = np.einsum("ij,ij->i", nrm[near], scan_normals[nn[near]]) >= NORMAL_GATE_COS
    return float(np.mean(np.where(ok, d, TRUNCATION) ** 2))


def search_head(params: np.ndarray, rest_vertices: np.ndarray, rest_joints: np.ndarray, weights: np.ndarray,
                faces: np.ndarray, scan_vertices: np.ndarray, scan_normals: np.ndarray,
                tree: cKDTree | None = None, max_angle: float | None = None) -> tuple[np.ndarray, dict]:
    """The head bone's rotation that puts the head closest to the scan.

    Parameters
    ----------
    params : (72,) skeleton parameters of the fit.
    rest_vertices, rest_joints : (n, 3), (18, 3) the rest body those parameters pose (the template's,
        or a shaped body of :func:`fitting.fit_posture_shape`).
    weights : (n, 17) skinning weights; faces (m, 3) for the rest normals.
    scan_vertices, scan_normals : (s, 3) the scan's vertices and unit vertex normals.
    tree : a :class:`scipy.spatial.cKDTree` of ``scan_vertices`` if one is at hand.
    max_angle : the head limit (degrees between head and chest front): turns beyond it are not tried.

    Returns
    -------
    params : (72,) the parameters with the best head turn (unchanged unless it gains :data:`MIN_GAIN`).
    info : ``{"turn_deg": [yaw, pitch, roll], "score_before_mm2", "score_after_mm2", "kept"}``.
    """
    from data_schema.scan import vertex_normals

    from .posture import head_angle

    w = np.asarray(weights, float)
    head = np.flatnonzero(w[:, HEAD_BONE] > HEAD_WEIGHT)
    head = head[:: max(1, int(np.ceil(len(head) / HEAD_POINTS)))]
    rv = np.asarray(rest_vertices, float)
    rn = vertex_normals(rv, np.asarray(faces, np.int64))[head]
    tree = tree if tree is not None else cKDTree(scan_vertices)
    sn = np.asarray(scan_normals, float)

    def score(turn):
        x = turned_head(params, *turn)
        if max_angle is not None and head_angle(x) > max_angle:
            return np.inf
        return head_score(x, rv[head], rn, w[head], rest_joints, tree, sn)

    best = np.zeros(3)
    s0 = best_s = score(best)
    # coarse sweeps, one axis at a time (yaw first: it is the turn the closest points miss most), then
    # a finer step around the best on each axis
    # yaw and roll together (a head turned to the side also leans: FAUST's pose 7 needs both), then the
    # nod, then a finer step around the best on each axis
    fine = (-FINE_STEP, FINE_STEP)
    grid = [(yaw, 0.0, roll) for yaw in YAW_SWEEP for roll in TILT_SWEEP]
    for stage in (grid, "pitch", fine):
        if stage is fine and not best.any():
            break   # the coarse steps found no better turn: a 5-degree nod alone is within the score's noise
        base = best.copy()
        if stage == "pitch":
            stage = [(base[0], a, base[2]) for a in TILT_SWEEP]
        elif stage is fine:
            stage = [base + a * np.eye(3)[axis] for axis in range(3) for a in fine]
        for turn in stage:
            s = score(np.asarray(turn, float))
            if s < best_s:
                best, best_s = np.asarray(turn, float), s
    kept = bool(best_s < (1.0 - MIN_GAIN) * s0)
    out = turned_head(params, *best) if kept else np.array(params, float)
    return out, {"turn_deg": [round(float(a), 1) for a in best], "score_before_mm2": round(s0 * 1e6, 3),
                 "score_after_mm2": round(best_s * 1e6, 3), "kept": kept}


__all__ = ["search_head", "head_score", "turned_head", "HEAD_BONE"]
