"""Per-step blending rules of the runtime loop: lambda, contacts, smoothing.

Rules: docs/features.md §Bi-directional blend lambda, §Contacts, §Pose decoding and smoothing.

All functions are elementwise / batched numpy; shapes in the docstrings.
"""
from __future__ import annotations

import numpy as np

from .kinematics import clamp


def bidirectional_lambda(elapsed, total, schedule: str = "quadratic", enabled: bool = True) -> np.ndarray:
    """Goal-space weight lambda(x), x = clamp(elapsed / total, 0, 1) (docs/features.md §Bi-directional blend lambda).

    "quadratic": x^2 (the reference code); "smoothstep": 2x^2 for x < 1/2, else 1 - 2(1-x)^2.
    enabled=False: 0 everywhere (no bi-directional control). Shapes broadcast.
    """
    x = np.clip(np.asarray(elapsed, np.float64) / np.asarray(total, np.float64), 0.0, 1.0)
    if not enabled:
        return np.zeros_like(x)
    if schedule == "quadratic":
        return x * x
    if schedule == "smoothstep":
        return np.where(x < 0.5, 2.0 * x * x, 1.0 - 2.0 * (1.0 - x) ** 2)
    raise ValueError(f"unknown lambda schedule {schedule!r} (use 'quadratic' or 'smoothstep')")


def skewed_smoothstep(x, power: float = 3.0, threshold: float = 0.5) -> np.ndarray:
    """Smooth step through (threshold, threshold): t (x/t)^p below t, 1 - (1-t)((1-x)/(1-t))^p above; x is
    clamped to [0, 1].

    With t = 1/2: 1/2 (2x)^p and 1 - 1/2 (2 - 2x)^p (docs/features.md §Contacts).
    """
    x = clamp(np.asarray(x, np.float64), 0.0, 1.0)
    below = x < threshold
    y = np.where(below, x / threshold, (1.0 - x) / (1.0 - threshold)) ** power       # in [0, 1]
    return np.where(below, threshold * y, 1.0 - (1.0 - threshold) * y)


def smooth_contacts(raw, power: float = 3.0, threshold: float = 0.5) -> np.ndarray:
    """Predicted contacts (..., 5): clamp to [0, 1], then the skewed smooth step (docs/features.md §Contacts)."""
    return skewed_smoothstep(raw, power, threshold)


def lerp(a, b, t):
    """a + (b - a) t, t broadcasting over the trailing axis of a/b: pass t[..., None] for per-row weights."""
    return a + (b - a) * t


def smooth_position(prev_pos, vel, predicted, weight: float = 0.5, dt: float = 1.0 / 30.0):
    """Velocity-integration smoothing: lerp(prev + v dt, predicted, weight). (..., 3).

    docs/features.md §Pose decoding and smoothing.
    """
    return lerp(prev_pos + vel * dt, predicted, weight)
