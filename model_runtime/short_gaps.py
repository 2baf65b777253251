"""Short gaps lean on the keys' interpolation (docs/features.md §Short gaps).

Over a handful of frames there is no room for motion of the network's own: on the validation split at
5 generated frames its joint rotations were further from the capture than the keys' plain interpolation
(L2Q 0.206 vs 0.168 with history), while a mix of the two beat both. So gaps of at most
``FillOptions.short_gap_frames[0]`` generated (30 Hz) frames take ``FillOptions.short_gap_interp`` of the
interpolation, fading to none at ``short_gap_frames[1]`` frames. The mix is made on the raw network motion,
before the landing, so the keys are still met as exactly as without it.

    interpolation_share(steps, share, frames) -> float
    toward_interpolation(rot (K, J, 4), hips (K, 3), times (K,), keys, duration, share) -> (rot, hips)
"""
from __future__ import annotations

import numpy as np

from . import quat


def interpolation_share(steps: int, share: float, frames: tuple) -> float:
    """Share (0..share) of the interpolation for a gap of ``steps`` generated 30 Hz frames: ``share`` up to
    ``frames[0]``, a smooth step down to 0 at ``frames[1]``."""
    full, none = frames
    if steps >= none:
        return 0.0
    x = min(max((none - steps) / max(none - full, 1e-9), 0.0), 1.0)
    return float(share * x * x * (3.0 - 2.0 * x))


def toward_interpolation(rot, hips, times, keys, duration: float, share: float):
    """rot (K, J, 4) and hips (K, 3) at ``times`` (K,) s moved ``share`` of the way to the keys'
    interpolation (slerp of every joint, lerp of the Hips); keys = (q0 (J, 4), p0 (3,), q1, p1)."""
    if share <= 0.0 or len(rot) == 0:
        return rot, hips
    q0, p0, q1, p1 = keys
    u = np.asarray(times, np.float64) / duration                      # (K,)
    target_rot = quat.slerp(np.broadcast_to(q0, rot.shape), np.broadcast_to(q1, rot.shape), u[:, None])
    target_rot = np.where(np.sum(target_rot * rot, -1, keepdims=True) < 0, -target_rot, target_rot)
    target_hips = p0 + (p1 - p0) * u[:, None]
    return quat.normalize(rot + share * (target_rot - rot)), hips + share * (target_hips - hips)
