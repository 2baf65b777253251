"""Batched quaternion and rotation math, w-first ``(..., 4)``.

All functions broadcast over leading dimensions. Rotations act on column
vectors: ``rotate(q, v) == to_matrix(q) @ v``. Matrices are ``(..., 3, 3)``
whose columns are the rotated local X, Y, Z axes.
"""
from __future__ import annotations

import numpy as np

EPS = 1e-8


def identity(shape=()) -> np.ndarray:
    q = np.zeros(tuple(shape) + (4,))
    q[..., 0] = 1.0
    return q


def normalize(q: np.ndarray) -> np.ndarray:
    return q / np.maximum(np.linalg.norm(q, axis=-1, keepdims=True), EPS)


def conj(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


inv = conj  # unit quaternions


def mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a*b (apply b first, then a)."""
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        axis=-1,
    )


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross product over the last axis (faster than np.cross for large batches)."""
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``v (..., 3)`` by unit quaternions ``q (..., 4)``."""
    w = q[..., :1]
    u = q[..., 1:]
    t = 2.0 * cross(u, v)
    return v + w * t + cross(u, t)


def inv_rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    return rotate(conj(q), v)


def from_axis_angle(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """axis (..., 3) unit, angle (...) radians -> (..., 4)."""
    angle = np.asarray(angle)[..., None]
    return np.concatenate([np.cos(angle / 2), np.sin(angle / 2) * axis], axis=-1)


def to_axis_angle(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    q = normalize(hemisphere(q))
    s = np.linalg.norm(q[..., 1:], axis=-1)
    angle = 2.0 * np.arctan2(s, q[..., 0])
    axis = q[..., 1:] / np.maximum(s, EPS)[..., None]
    return axis, angle


def angle(q: np.ndarray) -> np.ndarray:
    """Rotation angle in [0, pi] of unit quaternions (...,4) -> (...)."""
    w = np.clip(np.abs(q[..., 0]), 0.0, 1.0)
    return 2.0 * np.arccos(w)


def angle_between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle in [0, pi] of the rotation taking a to b."""
    d = np.abs(np.sum(a * b, axis=-1))
    return 2.0 * np.arccos(np.clip(d, 0.0, 1.0))


def hemisphere(q: np.ndarray) -> np.ndarray:
    """Sign-flip so that w >= 0."""
    return np.where(q[..., :1] < 0, -q, q)


def align(q: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """q (..., 4) sign-flipped where needed to lie in the same hemisphere as ref (..., 4) (dot >= 0)."""
    return np.where(np.sum(q * ref, axis=-1, keepdims=True) < 0, -q, q)


def unroll(q: np.ndarray, axis: int = 0) -> np.ndarray:
    """Remove sign flips along a time axis so neighbours have positive dot products."""
    q = np.moveaxis(np.array(q, dtype=np.float64, copy=True), axis, 0)
    for t in range(1, len(q)):
        flip = np.sum(q[t] * q[t - 1], axis=-1) < 0
        q[t][flip] = -q[t][flip]
    return np.moveaxis(q, 0, axis)


def slerp(a: np.ndarray, b: np.ndarray, t) -> np.ndarray:
    """Shortest-path spherical interpolation; t broadcasts against (...)."""
    t = np.asarray(t, dtype=np.float64)[..., None]
    d = np.sum(a * b, axis=-1, keepdims=True)
    b = np.where(d < 0, -b, b)
    d = np.abs(d)
    lin = d > 0.9995
    theta = np.arccos(np.clip(d, -1.0, 1.0))
    s = np.sin(theta)
    s_safe = np.where(lin, 1.0, s)
    wa = np.where(lin, 1.0 - t, np.sin((1.0 - t) * theta) / s_safe)
    wb = np.where(lin, t, np.sin(t * theta) / s_safe)
    return normalize(wa * a + wb * b)


def to_matrix(q: np.ndarray) -> np.ndarray:
    w, x, y, z = np.moveaxis(q, -1, 0)
    m = np.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        axis=-1,
    )
    return m.reshape(q.shape[:-1] + (3, 3))


def from_matrix(m: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) -> unit quaternions (..., 4), w >= 0."""
    m = np.asarray(m, dtype=np.float64)
    tr = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    cands = np.stack(
        [
            np.stack([1 + tr, m[..., 2, 1] - m[..., 1, 2],
                      m[..., 0, 2] - m[..., 2, 0], m[..., 1, 0] - m[..., 0, 1]], -1),
            np.stack([m[..., 2, 1] - m[..., 1, 2], 1 + m[..., 0, 0] - m[..., 1, 1] - m[..., 2, 2],
                      m[..., 0, 1] + m[..., 1, 0], m[..., 0, 2] + m[..., 2, 0]], -1),
            np.stack([m[..., 0, 2] - m[..., 2, 0], m[..., 0, 1] + m[..., 1, 0],
                      1 - m[..., 0, 0] + m[..., 1, 1] - m[..., 2, 2], m[..., 1, 2] + m[..., 2, 1]], -1),
            np.stack([m[..., 1, 0] - m[..., 0, 1], m[..., 0, 2] + m[..., 2, 0],
                      m[..., 1, 2] + m[..., 2, 1], 1 - m[..., 0, 0] - m[..., 1, 1] + m[..., 2, 2]], -1),
        ],
        axis=-2,
    )
    diag = np.stack([tr, m[..., 0, 0], m[..., 1, 1], m[..., 2, 2]], -1)
    best = np.argmax(diag, axis=-1)
    q = np.take_along_axis(cands, best[..., None, None], axis=-2)[..., 0, :]
    return hemisphere(normalize(q))


def from_xform_axes(forward: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Look rotation: local +Z -> forward, local +Y -> up (orthonormalised, up corrected).

    forward, up: (..., 3) not necessarily unit or orthogonal -> (..., 4).
    """
    z = forward / np.maximum(np.linalg.norm(forward, axis=-1, keepdims=True), EPS)
    x = np.cross(up, z)
    xn = np.linalg.norm(x, axis=-1, keepdims=True)
    # degenerate (up parallel to forward): pick any perpendicular
    alt = np.cross(np.where(np.abs(z[..., :1]) < 0.9, [1.0, 0, 0], [0, 1.0, 0]), z)
    x = np.where(xn < 1e-6, alt, x)
    x = x / np.maximum(np.linalg.norm(x, axis=-1, keepdims=True), EPS)
    y = np.cross(z, x)
    return from_matrix(np.stack([x, y, z], axis=-1))


def from_euler(angles_deg: np.ndarray, order: str) -> np.ndarray:
    """Intrinsic Euler rotation as written in BVH channel order.

    angles_deg (..., 3) in the order of ``order`` (e.g. "ZXY") -> (..., 4);
    the rotation is R = R_order[0] @ R_order[1] @ R_order[2].
    """
    axes = {"X": np.array([1.0, 0, 0]), "Y": np.array([0, 1.0, 0]), "Z": np.array([0, 0, 1.0])}
    rad = np.radians(angles_deg)
    q = identity(rad.shape[:-1])
    for i, ax in enumerate(order.upper()):
        q = mul(q, from_axis_angle(axes[ax], rad[..., i]))
    return q


def to_euler(q: np.ndarray, order: str) -> np.ndarray:
    """Inverse of :func:`from_euler` for the six Tait-Bryan orders -> degrees (..., 3)."""
    m = to_matrix(q)
    order = order.upper()
    i, j, k = ("XYZ".index(c) for c in order)
    # R = Ri(a) Rj(b) Rk(c); sign of the permutation
    sign = 1.0 if (i, j, k) in ((0, 1, 2), (1, 2, 0), (2, 0, 1)) else -1.0
    b = np.arcsin(np.clip(sign * m[..., i, k], -1.0, 1.0))
    a = np.arctan2(-sign * m[..., j, k], m[..., k, k])
    c = np.arctan2(-sign * m[..., i, j], m[..., i, i])
    return np.degrees(np.stack([a, b, c], axis=-1))


def yaw_from_forward(forward: np.ndarray) -> np.ndarray:
    """Yaw-only rotation about +Y taking local +Z to the horizontal part of forward (..., 3)."""
    f = forward * np.array([1.0, 0.0, 1.0])
    f = f / np.maximum(np.linalg.norm(f, axis=-1, keepdims=True), EPS)
    ang = np.arctan2(f[..., 0], f[..., 2])
    return from_axis_angle(np.array([0.0, 1.0, 0.0]), ang)


def fk(local_rot: np.ndarray, root_pos: np.ndarray, offsets: np.ndarray, parents) -> tuple[np.ndarray, np.ndarray]:
    """Forward kinematics.

    local_rot (..., J, 4) parent-local rotations; root_pos (..., 3) world position of joint 0;
    offsets (J, 3) parent-local rest offsets; parents: J ints (-1 for the root).
    Returns world_pos (..., J, 3) and world_rot (..., J, 4).
    """
    gr = [local_rot[..., 0, :]]
    gp = [root_pos]
    for j in range(1, len(parents)):
        p = parents[j]
        gp.append(gp[p] + rotate(gr[p], np.broadcast_to(offsets[j], gp[p].shape)))
        gr.append(mul(gr[p], local_rot[..., j, :]))
    return np.stack(gp, axis=-2), np.stack(gr, axis=-2)


def ik_local(world_rot: np.ndarray, parents) -> np.ndarray:
    """World rotations (..., J, 4) -> parent-local rotations (..., J, 4)."""
    local = np.array(world_rot, copy=True)
    for j in range(1, len(parents)):
        local[..., j, :] = mul(conj(world_rot[..., parents[j], :]), world_rot[..., j, :])
    return local
