"""The correspondence-error protocol on real FAUST bodies: perfect fits score 0, wrong ones do not."""
import numpy as np
import trimesh

from bodycorr.evaluation import (ErrorSummary, evaluation_pairs, ground_truth_vertices, map_correspondence_error,
                                 pair_correspondence_error, closest_surface_points)
from data_schema.database import shared_database


def test_pairs_follow_subject_and_pose():
    db = shared_database("faust_dev/registrations")
    pairs = evaluation_pairs(list(db))
    assert len(pairs["inter"]) == 10 * 10  # 10 poses x C(5, 2) subject pairs
    assert len(pairs["intra"]) == 5 * 45
    a, b = pairs["inter"][0]
    assert db[a].meta["pose"] == db[b].meta["pose"] and db[a].meta["subject"] != db[b].meta["subject"]


def test_registrations_as_fits_have_zero_error_and_a_mirror_does_not():
    db = shared_database("faust_dev/registrations")
    a, b = db["tr_reg_000"], db["tr_reg_010"]
    mesh_a = trimesh.load(a.mesh, process=False)
    mesh_b = trimesh.load(b.mesh, process=False)
    faces = np.asarray(mesh_a.faces)
    gt_a = ground_truth_vertices(a.mesh, 6890, 1.0)
    gt_b = ground_truth_vertices(b.mesh, 6890, 1.0)
    e = pair_correspondence_error(mesh_a.vertices, mesh_b.vertices, faces, gt_a, gt_b)
    assert ErrorSummary.of(e).mean_cm < 0.01
    # A fit of B that is B shifted by 10 cm: every vertex 10 cm off.
    e2 = pair_correspondence_error(mesh_a.vertices, mesh_b.vertices + [0.1, 0, 0], faces, gt_a, gt_b)
    s = ErrorSummary.of(e2)
    assert abs(s.mean_cm - 10.0) < 0.01 and s.under_5cm == 0.0


def test_map_error_on_a_known_map():
    db = shared_database("faust_dev/registrations")
    m = trimesh.load(db[0].mesh, process=False)
    pts = m.sample(500, seed=0) if "seed" in trimesh.sample.sample_surface.__code__.co_varnames else m.sample(500)
    f, bary, d = closest_surface_points(m.vertices, m.faces, pts)
    assert d.max() < 1e-6
    assert map_correspondence_error(m.vertices, m.faces, pts, f, bary).max() < 1e-6
    assert np.allclose(map_correspondence_error(m.vertices + [0, 0.02, 0], m.faces, pts, f, bary), 0.02)


def test_degenerate_fitted_triangles_give_finite_maps():
    """A shape fit can collapse triangles; the maps through them must stay finite (no NaN weights)."""
    v = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [2, 0, 0], [2, 0, 0.0]])
    f = np.array([[0, 1, 2], [1, 3, 4]])
    face, bary, d = closest_surface_points(v, f, np.array([[2.1, 0, 0], [0.2, 0.2, 0.1]]))
    assert np.all(np.isfinite(bary)) and np.allclose(bary.sum(axis=1), 1)
    assert np.allclose(d, 0.1)
    e = pair_correspondence_error(v, v, f, np.array([[2.1, 0, 0]]), np.array([[2.0, 0, 0]]))
    assert np.allclose(e, 0.0)


def test_one_failed_fit_does_not_fail_its_partners():
    """Four scans of one person, the fourth fitted mirrored: its pairs are 90 cm off, the others' 2 cm."""
    from bodycorr.evaluation import SUCCESS_ERROR_CM, scan_pair_error

    pair_cm = {("a", "b"): 2.0, ("a", "c"): 2.5, ("b", "c"): 1.5, ("a", "d"): 90.0, ("b", "d"): 91.0, ("c", "d"): 89.0}
    per_scan = {s: [e for pair, e in pair_cm.items() if s in pair] for s in "abcd"}
    assert all(scan_pair_error(per_scan[s]) < SUCCESS_ERROR_CM for s in "abc")
    assert scan_pair_error(per_scan["d"]) > SUCCESS_ERROR_CM
    assert np.mean(per_scan["a"]) > SUCCESS_ERROR_CM   # what the mean said of a good fit
