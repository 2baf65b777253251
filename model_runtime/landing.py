"""Landing: make the generated motion meet both keys without a pop (docs/features.md §Landing).

The generated frames x_1..x_K (times t_n, strictly inside (0, T)) sit between the start
key x_0 (t = 0) and the target key x_T (t = T). The *end residual* is the target key
minus the motion continued one step (linear / slerp extrapolation of the last two
frames to T); the *start residual* is the start key minus the motion continued one
step backwards to 0. Each is removed by a correction whose weight is 1 at its key and
eases to 0 over ``window`` seconds (quadratic ease, linear over the last frame
interval so the extrapolation condition holds exactly); rotations are corrected by
left-multiplying parent-space deltas. Iterated a few times, the residuals vanish
(positions exactly, rotations to ``tol``). The keys themselves are not part of the output.
"""
from __future__ import annotations

import numpy as np

from . import quat


def _pow(q, s):
    """Unit quaternions (..., 4) raised to the power s (...), shortest arc."""
    axis, ang = quat.to_axis_angle(q)
    return quat.from_axis_angle(axis, ang * s)


def continue_rot(q_prev, q_last, s):
    """Continue the rotation from q_prev to q_last by s steps: (q_last q_prev^-1)^s q_last. (..., 4)."""
    return quat.mul(_pow(quat.mul(q_last, quat.conj(q_prev)), s), q_last)


def ease_weights(x, x0, x1, x_key):
    """Weight (...) rising from 0 at x0 (zero slope) quadratically to x1, then linearly to 1 at x_key."""
    x = np.asarray(x, np.float64)
    a = 1.0 / ((x1 - x0) ** 2 + 2.0 * (x1 - x0) * (x_key - x1))
    quad = a * np.clip(x - x0, 0.0, None) ** 2
    lin = a * (x1 - x0) ** 2 + 2.0 * a * (x1 - x0) * (x - x1)
    return np.where(x <= x0, 0.0, np.where(x <= x1, quad, np.minimum(lin, 1.0)))


def residuals(rot, pos, times, q0, p0, q1, p1, duration):
    """(end_dq (J,4), end_dp (3,), start_dq, start_dp): key minus the motion continued to the key."""
    seq_q = np.concatenate([q0[None], rot, q1[None]])
    seq_p = np.concatenate([p0[None], pos, p1[None]])
    seq_t = np.concatenate([[0.0], times, [duration]])
    s_end = (seq_t[-1] - seq_t[-2]) / (seq_t[-2] - seq_t[-3])
    s_start = (seq_t[1] - seq_t[0]) / (seq_t[2] - seq_t[1])
    c_end = continue_rot(seq_q[-3], seq_q[-2], s_end)
    c_start = continue_rot(seq_q[2], seq_q[1], s_start)
    d_end = quat.hemisphere(quat.normalize(quat.mul(q1, quat.conj(c_end))))
    d_start = quat.hemisphere(quat.normalize(quat.mul(q0, quat.conj(c_start))))
    p_end = seq_p[-2] + (seq_p[-2] - seq_p[-3]) * s_end
    p_start = seq_p[1] + (seq_p[1] - seq_p[2]) * s_start
    return d_end, p1 - p_end, d_start, p0 - p_start


def correction_weights(times, duration, window_frames):
    """(end_w (K,), start_w (K,)) for frames at ``times`` (K,) inside (0, duration)."""
    K = len(times)
    if K < 4:
        raise ValueError("correction_weights needs at least 4 frames")
    n = int(np.clip(window_frames, 2, K // 2))
    end = ease_weights(times, times[K - 1 - n], times[K - 2], duration)
    start = ease_weights(-times, -times[n], -times[1], 0.0)
    return end, start


def _land_short(rot, pos, times, q0, p0, q1, p1, duration):
    """K < 4 frames: no room for easing. The motion's own extrapolations to the keys (constant for one frame)
    are corrected by a correction that goes linearly from the start residual to the target residual."""
    K = len(times)
    if K == 1:
        c_start_q, c_end_q, c_start_p, c_end_p = rot[0], rot[0], pos[0], pos[0]
    else:
        s_end = (duration - times[-1]) / (times[-1] - times[-2])
        s_start = times[0] / (times[1] - times[0])
        c_end_q, c_start_q = continue_rot(rot[-2], rot[-1], s_end), continue_rot(rot[1], rot[0], s_start)
        c_end_p = pos[-1] + (pos[-1] - pos[-2]) * s_end
        c_start_p = pos[0] + (pos[0] - pos[1]) * s_start
    d_end = quat.hemisphere(quat.normalize(quat.mul(q1, quat.conj(c_end_q))))
    d_start = quat.hemisphere(quat.normalize(quat.mul(q0, quat.conj(c_start_q))))
    u = (times / duration)[:, None]
    ident = quat.identity(q0.shape[:-1])[None]
    ce = quat.slerp(ident, d_end[None], u)
    cs = quat.slerp(ident, d_start[None], 1.0 - u)
    rot = quat.normalize(quat.mul(ce, quat.mul(cs, rot)))
    return rot, pos + u * (p1 - c_end_p) + (1.0 - u) * (p0 - c_start_p)


def land(rot, pos, times, q0, p0, q1, p1, duration, window_s=0.4, fps=30.0, iterations=16, tol=1e-10):
    """Corrected copies of rot (K, J, 4) and pos (K, 3); q0/q1 (J, 4), p0/p1 (3,) the keys.

    K >= 4: both residuals removed (iterated to ``tol``); K < 4: :func:`_land_short`.
    """
    rot = quat.unroll(np.concatenate([q0[None], rot]), axis=0)[1:]
    pos = np.array(pos, dtype=np.float64, copy=True)
    q1 = np.where(np.sum(q1 * rot[-1], axis=-1, keepdims=True) < 0, -q1, q1)
    if len(times) < 4:
        return _land_short(rot, pos, times, q0, p0, q1, p1, duration)
    w_end, w_start = correction_weights(times, duration, int(round(window_s * fps)))
    ident = quat.identity(q0.shape[:-1])
    for _ in range(iterations):
        d_end, r_end, d_start, r_start = residuals(rot, pos, times, q0, p0, q1, p1, duration)
        if max(np.max(np.abs(d_end[..., 1:])), np.max(np.abs(d_start[..., 1:])), np.max(np.abs(r_end)),
               np.max(np.abs(r_start))) < tol:
            break
        ce = quat.slerp(ident[None], d_end[None], w_end[:, None])
        cs = quat.slerp(ident[None], d_start[None], w_start[:, None])
        rot = quat.normalize(quat.mul(ce, quat.mul(cs, rot)))
        pos = pos + w_end[:, None] * r_end + w_start[:, None] * r_start
    return rot, pos
