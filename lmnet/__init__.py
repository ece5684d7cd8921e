"""lmnet: landmark prediction with a Markov network on canonical forms.

Public API::

    from lmnet import LandmarkModel, LandmarkOption
    model = LandmarkModel(graph="paper").fit(database)   # a data_schema LandmarkDatabase
    options = model.predict(scan)                         # 8 LandmarkOption, best first
    model.save("my.lmnet.npz"); model = LandmarkModel.load("my.lmnet.npz")

lmnet depends on data_schema only (never on fitting or bodycorr).
"""
from .canonical import FLIPS, CanonicalForm, classical_mds
from .chirality import chirality
from .features import FeatureCache, FeatureParams, ScanFeatures, compute_features
from .graph import PRESETS, LandmarkGraph, graph_from_edges, load_graph
from .inference import map_brute_force, map_max_sum, map_pgmpy
from .model import MODEL_FORMAT, MODEL_VERSION, LandmarkModel, LandmarkOption

__all__ = ["FLIPS", "CanonicalForm", "classical_mds", "chirality", "FeatureCache", "FeatureParams", "ScanFeatures",
           "compute_features", "PRESETS", "LandmarkGraph", "graph_from_edges", "load_graph", "map_brute_force",
           "map_max_sum", "map_pgmpy", "MODEL_FORMAT", "MODEL_VERSION", "LandmarkModel", "LandmarkOption"]
