"""The tip check on real bodies: a FAUST body's predicted fingertips (2 mm from the truth) are trusted,
a SCAPE body's (5-6 cm off) are not, and an unsure tip weighs as an ordinary landmark."""
from __future__ import annotations

import numpy as np
import pytest

from data_schema.landmarks import LANDMARK_INDEX

HANDS = [0, 1]  # r_hand, l_hand in bodycorr.partial.TIPS


def _confidence_and_error(path, truth_table):
    from bodycorr.model_assets import default_model
    from bodycorr.tips import tip_confidence
    from data_schema.landmark_io import read_vertex_id_table
    from data_schema.scan import load_scan

    scan = load_scan(path)
    best = list(default_model().predict(scan))[0]
    ids, _ = read_vertex_id_table(truth_table)
    err = np.linalg.norm(best.points - scan.vertices[ids], axis=1)
    return tip_confidence(scan.vertices, scan.faces, best.points), err


@pytest.mark.parametrize("name", ["tr_reg_006", "tr_reg_001"])
def test_faust_fingertips_are_trusted(shared_data, name):
    """Arms crossed on the chest (pose 6, where the tip weight bought 1.7 cm) and hands on the hips (pose 1,
    the fingertips touching the body): the predicted tip is the geodesic extreme from the elbow."""
    conf, err = _confidence_and_error(shared_data / f"faust_dev/remeshed_10k/{name}.ply",
                                      shared_data / "faust_dev/landmarks.json")
    assert err[[LANDMARK_INDEX["r_hand"], LANDMARK_INDEX["l_hand"]]].max() < 0.01
    assert np.all(conf[HANDS] == 1.0), conf
    assert np.all(conf[2:] == 0.0), conf  # heels and toes pull as ordinary landmarks


def test_scape_fingertips_are_not_trusted(shared_data):
    """SCAPE mesh064: the predicted hands lie 5-6 cm from the truth, away from the geodesic extreme."""
    conf, err = _confidence_and_error(shared_data / "scape/mesh064.ply", shared_data / "scape/landmarks.json")
    assert err[[LANDMARK_INDEX["r_hand"], LANDMARK_INDEX["l_hand"]]].min() > 0.03
    assert np.all(conf == 0.0), conf


def test_an_unsure_tip_weighs_as_an_ordinary_landmark():
    from bodycorr.partial import tip_weights

    r, lh, heel = LANDMARK_INDEX["r_hand"], LANDMARK_INDEX["l_hand"], LANDMARK_INDEX["r_heel"]
    w = tip_weights(3.0, 0.1, confidence=[1.0, 0.5, 0.0, 0.0, 0.0, 0.0])
    assert w[r] == 3.0 and w[lh] == pytest.approx(1.55) and w[heel] == 0.1
    assert np.array_equal(tip_weights(3.0, 0.1), tip_weights(3.0, 0.1, confidence=np.ones(6)))
