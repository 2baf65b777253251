"""Quaternion-free batched math for the runtime hot path.

Yaw-only character frames are stored as their horizontal unit forward vector
``f (..., 3)`` (local +Z; y = 0), the same rotation as ``quat.yaw_from_forward(f)``.
Joint world rotations are matrices ``(..., 3, 3)`` whose columns are the joint's
local X, Y, Z axes (as ``quat.to_matrix``). Everything broadcasts over leading axes.
"""
from __future__ import annotations

import numpy as np

from . import quat
from .skeleton import SKELETON

EPS = 1e-8
PARENTS = np.array(SKELETON.parents)
CHILD_JOINTS = np.arange(1, SKELETON.n_joints)


def _ancestors() -> np.ndarray:
    """(J, J-1) 0/1: column k-1 is 1 for joint j when joint k (k >= 1) is j or one of its ancestors."""
    a = np.zeros((SKELETON.n_joints, SKELETON.n_joints - 1))
    for j in range(1, SKELETON.n_joints):
        k = j
        while k > 0:
            a[j, k - 1] = 1.0
            k = SKELETON.parents[k]
    return a


ANCESTORS = _ancestors()


# ---------------------------------------------------------------- yaw frames
def yaw_to_local(f: np.ndarray, v: np.ndarray) -> np.ndarray:
    """World vectors v (..., 3) into the yaw frame with forward f (..., 3) (rotation only)."""
    fx, fz = f[..., 0:1], f[..., 2:3]
    vx, vy, vz = v[..., 0:1], v[..., 1:2], v[..., 2:3]
    return np.concatenate([fz * vx - fx * vz, vy, fx * vx + fz * vz], axis=-1)


def horizontal_unit(v: np.ndarray, fallback=(0.0, 0.0, 1.0)) -> np.ndarray:
    """Horizontal part of v (..., 3), normalised; ``fallback`` (broadcast against v) where it vanishes."""
    h = v * _XZ
    n = np.sqrt(dot(h, h))[..., None]
    if _all_above(n, 1e-9):
        return h / n
    return np.where(n > 1e-9, h / np.maximum(n, 1e-12), np.asarray(fallback, dtype=np.float64))


# ---------------------------------------------------------------- directions
_XZ = np.array([1.0, 0.0, 1.0])
_ONES = np.ones(3)
_ROLL = np.array([0, 1, 2, 0, 1])


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Dot products over the last axis, (..., D) -> (...); faster than (a * b).sum(-1) for many short rows."""
    ab = a * b
    return ab @ (_ONES if ab.shape[-1] == 3 else np.ones(ab.shape[-1]))


def _all_above(x: np.ndarray, threshold: float) -> bool:
    """Every element of x is above threshold (False where one is NaN); faster than np.all(x > threshold)."""
    return x.size == 0 or bool(np.minimum.reduce(x, axis=None) > threshold)


def clamp(x: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """np.clip(x, lo, hi) for floats, with less call overhead."""
    return np.minimum(np.maximum(x, lo), hi)


def unit(v: np.ndarray) -> np.ndarray:
    """Vectors (..., D) normalised (zero stays zero)."""
    return v / np.maximum(np.sqrt(dot(v, v)), EPS)[..., None]


def slerp_dir(a: np.ndarray, b: np.ndarray, t) -> np.ndarray:
    """Spherical interpolation of unit vectors a, b (..., D) by t (broadcast over ...); unit result.

    Nearly parallel vectors fall back to normalised lerp; exactly opposite ones keep a.
    """
    t = np.asarray(t, dtype=np.float64)[..., None]
    return slerp_weighted(a, b, np.concatenate([1.0 - t, t], -1))


def slerp_weighted(a: np.ndarray, b: np.ndarray, w: np.ndarray) -> np.ndarray:
    """:func:`slerp_dir` with the weights w = (1 - t, t) (..., 2) given, broadcast over the rows of a, b.

    sin((1 - t) theta) a + sin(t theta) b, normalised (the 1 / sin(theta) of slerp cancels in it).
    """
    theta = np.arccos(clamp(dot(a, b)[..., None], -1.0, 1.0))                      # (..., 1)
    s = np.sin(theta)
    if _all_above(s, 1e-6):
        ws = np.sin(theta * w)
    else:                                           # nearly parallel or opposite rows: lerp
        ws = np.where(s > 1e-6, np.sin(theta * w), w)
    r = ws[..., 0:1] * a + ws[..., 1:2] * b
    n = np.sqrt(dot(r, r))[..., None]
    if _all_above(n, 1e-9):
        return r / n
    return np.where(n > 1e-9, r / np.maximum(n, 1e-12), a)


# ---------------------------------------------------------------- joint rotations as matrices
def _cross_rolled(a5: np.ndarray, b5: np.ndarray) -> np.ndarray:
    """a x b from a and b rolled to (x, y, z, x, y) (..., 5): component i is a_{i+1} b_{i+2} - a_{i+2} b_{i+1}."""
    return a5[..., 1:4] * b5[..., 2:5] - a5[..., 2:5] * b5[..., 1:4]


def look_matrix(forward: np.ndarray, up: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Rotation matrices (..., 3, 3): local +Z -> forward, local +Y -> up (orthonormalised); written into out
    when given.

    The matrix of ``quat.from_xform_axes(forward, up)``, including its degenerate-case choice.
    """
    z = unit(forward)
    z5 = z[..., _ROLL]
    M = np.empty(z.shape + (3,)) if out is None else out
    x = _cross_rolled(up[..., _ROLL], z5)
    xn = np.sqrt(dot(x, x))[..., None]
    bad = xn < 1e-6
    if bad.any():
        alt = quat.cross(np.where(np.abs(z[..., :1]) < 0.9, [1.0, 0, 0], [0, 1.0, 0]), z)
        x = np.where(bad, alt, x)
        xn = np.sqrt(dot(x, x))[..., None]
    x = np.divide(x, np.maximum(xn, EPS), out=M[..., 0])
    M[..., 2] = z
    M[..., 1] = _cross_rolled(z5, x[..., _ROLL])
    return M


def fk_positions(world_R: np.ndarray, hips_pos: np.ndarray, offsets: np.ndarray = SKELETON.offsets) -> np.ndarray:
    """Joint world positions (..., J, 3) from world rotations (..., J, 3, 3) and the Hips position (..., 3).

    p_j = p_parent + R_parent @ offset_j, summed along the chain in one product (== quat.fk).
    """
    d = np.einsum("...jik,jk->...ji", world_R[..., PARENTS[1:], :, :], offsets[1:])
    return hips_pos[..., None, :] + np.einsum("jk,...kc->...jc", ANCESTORS, d)


def local_from_world(world_R: np.ndarray) -> np.ndarray:
    """Parent-local rotation matrices (..., J, 3, 3) from world ones: L_j = R_parent^T R_j."""
    out = np.empty_like(world_R)
    out[..., 0, :, :] = world_R[..., 0, :, :]
    out[..., 1:, :, :] = np.swapaxes(world_R[..., PARENTS[1:], :, :], -1, -2) @ world_R[..., 1:, :, :]
    return out


def axis_angle_matrix(axis, angle):
    """Rodrigues rotation matrices (..., 3, 3) for unit axes (..., 3) and angles (...)."""
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    c, s = np.cos(angle), np.sin(angle)
    C = 1.0 - c
    return np.stack([
        np.stack([c + x * x * C, x * y * C - z * s, x * z * C + y * s], -1),
        np.stack([y * x * C + z * s, c + y * y * C, y * z * C - x * s], -1),
        np.stack([z * x * C - y * s, z * y * C + x * s, c + z * z * C], -1),
    ], -2)
