"""Oriented normals in the landmarks' body frame; the second pass and the sub-sample refinement."""
import json

import numpy as np
import pytest
from scipy.spatial import cKDTree

from data_schema.database import shared_database
from data_schema.landmarks import LANDMARK_INDEX, MIRROR_PERMUTATION
from lmnet import LandmarkModel
from lmnet.orientation import LIMB_PARTNERS, MIRROR_SIGNS, body_frame, limb_directions, oriented_normals


def test_body_frame_on_real_bodies_and_mirror_images():
    db = shared_database("faust_dev/registrations")
    feet = []
    for item in list(db)[::9]:
        scan = item.load_scan()
        lm = item.landmarks_m
        frame = body_frame(lm)
        assert np.allclose(frame @ frame.T, np.eye(3), atol=1e-9)
        assert np.linalg.det(frame) > 0.999   # (left, up, front) is right-handed
        # left points from the right shoulder towards the left one, front out of the chest
        assert (lm[LANDMARK_INDEX["l_shoulder"]] - lm[LANDMARK_INDEX["r_shoulder"]]) @ frame[0] > 0.2
        _, vid = cKDTree(scan.vertices).query(lm)
        o = oriented_normals(scan.normals[vid], frame)
        assert o[LANDMARK_INDEX["head"], 1] > 0.5                      # top of the head faces up
        feet.append(o[[LANDMARK_INDEX["r_toe"], LANDMARK_INDEX["l_toe"]], 2].mean()
                    - o[[LANDMARK_INDEX["r_heel"], LANDMARK_INDEX["l_heel"]], 2].mean())
        # The mirror image (points and normals reflected, labels swapped) has the same features
        # with the left component negated.
        refl = np.array([-1.0, 1.0, 1.0])
        m_lm = (lm * refl)[MIRROR_PERMUTATION]
        m_n = (scan.normals[vid] * refl)[MIRROR_PERMUTATION]
        assert np.allclose(oriented_normals(m_n, body_frame(m_lm)), o[MIRROR_PERMUTATION] * MIRROR_SIGNS, atol=1e-9)
    assert np.mean(feet) > 0.3     # on average toes face the front, heels the back
    assert body_frame(np.zeros((14, 3))) is None


def test_orientation_and_refinement_improve_the_held_out_subject(trained, faust, feature_cache):
    """On the held-out FAUST subject, the second pass and the refinement do not hurt, and help overall."""
    items = [faust[i] for i in ("tr_reg_040", "tr_reg_043", "tr_reg_046", "tr_reg_049")]
    variants = {"plain": dict(orient_weight=0.0, dense_candidates=0), "orient": dict(dense_candidates=0), "full": {}}
    errors = {}
    for name, kw in variants.items():
        m = LandmarkModel(graph=trained.graph, features=trained.features, n_candidates=trained.n_candidates, **kw)
        for k in ("mean_", "loc_", "desc_", "edge_", "orient_", "orient_cond_", "ref_cloud_"):
            setattr(m, k, getattr(trained, k))
        m._prepare()
        errs, off_sample = [], 0
        for item in items:
            ft = trained.item_features(item, feature_cache)
            best = m.predict_features(ft)[0]
            errs.append(np.linalg.norm(best.points - item.landmarks_m, axis=1))
            off_sample += int(np.sum(~np.isin(best.vertex_ids, ft.sample_vertex)))
        errors[name] = np.mean(errs)
        if name == "full":
            assert off_sample > 10          # the refinement does leave the sample
        else:
            assert off_sample == 0
    assert errors["orient"] < errors["plain"] + 0.003, errors
    assert errors["full"] < errors["orient"] + 0.002, errors
    assert errors["full"] < errors["plain"], errors


def test_limb_conditioned_normals(trained, faust):
    """The shoulders' and knees' normals, conditioned on the upper arm / shank direction: narrower
    than the unconditioned ones on real bodies, mirror-consistent, and moving with the limb."""
    cond = trained.orient_cond_
    assert set(cond) == {LANDMARK_INDEX[n] for n in LIMB_PARTNERS}
    for name in ("r_shoulder", "l_shoulder"):
        l = LANDMARK_INDEX[name]
        assert np.trace(cond[l].cov) < 0.9 * np.trace(trained.orient_[l].cov)
    # mirror images: the left shoulder given the mirrored arm is the mirrored right shoulder
    r, l = LANDMARK_INDEX["r_shoulder"], LANDMARK_INDEX["l_shoulder"]
    rng = np.random.default_rng(0)
    for d in rng.normal(size=(5, 3)):
        d /= np.linalg.norm(d)
        assert np.allclose(cond[l].given(d * MIRROR_SIGNS).mean, cond[r].given(d).mean * MIRROR_SIGNS, atol=1e-9)
    # on a real body, the arm's direction from its landmarks moves the expected shoulder normal
    # towards the normal actually found there
    item = faust["tr_reg_049"]
    scan, lm = item.load_scan(), item.landmarks_m
    frame = body_frame(lm)
    _, vid = cKDTree(scan.vertices).query(lm)
    o = oriented_normals(scan.normals[vid], frame)
    d = limb_directions(lm, frame, {r: LANDMARK_INDEX["r_elbow"], l: LANDMARK_INDEX["l_elbow"]})
    for k in (r, l):
        assert np.allclose(np.linalg.norm(d[k]), 1.0)
        here = cond[k].given(d[k]).logpdf(o[k])
        assert here > trained.orient_[k].logpdf(o[k])           # better than ignoring the arm
        assert here > cond[k].given(-d[k]).logpdf(o[k]) + 2.0   # and than a wrongly pointing arm


@pytest.mark.parametrize("version", [1, 2])
def test_older_model_versions_still_load(version, trained, faust, feature_cache, tmp_path):
    """Version 1 had no oriented-normal term, version 2 no limb-conditioned one."""
    dropped = {1: ("orient_", "cond_"), 2: ("cond_",)}[version]
    path = trained.save(tmp_path / "m.npz")
    with np.load(path) as a:
        arrays = {k: a[k] for k in a.files if not k.startswith(dropped)}
    header = json.loads(bytes(arrays["header"]).decode())
    header["version"] = version
    del header["orient_limbs"]
    if version == 1:
        del header["orient_weight"]
    arrays["header"] = np.frombuffer(json.dumps(header).encode(), dtype=np.uint8)
    np.savez(tmp_path / "old.npz", **arrays)
    old = LandmarkModel.load(tmp_path / "old.npz")
    assert old.orient_cond_ is None
    assert (old.orient_ is None and old.orient_weight == 0.0) if version == 1 else old.orient_ is not None
    options = old.predict_features(trained.item_features(faust["tr_reg_043"], feature_cache))
    assert len(options) == 8
    assert np.linalg.norm(options[0].points - faust["tr_reg_043"].landmarks_m, axis=1).mean() < 0.08
