"""The descriptor floor (LandmarkModel.desc_min): a landmark that looks like nothing the model learnt
(SCAPE's closed mitten hands) no longer outweighs the rest of the body in the options' ranking, and
the MAP assignments, and so how well a body is read (lmnet.model.readability), stay the network's."""
from dataclasses import replace

import numpy as np

from lmnet.model import DESC_MIN, N_LANDMARKS, readability


def _unfloored(model):
    """A copy of ``model`` without the floor, sharing its learnt tables."""
    off = replace(model)
    for k in ("mean_", "loc_", "desc_", "edge_", "orient_", "orient_cond_", "ref_cloud_"):
        setattr(off, k, getattr(model, k))
    off._prepare()
    off.desc_min = None
    return off


def test_the_floor_lifts_only_the_unlikely_landmarks():
    from bodycorr.model_assets import default_model

    model = default_model()
    assert model.desc_min == DESC_MIN
    means = np.stack([g.mean for g in model.desc_])          # (14, R): every landmark as learnt
    assert model._floor_gain(means) == 0.0
    odd = means.copy()
    odd[4] += 10.0                                            # area ratios far from any hand's
    raw = model.desc_[4].logpdf(odd[4])
    assert raw < DESC_MIN
    assert np.isclose(model._floor_gain(odd), model.desc_weight * (DESC_MIN - raw))
    assert _unfloored(model)._floor_gain(odd) == 0.0


def test_a_scape_body_is_no_longer_read_with_arms_and_legs_exchanged(shared_data):
    """SCAPE mesh007: without the floor the top-ranked option puts the hands on the toes and the head
    on the crotch (mean landmark error over 1 m); with it the top option is the body (under 6 cm).
    The options themselves are the same either way: only their order and their scores differ, and
    each option's unfloored score is the score it had without the floor."""
    from bodycorr.model_assets import default_model
    from data_schema.database import shared_database

    item = shared_database("scape")["scape_mesh007"]
    scan = item.load_scan()
    model = default_model()
    before, after = _unfloored(model).predict(scan), model.predict(scan)
    err = [np.linalg.norm(o[0].points - item.landmarks_m, axis=1).mean() for o in (before, after)]
    assert err[0] > 1.0 and err[1] < 0.06, err
    by_flip = {tuple(o.flip): o for o in before}
    for o in after:
        same = by_flip[tuple(o.flip)]
        assert np.array_equal(o.vertex_ids, same.vertex_ids) and len(o.vertex_ids) == N_LANDMARKS
        assert np.isclose(o.unfloored_score, same.score) and o.score >= o.unfloored_score
    assert np.isclose(readability(after), before[0].score)
