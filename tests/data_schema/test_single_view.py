"""A body seen from one side only (one depth camera's view), on real FAUST bodies: recognised, completed
behind its silhouette for the landmark stage, and left alone when it is a whole or a cut body."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

from data_schema.landmarks import front_direction
from data_schema.scan import scan_from_arrays
from data_schema.single_view import one_sidedness, seen_from

CAMERA_M = 2.5


def view_of(v: np.ndarray, f: np.ndarray, seen: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The mesh of the ``seen`` vertices (the faces whose three corners are seen)."""
    keep = np.flatnonzero(seen)
    remap = -np.ones(len(v), np.int64)
    remap[keep] = np.arange(len(keep))
    return v[keep], remap[f[np.all(seen[f], axis=1)]]


@pytest.fixture(scope="module")
def body(shared_data, faust_ids):
    """FAUST remeshed_10k tr_reg_000 (standing, arms away from the body): vertices, faces, the front."""
    m = trimesh.load(shared_data / "faust_dev/remeshed_10k/tr_reg_000.ply", process=False, maintain_order=True)
    v, f = np.asarray(m.vertices, float), np.asarray(m.faces, np.int64)
    return v, f, front_direction(v[faust_ids])


@pytest.fixture(scope="module")
def front_view(body):
    v, f, front = body
    return view_of(v, f, seen_from(v, f, v.mean(axis=0) + CAMERA_M * front))


def test_a_front_view_is_completed_behind_its_silhouette(body, front_view):
    v, f, front = body
    scan = scan_from_arrays(*front_view, units="m")
    assert any("one side of the body only" in line for line in scan.report), scan.report
    assert not any("open edges" in line for line in scan.report), scan.report
    done = scan.meta["single_view"]
    # the scan itself stays the visible side; the completed body begins with its vertices
    assert np.array_equal(done["vertices"][: scan.n_vertices], scan.vertices)
    assert 0.35 < done["invented"].mean() < 0.6
    assert np.all(done["invented"][: scan.n_vertices] == 0)
    completed = trimesh.Trimesh(done["vertices"], done["faces"], process=False)
    # outward: the visible side faces the camera, the made-up side away from it
    assert np.median(scan.normals @ front) > 0.5
    assert np.median(completed.vertex_normals[done["invented"]] @ front) < -0.5
    # the made-up side lies near the true hidden side (a person's back is not the mirror of the front
    # to the centimetre: the chest is deeper than the shoulder blades' curve)
    truth = trimesh.Trimesh(v, f, process=False)
    gap = trimesh.proximity.closest_point(truth, done["vertices"][done["invented"]])[1]
    assert np.median(gap) < 0.025, np.percentile(gap, [50, 90])
    # as deep as the body at the chest, hips and thighs (front to back, within 30%)
    lo, hi = v[:, 1].min(), v[:, 1].max()
    for share in (0.72, 0.6, 0.3):
        y = lo + share * (hi - lo)
        depth = [np.ptp(p[np.abs(p[:, 1] - y) < 0.01] @ front) for p in (v, done["vertices"])]
        assert abs(depth[1] / depth[0] - 1) < 0.3, (share, depth)


def test_whole_and_holed_bodies_are_no_single_views(body):
    v, f, front = body
    assert one_sidedness(v, f)[0] < 0.01
    # a 10 cm hole in the back is a partial scan, not a view
    back = v[np.argmin(v @ front)]
    holed = view_of(v, f, np.linalg.norm(v - back, axis=1) > 0.05)
    assert one_sidedness(*holed)[0] < 0.05
    scan = scan_from_arrays(*holed, units="m")
    assert "single_view" not in scan.meta
