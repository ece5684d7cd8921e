"""Exact MAP inference on a pairwise Markov network with discrete candidates.

The network has one variable per landmark (its value: which of K_i candidates), unary log-potentials
``unary[i]`` (K_i,) and pairwise log-potentials ``pairwise[(i, j)]`` (K_i, K_j), i < j.

Two exact solvers over the same elimination order (min-fill), which defines the junction tree:

* :func:`map_pgmpy`: the reference, a ``pgmpy.models.DiscreteMarkovNetwork`` triangulated with the
  min-fill order, its junction tree max-calibrated with pgmpy's belief-update messages (on a
  collect/distribute schedule: ``max_calibrate()`` itself stops early, see the function), then a
  consistent decode by backtracking over the junction tree (root clique argmax; every other clique
  maximised with its separator variables fixed). pgmpy's own ``map_query`` builds the full joint and
  cannot be used at K >= 5.
* :func:`map_max_sum`: the fast path, max-sum variable elimination in numpy (log space) with
  back-pointers. This is the same computation as max-product junction-tree passing with the
  same cliques; written by hand because pgmpy works in product space with pandas-heavy bookkeeping
  (0.1-1 s per query) and prediction solves 8-16 of them per scan. It is tested equal to
  :func:`map_pgmpy` and to :func:`map_brute_force`.
"""
from __future__ import annotations

from itertools import product

import networkx as nx
import numpy as np


def min_fill_order(n: int, edges) -> list[int]:
    """A min-fill elimination order (ties: fewest neighbours, then lowest index)."""
    adj = {i: set() for i in range(n)}
    for i, j in edges:
        adj[i].add(j)
        adj[j].add(i)
    order = []
    remaining = set(range(n))
    while remaining:
        def cost(v):
            nb = list(adj[v])
            fill = sum(1 for a in range(len(nb)) for b in range(a + 1, len(nb)) if nb[b] not in adj[nb[a]])
            return (fill, len(nb), v)
        v = min(remaining, key=cost)
        nb = list(adj[v])
        for a in nb:
            for b in nb:
                if a != b:
                    adj[a].add(b)
        for a in nb:
            adj[a].discard(v)
        del adj[v]
        remaining.discard(v)
        order.append(v)
    return order


def elimination_width(n: int, edges, order=None) -> int:
    """Size of the largest clique created by eliminating in ``order`` (min-fill if None)."""
    order = order or min_fill_order(n, edges)
    adj = {i: set() for i in range(n)}
    for i, j in edges:
        adj[i].add(j)
        adj[j].add(i)
    width = 1
    for v in order:
        nb = adj.pop(v)
        width = max(width, len(nb) + 1)
        for a in nb:
            adj[a] |= nb - {a}
            adj[a].discard(v)
    return width


def energy(assignment, unary, pairwise) -> float:
    """Total log-potential of an assignment."""
    a = np.asarray(assignment)
    e = sum(float(u[a[i]]) for i, u in enumerate(unary))
    e += sum(float(t[a[i], a[j]]) for (i, j), t in pairwise.items())
    return e


def map_max_sum(unary, pairwise, order=None) -> tuple[np.ndarray, float]:
    """Exact MAP by max-sum variable elimination with back-pointers.

    Parameters
    ----------
    unary : list of (K_i,) log-potential arrays.
    pairwise : dict ``{(i, j): (K_i, K_j) array}`` with i < j.
    order : elimination order (min-fill if None).

    Returns
    -------
    (assignment (n,) int, total log-potential).
    """
    n = len(unary)
    order = list(order) if order is not None else min_fill_order(n, list(pairwise))
    factors = [((i,), np.asarray(u, float)) for i, u in enumerate(unary)]
    factors += [((i, j), np.asarray(t, float)) for (i, j), t in pairwise.items()]
    back = {}
    for v in order:
        mine = [f for f in factors if v in f[0]]
        factors = [f for f in factors if v not in f[0]]
        scope = sorted(set().union(*[set(s) for s, _ in mine]) - {v})
        full = [v] + scope
        shape = [len(unary[x]) for x in full]
        # Biggest factor first (one allocation), the others added in place with broadcasting.
        mine.sort(key=lambda f: -f[1].size)
        total = None
        for s, t in mine:
            perm = sorted(range(len(s)), key=lambda k: full.index(s[k]))
            sub = [s[k] for k in perm]
            tt = np.transpose(t, perm).reshape([shape[full.index(x)] if x in sub else 1 for x in full])
            if total is None:
                total = np.array(np.broadcast_to(tt, shape), dtype=float)
            else:
                total += tt
        arg = np.argmax(total, axis=0)
        back[v] = (tuple(scope), arg)
        factors.append((tuple(scope), np.take_along_axis(total, arg[None], axis=0)[0]))
    value = float(sum(float(t) for s, t in factors))  # all scalars now
    assign = np.zeros(n, dtype=np.int64)
    for v in reversed(order):
        scope, arg = back[v]
        assign[v] = arg[tuple(assign[x] for x in scope)] if scope else arg
    return assign, value


def map_brute_force(unary, pairwise) -> tuple[np.ndarray, float]:
    """MAP by enumerating every assignment (tests only: K^n)."""
    best, best_e = None, -np.inf
    for a in product(*[range(len(u)) for u in unary]):
        e = energy(a, unary, pairwise)
        if e > best_e:
            best, best_e = a, e
    return np.array(best, dtype=np.int64), best_e


def map_pgmpy(unary, pairwise, order=None) -> np.ndarray:
    """Exact MAP with pgmpy: min-fill triangulation, max-calibrated junction tree, consistent decode."""
    from pgmpy.factors.discrete import DiscreteFactor
    from pgmpy.inference import BeliefPropagation
    from pgmpy.models import DiscreteMarkovNetwork

    n = len(unary)
    names = [f"x{i}" for i in range(n)]
    model = DiscreteMarkovNetwork()
    model.add_nodes_from(names)
    model.add_edges_from([(names[i], names[j]) for i, j in pairwise])
    factors = []
    for i, u in enumerate(unary):
        u = np.asarray(u, float)
        factors.append(DiscreteFactor([names[i]], [len(u)], np.exp(u - u.max())))
    for (i, j), t in pairwise.items():
        t = np.asarray(t, float)
        factors.append(DiscreteFactor([names[i], names[j]], list(t.shape), np.exp(t - t.max())))
    model.add_factors(*factors)
    order = list(order) if order is not None else min_fill_order(n, list(pairwise))
    model.triangulate(order=[names[v] for v in order], inplace=True)
    bp = BeliefPropagation(model)
    tree = bp.junction_tree
    cliques = list(tree.nodes())
    root = max(cliques, key=len)
    # pgmpy 1.1.2's max_calibrate() sends only one hop of messages towards each successive root and
    # stops on a convergence test that can pass early: its beliefs are then not calibrated (clique
    # maxima differ). We run pgmpy's own belief-update step on the proper two-pass schedule
    # (collect from the leaves to the root, then distribute back), which calibrates exactly.
    bp.clique_beliefs = {c: tree.get_factors(c) for c in cliques}
    bp.sepset_beliefs = {frozenset(e): None for e in tree.edges()}
    down = list(nx.bfs_edges(tree, root))
    for parent, child in reversed(down):
        bp._update_beliefs(child, parent, operation="maximize")
    for parent, child in down:
        bp._update_beliefs(parent, child, operation="maximize")
    beliefs = bp.clique_beliefs
    assign: dict[str, int] = {}
    for clique in [root] + [c for _, c in nx.bfs_edges(tree, root)]:
        b = beliefs[clique]
        free = [v for v in b.variables if v not in assign]
        if not free:
            continue
        fixed = [(v, assign[v]) for v in b.variables if v in assign]
        r = b.reduce(fixed, inplace=False, show_warnings=False) if fixed else b
        idx = np.unravel_index(int(np.argmax(r.values)), r.values.shape)
        for v, k in zip(r.variables, idx):
            assign[v] = int(k)
    return np.array([assign[nm] for nm in names], dtype=np.int64)
