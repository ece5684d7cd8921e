"""Shape fitting and the shape distance."""
import numpy as np
import pytest

from fitting import fit_shape, shape_distance


def test_shape_distance_properties(faust_scan):
    v = faust_scan.vertices
    assert shape_distance(v, v) == 0.0
    rng = np.random.default_rng(0)
    w = v[rng.permutation(len(v))[: len(v) // 2]] + rng.normal(0, 0.002, (len(v) // 2, 3))
    assert shape_distance(v, w) == pytest.approx(shape_distance(w, v), rel=1e-12)
    d5, d10 = shape_distance(v, v + (0.0, 0.0, 0.05)), shape_distance(v, v + (0.0, 0.0, 0.10))
    assert 0.01 < d5 < 0.05 and d10 > d5                           # shifts show up (partly tangential)


def test_shape_fit_reduces_shape_distance(faust_posture, faust_template, faust_scan, faust_ids):
    P = faust_posture
    d0 = shape_distance(P.vertices, faust_scan.vertices)
    S = fit_shape(P.vertices, faust_template.faces, faust_scan, landmark_ids=faust_ids,
                  landmarks=faust_scan.vertices[faust_ids], max_rounds=10, beta_min=0.5, beta=10.0, stall=0.02,
                  target="point", kappa=0.0, area_weighted=False)
    d1 = shape_distance(S.vertices, faust_scan.vertices)
    assert d1 < 0.6 * d0 and d1 < 0.006, (d0, d1)
    gt = faust_scan.vertices[:6890]
    assert np.linalg.norm(S.vertices - gt, axis=1).mean() < np.linalg.norm(P.vertices - gt, axis=1).mean()
    assert S.betas[0] == 10.0 and S.betas[-1] < S.betas[0]        # beta halved when the energy stalls
    assert S.affines.shape == (len(P.vertices), 3, 4)


def test_surface_targets_do_not_snap_or_collapse(faust_posture, faust_template, faust_scan, faust_ids):
    """The paper's nearest-vertex targets snap template vertices onto scan vertices and collapse faces;
    the default (closest surface points + E_consistency) does neither and lies as close to the surface."""
    from fitting import fit_quality

    P = faust_posture
    lm = faust_scan.vertices[faust_ids]
    kw = dict(landmark_ids=faust_ids, landmarks=lm)
    paper = fit_shape(P.vertices, faust_template.faces, faust_scan, target="point", kappa=0.0, area_weighted=False,
                      beta=10.0, beta_min=0.05, stall=0.02, max_rounds=20, cg_rtol=1e-4, **kw)
    ours = fit_shape(P.vertices, faust_template.faces, faust_scan, **kw)
    qp = fit_quality(paper.vertices, faust_template.faces, faust_scan.vertices, faust_scan.faces, P.vertices)
    qo = fit_quality(ours.vertices, faust_template.faces, faust_scan.vertices, faust_scan.faces, P.vertices)
    assert qp["snapped_vertices"] > 0.2 and qp["collapsed_faces"] > 0.02, qp     # what the issue measured
    assert qo["snapped_vertices"] < 0.05 and qo["collapsed_faces"] <= 0.005 and qo["flipped_faces"] <= 0.01, qo
    assert qo["surface_distance_fit_to_scan_m"] < 0.003 and qo["surface_distance_scan_to_fit_m"] < 0.003, qo
    # and it is closer to the truth (the scan's first 6890 vertices are the registration's)
    gt = faust_scan.vertices[:6890]
    assert np.linalg.norm(ours.vertices - gt, axis=1).mean() < np.linalg.norm(P.vertices - gt, axis=1).mean()


def test_lbfgs_variant_minimises_the_same_energy(faust_posture, faust_template, faust_scan):
    P = faust_posture
    kw = dict(max_rounds=1, alpha_scan=0.0, target="point", kappa=0.0, area_weighted=False)
    direct = fit_shape(P.vertices, faust_template.faces, faust_scan, **kw)
    lbfgs = fit_shape(P.vertices, faust_template.faces, faust_scan, method="lbfgs", lbfgs_maxeval=40, **kw)
    # The direct solve is the exact minimiser of each round: LBFGS can only approach it.
    assert direct.energies[0] <= lbfgs.energies[0] * (1 + 1e-9)
    assert lbfgs.energies[0] < 2.0 * direct.energies[0]
    d0 = shape_distance(P.vertices, faust_scan.vertices)
    assert shape_distance(lbfgs.vertices, faust_scan.vertices) < d0


def test_identity_when_template_already_on_scan(faust_scan):
    from fitting.shape import fit_shape as fs

    v, f = faust_scan.vertices, faust_scan.faces
    S = fs(v, f, faust_scan, max_rounds=1)
    assert np.max(np.abs(S.vertices - v)) < 1e-6


@pytest.mark.parametrize("area_weighted", [False, True])
def test_trimmed_data_term_leaves_the_rim_of_a_cut_alone(area_weighted, faust_posture, faust_template, faust_scan,
                                                          faust_ids):
    """The scan's right hand cut off: the paper's data term drags the template's hand onto the rim of
    the cut; the trimmed one (no pull towards an open edge) keeps it in shape, and the rest of the
    body fits the same. Weighed by area (the default) the pull drags fewer vertices there to begin
    with (measured: 11 against 38 unweighted), the trimmed fit fewer still."""
    from data_schema.landmarks import LANDMARK_INDEX
    from data_schema.scan import scan_from_arrays
    from fitting import fit_quality
    from fitting.surface import SurfaceQuery

    lm = faust_scan.vertices[faust_ids]
    hand = lm[LANDMARK_INDEX["r_hand"]]
    gone = np.linalg.norm(faust_scan.vertices - hand, axis=1) < 0.12
    cut = scan_from_arrays(faust_scan.vertices, faust_scan.faces[~np.any(gone[faust_scan.faces], axis=1)], units="m")
    gamma = np.ones(len(faust_ids))
    gamma[LANDMARK_INDEX["r_hand"]] = 0.0          # the hand's landmark is not on the scan
    truth = faust_scan.vertices[:6890]             # the registration: the template's own topology
    region = np.linalg.norm(truth - hand, axis=1) < 0.12
    rim, err, flipped = {}, {}, {}
    for trim in (False, True):
        S = fit_shape(faust_posture.vertices, faust_template.faces, cut, landmark_ids=faust_ids, landmarks=lm,
                      gamma=gamma, trim=trim, area_weighted=area_weighted)
        hit = SurfaceQuery(cut.vertices, cut.faces).closest(S.vertices, rims=True)
        rim[trim] = int(np.sum(region & hit.on_boundary & (hit.distances < 0.001)))
        e = np.linalg.norm(S.vertices - truth, axis=1)
        err[trim] = (e[region].mean(), e[~region].mean())
        flipped[trim] = fit_quality(S.vertices, faust_template.faces, cut.vertices, cut.faces,
                                    faust_posture.vertices)["flipped_faces"]
    if area_weighted:
        assert rim[False] >= 8 and rim[True] <= rim[False] // 2, rim             # measured: 11 vs 4
    else:
        assert rim[False] >= 20 and rim[True] <= max(3, rim[False] // 8), rim  # measured: 38 vs 1
    assert err[True][0] < err[False][0], err                                  # the hand nearer the truth
    assert abs(err[True][1] - err[False][1]) < 0.001, err                     # the rest unchanged
    assert flipped[True] <= 0.01 and flipped[True] < flipped[False], flipped


def test_a_dense_scan_pulls_through_a_subsample(faust_posture, faust_template, faust_scan, faust_ids):
    """Beyond ``max_pulling`` scan vertices the scan -> template term uses an even random subsample:
    the fit stays as close to the scan and to the truth as with every vertex pulling."""
    from fitting import fit_quality

    P = faust_posture
    kw = dict(landmark_ids=faust_ids, landmarks=faust_scan.vertices[faust_ids], max_rounds=4)
    every = fit_shape(P.vertices, faust_template.faces, faust_scan, max_pulling=None, **kw)
    some = fit_shape(P.vertices, faust_template.faces, faust_scan, max_pulling=len(faust_scan.vertices) // 3, **kw)
    assert np.abs(some.vertices - every.vertices).max() > 1e-6             # the subsample was used
    q = fit_quality(some.vertices, faust_template.faces, faust_scan.vertices, faust_scan.faces, P.vertices)
    assert q["surface_distance_fit_to_scan_m"] < 0.003 and q["surface_distance_scan_to_fit_m"] < 0.003, q
    gt = faust_scan.vertices[:6890]
    err_every = np.linalg.norm(every.vertices - gt, axis=1).mean()
    err_some = np.linalg.norm(some.vertices - gt, axis=1).mean()
    assert err_some < 1.05 * err_every, (err_some, err_every)
