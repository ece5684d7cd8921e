"""Exact MAP: numpy max-sum equals brute force and pgmpy's junction tree."""
import numpy as np
import pytest

from lmnet.graph import load_graph
from lmnet.inference import elimination_width, energy, map_brute_force, map_max_sum, map_pgmpy, min_fill_order


def _instance(rng, edges, ks, scale=2.0):
    unary = [rng.normal(size=k) for k in ks]
    pairwise = {(i, j): rng.normal(size=(ks[i], ks[j])) * scale for i, j in edges}
    return unary, pairwise


SMALL_GRAPHS = {
    "chain": [(0, 1), (1, 2), (2, 3), (3, 4)],
    "cycle": [(0, 1), (1, 2), (2, 3), (3, 4), (0, 4)],
    "two_triangles": [(0, 1), (1, 2), (0, 2), (2, 3), (3, 4), (2, 4)],
    "k4_plus": [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3), (3, 4), (4, 5)],
}


@pytest.mark.parametrize("name", sorted(SMALL_GRAPHS))
def test_max_sum_equals_brute_force(name):
    rng = np.random.default_rng(1)
    edges = SMALL_GRAPHS[name]
    n = 1 + max(max(e) for e in edges)
    for _ in range(5):
        ks = rng.integers(2, 5, size=n)
        unary, pairwise = _instance(rng, edges, ks)
        a, v = map_max_sum(unary, pairwise)
        b, vb = map_brute_force(unary, pairwise)
        assert v == pytest.approx(vb, abs=1e-9)
        assert np.array_equal(a, b)
        assert energy(a, unary, pairwise) == pytest.approx(v, abs=1e-9)


@pytest.mark.parametrize("preset", ["paper", "tree", "dense"])
def test_max_sum_equals_pgmpy_on_presets(preset):
    rng = np.random.default_rng(7)
    g = load_graph(preset)
    for k in (4, 12):
        unary, pairwise = _instance(rng, g.edges, [k] * 14)
        a, v = map_max_sum(unary, pairwise)
        b = map_pgmpy(unary, pairwise)
        assert energy(b, unary, pairwise) == pytest.approx(v, abs=1e-8)
        assert np.array_equal(a, b)


def test_max_sum_beats_every_random_assignment_at_k80():
    # A realistic size: 14 landmarks, 80 candidates. The MAP must dominate any sampled assignment.
    rng = np.random.default_rng(3)
    g = load_graph("paper")
    unary, pairwise = _instance(rng, g.edges, [80] * 14)
    a, v = map_max_sum(unary, pairwise)
    samples = rng.integers(0, 80, size=(2000, 14))
    assert all(energy(s, unary, pairwise) <= v + 1e-9 for s in samples)
    # Coordinate-wise optimal: no single change improves it.
    for i in range(14):
        for k in range(80):
            b = a.copy()
            b[i] = k
            assert energy(b, unary, pairwise) <= v + 1e-9


def test_elimination_width_of_presets():
    widths = {p: elimination_width(14, load_graph(p).edges) for p in ("paper", "tree", "dense")}
    assert widths["tree"] == 2
    assert widths["paper"] == 3
    assert widths["dense"] <= 4
    order = min_fill_order(14, load_graph("paper").edges)
    assert sorted(order) == list(range(14))
