"""Resample a motion given at arbitrary increasing times to new times (slerp rotations, lerp the rest)."""
from __future__ import annotations

import numpy as np

from . import quat


def resample(times_src, rot, pos, extra, times_dst):
    """times_src (M,) increasing; rot (M, J, 4); pos (M, 3); extra (M, C) (lerped) -> the same at times_dst (N,).

    Rotations are sign-unrolled along time first; times outside the source range are clamped to its ends.
    """
    ts = np.asarray(times_src, np.float64)
    td = np.clip(np.asarray(times_dst, np.float64), ts[0], ts[-1])
    rot = quat.unroll(np.asarray(rot, np.float64), axis=0)
    i = np.clip(np.searchsorted(ts, td, side="right") - 1, 0, len(ts) - 2)
    span = ts[i + 1] - ts[i]
    w = np.where(span > 0, (td - ts[i]) / np.where(span > 0, span, 1.0), 0.0)
    exact_hi = w >= 1.0 - 1e-12
    exact_lo = w <= 1e-12
    r = quat.slerp(rot[i], rot[i + 1], w[:, None])
    r = np.where(exact_lo[:, None, None], rot[i], np.where(exact_hi[:, None, None], rot[i + 1], r))
    p = pos[i] + (pos[i + 1] - pos[i]) * w[:, None]
    e = extra[i] + (extra[i + 1] - extra[i]) * w[:, None]
    return r, p, e
