"""Rotation matrices -> the values of a bone's rotation channels, continuous with the keys around them.

Quaternion keys keep the hemisphere of the key before the gap (no sign flip
against a neighbour; Blender interpolates quaternion components one by one).
Euler keys are made compatible frame to frame (mathutils picks the branch
nearest the previous frame, as Blender's own tools do), starting at the key
before the gap; where the key after the gap sits whole turns away, the turns
are spread evenly over the gap instead of jumping at its end.
"""
from __future__ import annotations

import math

import numpy as np
from mathutils import Euler, Matrix

from . import rig_math
from .runtime_bridge import InputError, quat


def refuse_axis_angle(bone_names, modes) -> None:
    """Raise InputError for mapped bones in axis-angle mode (channels the add-on does not write)."""
    bad = [n for n, m in zip(bone_names, modes, strict=False) if m == "AXIS_ANGLE"]
    if bad:
        raise InputError(
            "Axis-angle rotation is not supported: set the rotation mode of "
            + ", ".join(bad)
            + " to Quaternion or an Euler order (Bone properties > Transform > Mode), then in-between again."
        )


def quaternion_values(rot: np.ndarray, before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """rot (N, 3, 3) -> (N, 4) w-first, continuous with the key values before (4,) and after (4,) the gap."""
    q = quat.unroll(np.concatenate([before[None], quat.from_matrix(rot)]), axis=0)[1:]
    if np.dot(q[-1], after) < 0:
        # The gap's rotation path arrives in the other hemisphere than the key after it:
        # flip once, between the two generated frames that differ least.
        if len(q) >= 2:
            step = quat.angle_between(q[:-1], q[1:])
            k = int(np.argmin(step)) + 1
        else:
            k = 0 if quat.angle_between(before, q[0]) < quat.angle_between(q[0], after) else 1
        q[k:] = -q[k:]
    return q


def euler_values(rot: np.ndarray, order: str, before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """rot (N, 3, 3) -> (N, 3) radians in Euler ``order``, compatible with the keys before/after (3,)."""
    values = np.empty((len(rot), 3))
    prev = Euler(before.tolist(), order)
    for i, m in enumerate(rot):
        prev = Matrix(m.tolist()).to_euler(order, prev)
        values[i] = prev
    landing = np.array(Matrix(rig_math.euler_to_matrix(after, order).tolist()).to_euler(order, prev))
    turns = np.round((after - landing) / (2 * math.pi))
    if np.any(turns != 0) and np.allclose(after - landing, turns * 2 * math.pi, atol=1e-3):
        ramp = np.arange(1, len(rot) + 1)[:, None] / (len(rot) + 1)
        values += ramp * turns * 2 * math.pi
    return values


def rotation_values(rot: np.ndarray, mode: str, before: np.ndarray, after: np.ndarray) -> np.ndarray:
    """Dispatch on the bone's rotation mode ('QUATERNION' or an Euler order)."""
    if mode == "QUATERNION":
        return quaternion_values(rot, before, after)
    return euler_values(rot, mode, before, after)
