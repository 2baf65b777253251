"""Non-learned in-betweening baselines, returning GapResult-style arrays.

Every baseline takes the two key poses (canonical: ``(J, 4)`` parent-local w-first
rotations of :data:`~model_runtime.skeleton.SKELETON` and a ``(3,)`` Hips world position, metres, Y up)
and ``n_frames = N``, the number of frames strictly inside the gap (a gap of ``G`` frames
from key to key has ``N = G - 1``). Frame ``i = 1..N`` sits at the normalised time
``t_i = i / (N + 1)``. Results: ``local_rot (N, J, 4)`` unit quaternions, ``hips_pos (N, 3)``.
"""
from __future__ import annotations

import numpy as np

from model_runtime import quat
from model_runtime.skeleton import SKELETON

BLENDER_HANDLE_CONT_ACCEL = 1.0 / 3.0
"""Handle length (fraction of the key interval) of Blender's two-key auto-clamped Bezier with the
default F-curve smoothing "Continuous Acceleration" (Blender 4.5 and 5.0): the ease is smoothstep."""
BLENDER_HANDLE_NO_SMOOTHING = 1.0 / 2.5614
"""Handle length with F-curve auto smoothing "None" (Blender's auto-handle factor 2.5614)."""


def gap_times(n_frames: int) -> np.ndarray:
    """(N,) normalised times t_i = i / (N + 1) of the in-between frames i = 1..N."""
    if int(n_frames) != n_frames or n_frames < 0:
        raise ValueError(f"n_frames must be a whole number >= 0 (frames inside the gap), got {n_frames!r}")
    n = int(n_frames)
    return np.arange(1, n + 1, dtype=np.float64) / (n + 1)


def _check_keys(start_local_rot, start_hips, target_local_rot, target_hips):
    out = []
    for name, arr, shape in (("start_local_rot", start_local_rot, (SKELETON.n_joints, 4)),
                             ("start_hips", start_hips, (3,)),
                             ("target_local_rot", target_local_rot, (SKELETON.n_joints, 4)),
                             ("target_hips", target_hips, (3,))):
        a = np.asarray(arr, dtype=np.float64)
        if a.shape != shape:
            raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"{name} contains NaN or infinite values; fix the key pose")
        out.append(a)
    for name, q in (("start_local_rot", out[0]), ("target_local_rot", out[2])):
        if np.any(np.linalg.norm(q, axis=-1) < 1e-6):
            raise ValueError(f"{name} has a zero quaternion; every joint needs a rotation")
    out[0], out[2] = quat.normalize(out[0]), quat.normalize(out[2])
    return out


def interpolate_linear_slerp(start_local_rot, start_hips, target_local_rot, target_hips, n_frames: int):
    """LaFAN1's interpolation baseline: lerp of the Hips position, shortest-path slerp per joint.

    (J, 4), (3,), (J, 4), (3,), N -> local_rot (N, J, 4), hips_pos (N, 3).
    """
    q0, p0, q1, p1 = _check_keys(start_local_rot, start_hips, target_local_rot, target_hips)
    t = gap_times(n_frames)
    rot = quat.slerp(q0[None], q1[None], t[:, None])
    hips = p0 + (p1 - p0) * t[:, None]
    return rot.reshape(len(t), SKELETON.n_joints, 4), hips


def _bezier_x(u: np.ndarray, h: float) -> np.ndarray:
    # x control points 0, h, 1 - h, 1
    return 3 * h * u * (1 - u) ** 2 + 3 * (1 - h) * u ** 2 * (1 - u) + u ** 3


def bezier_ease(t, handle: float = BLENDER_HANDLE_CONT_ACCEL) -> np.ndarray:
    """Blender's two-key Bezier ease s(t) in [0, 1] for normalised times t (any shape).

    Both keys get flat (auto-clamped end) handles of ``handle`` x interval length, so a
    channel runs y0 + (y1 - y0) * s(t) with s = B_y(u), B_x(u) = t, on the cubic Bezier with
    x controls (0, handle, 1 - handle, 1) and y controls (0, 0, 1, 1). handle = 1/3 gives
    s = 3t^2 - 2t^3 exactly. Needs 0 < handle <= 0.5 (where B_x is monotone).
    """
    if not 0.0 < handle <= 0.5:
        raise ValueError(f"handle must lie in (0, 0.5], got {handle}")
    t = np.clip(np.asarray(t, dtype=np.float64), 0.0, 1.0)
    lo, hi = np.zeros_like(t), np.ones_like(t)
    for _ in range(60):  # bisection on the monotone B_x
        mid = 0.5 * (lo + hi)
        below = _bezier_x(mid, handle) < t
        lo, hi = np.where(below, mid, lo), np.where(below, hi, mid)
    u = 0.5 * (lo + hi)
    return 3 * u ** 2 - 2 * u ** 3


def bezier_ease_channels(start: np.ndarray, target: np.ndarray, n_frames: int,
                         handle: float = BLENDER_HANDLE_CONT_ACCEL) -> np.ndarray:
    """Per-channel two-key Bezier values at the in-between frames, like Blender's F-curves.

    start, target (...) arrays of channel values (any shape) -> (N, ...); no normalisation.
    """
    start, target = np.asarray(start, dtype=np.float64), np.asarray(target, dtype=np.float64)
    s = bezier_ease(gap_times(n_frames), handle).reshape((-1,) + (1,) * start.ndim)
    return start + (target - start) * s


def interpolate_bezier_ease(start_local_rot, start_hips, target_local_rot, target_hips, n_frames: int,
                            handle: float = BLENDER_HANDLE_CONT_ACCEL, match_hemisphere: bool = True):
    """What Blender shows between two keys with default settings (Bezier, auto-clamped handles).

    (J, 4), (3,), (J, 4), (3,), N -> local_rot (N, J, 4), hips_pos (N, 3).
    Every quaternion component and every Hips coordinate is eased on its own, as Blender's
    F-curves do (no slerp), then each quaternion is normalised, as Blender does when it
    applies the pose. Because the ease s(t) is the same for every channel, this equals
    Blender's result in any space that is a fixed linear map of ours (bone rest space,
    Z-up world). match_hemisphere: flip each target quaternion to the start's hemisphere
    first (what a continuous F-curve holds); False uses the signs as given, like Blender
    with keys stored in opposite hemispheres.
    """
    q0, p0, q1, p1 = _check_keys(start_local_rot, start_hips, target_local_rot, target_hips)
    if match_hemisphere:
        q1 = np.where(np.sum(q0 * q1, axis=-1, keepdims=True) < 0, -q1, q1)
    rot = bezier_ease_channels(q0, q1, n_frames, handle)
    if np.any(np.linalg.norm(rot, axis=-1) < 1e-6):
        raise ValueError("opposite-sign keys pass through a zero quaternion; use match_hemisphere=True")
    return quat.normalize(rot), bezier_ease_channels(p0, p1, n_frames, handle)
