"""fitting: the template's skeleton posture, then its shape, fitted to a scan from 14 landmarks.

Public API::

    from fitting import initial_skeleton, fit_posture, fit_shape, shape_distance, rig
    posture = fit_posture(template, scan, landmarks)            # PostureFit: E_lnd, then E_nn
    both = fit_posture_shape(template, space, scan, landmarks, posture=posture)  # + shape space
    shape = fit_shape(both.vertices, template.faces, scan)      # ShapeFit: dense, surface targets
    fit_quality(shape.vertices, template.faces, scan.vertices, scan.faces, both.vertices)
    shape_distance(shape.vertices, scan.vertices)                # the paper's vertex-NN, meters

Energy terms (one function each): :mod:`fitting.energies`. Closest surface points:
:class:`SurfaceQuery`. Fit measures that snapping cannot game: :mod:`fitting.quality`.

Skinning maths (pure numpy): :mod:`fitting.skeleton`. Automatic rigging of any human mesh:
:func:`rig`, :func:`template_from_mesh`. Correspondence maps: :func:`correspondence`.
This package never imports ``lmnet``.
"""
from .correspondence import correspondence, closest_points_on_mesh
from .posture import (InitialSkeleton, PostureFit, PostureLimits, fit_posture, head_angle, initial_skeleton,
                      joint_regressor, skin_template)
from .posture_shape import PostureShapeFit, fit_posture_shape
from .quality import fit_quality, surface_distances
from .remesh import remesh_template
from .surface import SurfaceQuery
from .rig import cavity_vertices, data_free_vertices, reading_points, rig, template_from_mesh
from .shape import ShapeFit, fit_shape, shape_distance
from .skeleton import forward_kinematics, identity_params, skin, skin_energy_gradient, skin_jacobian

__all__ = [
    "InitialSkeleton", "PostureFit", "PostureLimits", "ShapeFit", "closest_points_on_mesh", "correspondence",
    "fit_posture", "fit_shape", "forward_kinematics", "head_angle", "identity_params", "initial_skeleton",
    "cavity_vertices", "data_free_vertices", "joint_regressor", "reading_points", "rig", "shape_distance",
    "skin", "skin_energy_gradient", "skin_jacobian", "skin_template",
    "remesh_template", "template_from_mesh", "PostureShapeFit", "fit_posture_shape", "fit_quality",
    "surface_distances", "SurfaceQuery",
]
