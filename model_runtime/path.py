"""Root paths: arc-length resampling, and fitting a drawn curve to the keys of a gap (numpy only).

    path_length(points (P, 3)) -> float
    resample_path(points (P, 3), n) -> (n, 3)         evenly spaced by arc length, ends kept
    fit_path(points (P, 3), start_root (3,), target_root (3,), n, ground=True) -> (n, 3)
    path_tangents(points (n, 3)) -> (n, 3)             unit tangents (facing along the path)

Points are in the internal frame (Y up, metres): convert a curve's world points with
``Retargeter.points_to_canonical`` first.

The rule of :func:`fit_path` (a curve rarely starts and ends exactly at the keys' roots):

1. The curve is flattened onto the ground (y = 0) when ``ground`` is set: roots live on the ground.
2. It is walked from the end nearer the start root (a curve drawn "backwards" still works).
3. With s in [0, 1] its normalised arc length, every point gets the end correction
   ``p'(s) = p(s) + (1 - s) * (start_root - p(0)) + s * (target_root - p(1))``.
   The keyed poses are never moved, so the path must run from the start root to the target root;
   a curve drawn shorter or longer than the distance between the keys is stretched or squeezed
   along itself, a curve drawn beside the keys is shifted onto them, and its shape in between
   (bends, loops) is kept.  No rotation or scaling about a point is used, so a closed loop whose
   ends coincide (start root == target root) stays a loop.
4. The result is resampled to ``n`` points evenly spaced by arc length; the first is exactly
   ``start_root`` and the last exactly ``target_root``.
A curve of zero length carries no shape: the straight line from start to target root is used.
"""
from __future__ import annotations

import numpy as np

from .errors import InputError


def _check(points) -> np.ndarray:
    p = np.asarray(points, dtype=np.float64)
    if p.ndim != 2 or p.shape[1] != 3 or len(p) < 2:
        raise InputError(f"a path needs at least two 3D points (P, 3), got shape {p.shape}")
    if not np.isfinite(p).all():
        raise InputError("the path contains NaN or infinite coordinates")
    return p


def _cumulative(p: np.ndarray) -> np.ndarray:
    return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=-1))])


def path_length(points) -> float:
    """Polyline length of (P, 3) points."""
    return float(_cumulative(_check(points))[-1])


def resample_path(points, n: int) -> np.ndarray:
    """(P, 3) polyline -> (n, 3) points at evenly spaced arc lengths (piecewise linear), ends kept.

    A zero-length path gives n copies of its first point.
    """
    p = _check(points)
    if int(n) < 2:
        raise InputError(f"resample_path needs n >= 2, got {n}")
    s = _cumulative(p)
    if s[-1] <= 0.0:
        return np.repeat(p[:1], int(n), axis=0)
    keep = np.concatenate([[True], np.diff(s) > 0])          # drop repeated points (np.interp needs increasing s)
    s, p = s[keep], p[keep]
    t = np.linspace(0.0, s[-1], int(n))
    out = np.stack([np.interp(t, s, p[:, k]) for k in range(3)], axis=-1)
    out[0], out[-1] = p[0], p[-1]
    return out


def fit_path(points, start_root, target_root, n: int, ground: bool = True) -> np.ndarray:
    """A drawn curve (P, 3) -> (n, 3) path from ``start_root`` to ``target_root`` (rule in the module docstring)."""
    p = _check(points).copy()
    a = np.asarray(start_root, dtype=np.float64).reshape(3).copy()
    b = np.asarray(target_root, dtype=np.float64).reshape(3).copy()
    if not (np.isfinite(a).all() and np.isfinite(b).all()):
        raise InputError("start/target root positions contain NaN or infinite values")
    if ground:
        p[:, 1] = 0.0
        a[1] = 0.0
        b[1] = 0.0
    if np.linalg.norm(p[-1] - a) + np.linalg.norm(p[0] - b) < np.linalg.norm(p[0] - a) + np.linalg.norm(p[-1] - b):
        p = p[::-1]
    s = _cumulative(p)
    if s[-1] <= 1e-12:
        return resample_path(np.stack([a, b]), n) if np.linalg.norm(b - a) > 0 else np.repeat(a[None], int(n), 0)
    u = (s / s[-1])[:, None]
    corrected = p + (1.0 - u) * (a - p[0]) + u * (b - p[-1])
    if _cumulative(corrected)[-1] <= 1e-12:
        return np.repeat(a[None], int(n), 0)
    out = resample_path(corrected, n)
    out[0], out[-1] = a, b
    return out


def path_tangents(points) -> np.ndarray:
    """(n, 3) -> (n, 3) unit tangents (central differences, one-sided at the ends); zero where the path stalls."""
    p = _check(points)
    d = np.gradient(p, axis=0)
    nrm = np.linalg.norm(d, axis=-1, keepdims=True)
    return np.where(nrm > 1e-12, d / np.maximum(nrm, 1e-12), 0.0)
