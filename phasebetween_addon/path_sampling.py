"""Which part of a path polyline (``rig_io.curve_world_points``, world space) each gap follows.

The runtime bends the path onto the keys' roots itself; here it is only cut per
gap, oriented from start to target, and resampled evenly by arc length.
"""
from __future__ import annotations

import numpy as np


def _arc_length(points: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=-1))])


def _resample(points: np.ndarray, n: int) -> np.ndarray:
    s = _arc_length(points)
    targets = np.linspace(0.0, s[-1], n)
    return np.stack([np.interp(targets, s, points[:, k]) for k in range(3)], -1)


def gap_paths(polyline: np.ndarray, starts: np.ndarray, ends: np.ndarray, n: int) -> list[np.ndarray]:
    """Per gap the stretch of a path polyline (P, 3) it follows, resampled to (n, 3); world space, Z up.

    starts, ends: (G, 3) Hips positions at each gap's keys. One gap follows the whole
    curve (walked from its end nearer the start); several gaps follow the stretches
    between the curve points nearest their keys (on the ground plane).
    """
    if len(starts) == 1:
        near_start = np.linalg.norm(polyline[0, :2] - starts[0, :2]) <= np.linalg.norm(polyline[-1, :2] - starts[0, :2])
        return [_resample(polyline if near_start else polyline[::-1], n)]
    out = []
    for start, end in zip(starts, ends):
        i = int(np.argmin(np.linalg.norm(polyline[:, :2] - start[:2], axis=-1)))
        j = int(np.argmin(np.linalg.norm(polyline[:, :2] - end[:2], axis=-1)))
        part = polyline[i:j + 1] if i <= j else polyline[j:i + 1][::-1]
        if len(part) < 2 or _arc_length(part)[-1] < 1e-9:
            part = np.stack([start, end])
        out.append(_resample(part, n))
    return out
