"""Synthetic population: MakeHuman-shaped bodies in a library of postures, degraded like scans.

``bodycorr synth`` (:func:`synthesize`) writes a landmark database (``data_schema.database``
format) of bodies built from MakeHuman's CC0 macro targets (:mod:`.shape`), posed with
``fitting``'s skinning in named postures (:mod:`.postures`, :mod:`.posing`), remeshed, noised,
holed and littered with debris like real scans (:mod:`.degrade`), with ground truth: the 14
landmarks on each degraded surface and the dense map of every vertex to the template.

>>> from bodycorr.synth import synthesize
>>> synthesize(12, "/tmp/db", seed=1)                     # doctest: +SKIP
"""
from .population import VARIATIONS, ItemSpec, make_demo_scan, make_item, plan, synthesize
from .postures import POSTURES, Posture, posture_names
from .shape import ShapeModel, ShapeParams, default_shape_model

__all__ = ["POSTURES", "Posture", "ShapeModel", "ShapeParams", "VARIATIONS", "ItemSpec", "default_shape_model",
           "make_demo_scan", "make_item", "plan", "posture_names", "synthesize"]
