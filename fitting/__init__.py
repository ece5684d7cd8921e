"""fitting: the template's skeleton posture, then its shape, fitted to a scan from 14 landmarks.

Public API::

    from fitting import initial_skeleton, fit_posture, fit_shape, shape_distance, rig
    posture = fit_posture(template, scan, landmarks)            # PostureFit
    shape = fit_shape(posture.vertices, template.faces, scan)   # ShapeFit
    shape_distance(shape.vertices, scan.vertices)                # meters

Skinning maths (pure numpy): :mod:`fitting.skeleton`. Automatic rigging of any human mesh:
:func:`rig`, :func:`template_from_mesh`. Correspondence maps: :func:`correspondence`.
This package never imports ``lmnet``.
"""
from .correspondence import correspondence, closest_points_on_mesh
from .posture import (InitialSkeleton, PostureFit, PostureLimits, fit_posture, head_angle, initial_skeleton,
                      joint_regressor, skin_template)
from .remesh import remesh_template
from .rig import rig, template_from_mesh
from .shape import ShapeFit, fit_shape, shape_distance
from .skeleton import forward_kinematics, identity_params, skin, skin_energy_gradient, skin_jacobian

__all__ = [
    "InitialSkeleton", "PostureFit", "PostureLimits", "ShapeFit", "closest_points_on_mesh", "correspondence",
    "fit_posture", "fit_shape", "forward_kinematics", "head_angle", "identity_params", "initial_skeleton",
    "joint_regressor", "rig", "shape_distance", "skin", "skin_energy_gradient", "skin_jacobian", "skin_template",
    "remesh_template", "template_from_mesh",
]
