"""A pose bone's channels as matrices, in numpy (no bpy): Blender's rotation modes and matrix_basis.

``matrix_basis`` = T(location) @ R(rotation) @ S(scale), column vectors (Blender's
convention). Forward kinematics from these is ``model_runtime.retarget.pose_from_basis``.
"""
from __future__ import annotations

import numpy as np

from .runtime_bridge import quat
_AXES = {"X": 0, "Y": 1, "Z": 2}


def axis_rotation(axis: str, angle: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) about X, Y or Z by ``angle`` (...) radians."""
    c, s = np.cos(angle), np.sin(angle)
    m = np.zeros(np.shape(angle) + (3, 3))
    i = _AXES[axis]
    j, k = (i + 1) % 3, (i + 2) % 3
    m[..., i, i] = 1.0
    m[..., j, j] = c
    m[..., k, k] = c
    m[..., k, j] = s
    m[..., j, k] = -s
    return m


def euler_to_matrix(euler: np.ndarray, order: str) -> np.ndarray:
    """Blender Euler (..., 3) radians (values by axis X, Y, Z) in rotation mode ``order`` -> (..., 3, 3).

    Blender's mode "ABC" rotates about A first, then B, then C: R = R_C @ R_B @ R_A.
    """
    m = None
    for axis in order:
        r = axis_rotation(axis, euler[..., _AXES[axis]])
        m = r if m is None else r @ m
    return m


def axis_angle_to_matrix(axis_angle: np.ndarray) -> np.ndarray:
    """(..., 4) Blender axis-angle (angle, x, y, z) -> (..., 3, 3)."""
    axis = axis_angle[..., 1:]
    norm = np.linalg.norm(axis, axis=-1, keepdims=True)
    axis = np.where(norm > 1e-12, axis / np.maximum(norm, 1e-12), [0.0, 1.0, 0.0])
    return quat.to_matrix(quat.from_axis_angle(axis, axis_angle[..., 0]))


def rotation_matrix(values: np.ndarray, mode: str) -> np.ndarray:
    """Rotation channel values (..., 3|4) in Blender ``rotation_mode`` -> (..., 3, 3)."""
    if mode == "QUATERNION":
        return quat.to_matrix(quat.normalize(values))  # Blender normalises on evaluation
    if mode == "AXIS_ANGLE":
        return axis_angle_to_matrix(values)
    return euler_to_matrix(values, mode)


def compose_basis(location: np.ndarray, rotation: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """location (..., 3), rotation (..., 3, 3), scale (..., 3) -> basis (..., 4, 4) = T @ R @ S."""
    basis = np.zeros(rotation.shape[:-2] + (4, 4))
    basis[..., :3, :3] = rotation * scale[..., None, :]
    basis[..., :3, 3] = location
    basis[..., 3, 3] = 1.0
    return basis
