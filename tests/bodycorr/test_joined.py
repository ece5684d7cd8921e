"""Parts a point cloud's surface joined (hands pressed together), cut off for the landmark model to read
the body (bodycorr.joined, data_schema.scan.cut_away)."""
import numpy as np
import pytest
import trimesh

from data_schema.landmarks import LANDMARK_INDEX
from lmnet.model import readability


def test_cut_away_keeps_the_body_and_marks_the_rims():
    """Cut around one end of a capsule: the far end's cap goes with the cut (the largest piece stays),
    the rim's vertices are recorded, the file's vertex ids follow the kept vertices."""
    from data_schema.scan import cut_away, scan_from_arrays

    body = trimesh.creation.capsule(height=1.6, radius=0.15, count=[24, 24]).subdivide_to_size(0.03)
    scan = scan_from_arrays(body.vertices, body.faces, units="m")
    top = scan.vertices[np.argmax(scan.vertices[:, 2])]
    cut = cut_away(scan, top[None], 0.2, "cut off for a test")
    assert cut.report[-1] == "cut off for a test"
    assert np.linalg.norm(cut.vertices - top, axis=1).min() >= 0.2
    assert cut.area < scan.area and cut.area > 0.8 * scan.area
    rim = cut.vertices[cut.meta["cut_rims"]]
    assert len(rim) >= 12 and np.all(np.abs(rim[:, 2] - rim[:, 2].mean()) < 0.05)   # one ring, at the cut
    np.testing.assert_allclose(cut.vertices, scan.vertices[cut.source_ids])
    assert cut_away(cut, top[None], 0.2, "again").meta["cut_rims"].size >= len(rim)


@pytest.fixture(scope="module")
def hands_together(shared_data, tmp_path_factory):
    """FAUST tr_reg_006 (arms forward, fingers interlaced) as a point cloud, and its true landmarks."""
    from data_schema.landmark_io import read_vertex_id_table
    from data_schema.scan import load_scan

    mesh = trimesh.load(shared_data / "faust_dev/remeshed_10k/tr_reg_006.ply", process=False)
    ids, _ = read_vertex_id_table(shared_data / "faust_dev/landmarks.json")
    path = tmp_path_factory.mktemp("joined") / "cloud.ply"
    trimesh.PointCloud(mesh.vertices).export(path)
    return load_scan(path), np.asarray(mesh.vertices)[ids]


def test_hands_a_point_cloud_joined_are_cut_off_for_the_landmarks(hands_together):
    """The two hands' points make one surface, the arms a loop, and the model reads no body: its best
    option puts the head 40 cm off and scores under zero. With the joined hands cut off the body is
    read again: the head within 5 cm, every landmark but the hands within 10 cm, the hands missing."""
    from bodycorr.joined import READ_SCORE, UNREAD_SCORE, read_joined
    from bodycorr.model_assets import default_model
    from bodycorr.partial import landmark_options, scan_missing_landmarks

    scan, truth = hands_together
    model = default_model()
    first = landmark_options(model, scan)
    before = first[0]
    assert readability(first) < UNREAD_SCORE
    assert np.linalg.norm(before.points[LANDMARK_INDEX["head"]] - truth[LANDMARK_INDEX["head"]]) > 0.2
    cut, options = read_joined(model, scan)
    assert cut is not scan and readability(options) >= READ_SCORE
    said = [line for line in cut.report if "could not read the body" in line]
    assert len(said) == 1 and "then scored" in said[0] and len(cut.meta["cut_rims"])
    assert not any("handles: where body parts touch" in line for line in cut.report)
    err = np.linalg.norm(np.asarray(options[0].points) - truth, axis=1)
    hands = [LANDMARK_INDEX["r_hand"], LANDMARK_INDEX["l_hand"]]
    assert err[LANDMARK_INDEX["head"]] < 0.05 and np.delete(err, hands).max() < 0.10, np.round(err, 3)
    assert set(scan_missing_landmarks(cut, options[0].points)) == {"r_hand", "l_hand"}


def test_a_body_the_model_reads_is_not_cut(shared_data, tmp_path):
    """A point cloud of a body whose parts do not touch (tr_reg_000, standing) keeps its surface."""
    from bodycorr.joined import read_joined
    from bodycorr.model_assets import default_model
    from data_schema.scan import load_scan

    mesh = trimesh.load(shared_data / "faust_dev/remeshed_10k/tr_reg_000.ply", process=False)
    path = tmp_path / "cloud.ply"
    trimesh.PointCloud(mesh.vertices).export(path)
    scan = load_scan(path)
    same, options = read_joined(default_model(), scan)
    assert same is scan and options[0].score > 240


def test_arms_whose_hands_were_cut_off_are_fitted_without_them(hands_together, default_template):
    """The whole pipeline on the hands-together point cloud: the hands are missing, the template's hands
    have no data (left to the skeleton, along the forearms), the fitted body's other landmarks lie within
    7 cm of the truth and its hands within 15 cm (before the cut: the head 41 cm off, the left elbow and
    hand 43 and 74 cm; without the hands' targets along the forearms, the forearms crossed, 32 cm)."""
    from bodycorr.pipeline import correspond

    scan, truth = hands_together
    res = correspond(scan, default_template)
    o = res.options[res.chosen]
    assert set(o.missing) == {"r_hand", "l_hand"}
    assert o.without_data is not None and o.without_data.sum() > 0
    err = np.linalg.norm(np.asarray(o.landmarks) - truth, axis=1)
    hands = [LANDMARK_INDEX["r_hand"], LANDMARK_INDEX["l_hand"]]
    assert np.delete(err, hands).max() < 0.07 and err[hands].max() < 0.15, np.round(err, 3)
    assert any(f.startswith("partial scan") for f in res.flags)


def test_a_body_no_cut_makes_readable_is_kept_and_warned_about(hands_together, monkeypatch):
    """When no cut of the joined parts lifts the best option to a readable score (here the bar is set out
    of reach, and one group tried), the scan keeps its surface and its report a warning."""
    from dataclasses import replace

    from bodycorr import joined
    from bodycorr.model_assets import default_model

    scan, _ = hands_together
    one = replace(scan, meta={**scan.meta, "joined": scan.meta["joined"][:1]})
    monkeypatch.setattr(joined, "READ_SCORE", 1e9)
    monkeypatch.setattr(joined, "JOINED_CUT_CELLS", (5.0,))
    kept, options = joined.read_joined(default_model(), one)
    assert np.array_equal(kept.faces, scan.faces) and readability(options) < joined.UNREAD_SCORE
    assert kept.report[-1].startswith("warning: the landmark model could not read the body")
