"""Graph structures of the landmark Markov network, as data.

A graph is a list of undirected edges between landmark names. Presets:

* ``paper``: the idea of the paper's Figure 3: each limb is a chain (shoulder-elbow-hand,
  crotch-knee-heel-toe with heel-toe closed into a triangle), the head tied to both shoulders, the
  crotch tied to both shoulders and both knees, and the shoulders to each other.
* ``tree``: a spanning tree (crotch at the root): the cheapest exact inference.
* ``dense``: ``paper`` plus left/right links between the limbs (elbows, hands, knees, heels) and
  head-crotch; still of small treewidth so exact MAP stays affordable.

A user graph is a JSON file: ``{"edges": [["head", "r_shoulder"], ...]}`` or a bare list of pairs.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import networkx as nx

from data_schema.errors import CorruptFileError, InputError, MissingFileError
from data_schema.landmarks import LANDMARK_INDEX, LANDMARK_NAMES

_PAPER = [
    ("head", "r_shoulder"), ("head", "l_shoulder"), ("r_shoulder", "l_shoulder"),
    ("r_shoulder", "r_elbow"), ("r_elbow", "r_hand"),
    ("l_shoulder", "l_elbow"), ("l_elbow", "l_hand"),
    ("crotch", "r_shoulder"), ("crotch", "l_shoulder"),
    ("crotch", "r_knee"), ("crotch", "l_knee"),
    ("r_knee", "r_heel"), ("r_knee", "r_toe"), ("r_heel", "r_toe"),
    ("l_knee", "l_heel"), ("l_knee", "l_toe"), ("l_heel", "l_toe"),
]
_TREE = [
    ("crotch", "head"), ("head", "r_shoulder"), ("head", "l_shoulder"),
    ("r_shoulder", "r_elbow"), ("r_elbow", "r_hand"),
    ("l_shoulder", "l_elbow"), ("l_elbow", "l_hand"),
    ("crotch", "r_knee"), ("r_knee", "r_heel"), ("r_heel", "r_toe"),
    ("crotch", "l_knee"), ("l_knee", "l_heel"), ("l_heel", "l_toe"),
]
_DENSE = _PAPER + [
    ("head", "crotch"), ("r_elbow", "l_elbow"), ("r_knee", "l_knee"), ("r_heel", "l_heel"),
    ("r_hand", "r_shoulder"), ("l_hand", "l_shoulder"),
]
PRESETS: dict[str, list[tuple[str, str]]] = {"paper": _PAPER, "tree": _TREE, "dense": _DENSE}


@dataclass(frozen=True)
class LandmarkGraph:
    """Undirected edges between landmark indices (``i < j``), and a name for reports."""

    edges: tuple[tuple[int, int], ...]
    name: str = "custom"

    @property
    def edge_names(self) -> list[tuple[str, str]]:
        return [(LANDMARK_NAMES[i], LANDMARK_NAMES[j]) for i, j in self.edges]

    def to_networkx(self) -> nx.Graph:
        g = nx.Graph()
        g.add_nodes_from(range(len(LANDMARK_NAMES)))
        g.add_edges_from(self.edges)
        return g

    def to_json(self) -> dict:
        return {"name": self.name, "edges": [list(e) for e in self.edge_names]}


def graph_from_edges(edges, name: str = "custom", path: object | None = None) -> LandmarkGraph:
    """A :class:`LandmarkGraph` from pairs of landmark names (or indices); validates them."""
    out = set()
    for e in edges:
        if not isinstance(e, (list, tuple)) or len(e) != 2:
            raise InputError(f"graph edge {e!r} is not a pair of landmark names", path=path)
        ij = []
        for x in e:
            if isinstance(x, str):
                if x not in LANDMARK_INDEX:
                    raise InputError(f"unknown landmark {x!r} in graph edge {list(e)}", path=path,
                                     hint=f"use names from: {', '.join(LANDMARK_NAMES)}")
                ij.append(LANDMARK_INDEX[x])
            elif isinstance(x, int) and 0 <= x < len(LANDMARK_NAMES):
                ij.append(int(x))
            else:
                raise InputError(f"graph edge {list(e)}: {x!r} is not a landmark", path=path)
        i, j = sorted(ij)
        if i == j:
            raise InputError(f"graph edge {list(e)} joins a landmark to itself", path=path)
        out.add((i, j))
    g = LandmarkGraph(tuple(sorted(out)), name)
    if not nx.is_connected(g.to_networkx()):
        comps = [sorted(LANDMARK_NAMES[i] for i in c) for c in nx.connected_components(g.to_networkx())]
        raise InputError(f"graph is not connected: {len(comps)} parts ({'; '.join(', '.join(c) for c in comps)})",
                         path=path, hint="every landmark must be linked to the others through some edges")
    return g


def load_graph(spec: str | LandmarkGraph | None) -> LandmarkGraph:
    """A preset name (``paper``, ``tree``, ``dense``), a JSON file path, or a graph (returned as is)."""
    if spec is None:
        spec = "paper"
    if isinstance(spec, LandmarkGraph):
        return spec
    if spec in PRESETS:
        return graph_from_edges(PRESETS[spec], name=spec)
    path = Path(spec)
    if not path.is_file():
        raise MissingFileError("graph file not found", path=path,
                               hint=f"give a preset ({', '.join(PRESETS)}) or a JSON edge list")
    try:
        doc = json.loads(path.read_text())
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise CorruptFileError(f"not valid JSON ({e})", path=path) from None
    edges = doc.get("edges") if isinstance(doc, dict) else doc
    if not isinstance(edges, list):
        raise InputError("graph file has no edge list", path=path,
                         hint='write {"edges": [["head", "r_shoulder"], ...]}')
    return graph_from_edges(edges, name=(doc.get("name") if isinstance(doc, dict) else None) or path.stem, path=path)
