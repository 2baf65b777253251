"""Timing of a gap's root motion: how far along the way it is on each frame, when it arrives, whether it walks back.

The root is the Hips projected on the floor (x, z; Y is up). Progress is the root's displacement
from the start key projected on the start -> target line, in metres: 0 at the start key and the
distance D at the target key. Arrays hold a gap from its start key to its target key, both
included: hips_pos (..., T, 3) metres, T = N + 2 for N generated frames.
"""
from __future__ import annotations

import numpy as np

from model_runtime import timing as runtime_timing

ARRIVAL_SHARE = 0.95      # arrived: the first frame at 95 % of the distance
ON_TIME_FRAMES = 5        # an arrival within 5 frames of the capture's counts as on time
BACKTRACK_M = 0.05        # walking back further than 5 cm counts as backtracking


def progress(hips_pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(progress (..., T) m along the start -> target line, distance D (...) m between the keys' roots)."""
    h = np.asarray(hips_pos, np.float64)
    return runtime_timing.progress(h, h[..., 0, :], h[..., -1, :])


def progress_error(pred: np.ndarray, true: np.ndarray, distance: np.ndarray) -> np.ndarray:
    """max over frames of |pred - true| / D: (..., T), (..., T), (...) -> (...) (a share of the distance)."""
    return np.max(np.abs(pred - true), axis=-1) / np.maximum(distance, 1e-9)


def arrival_frame(prog: np.ndarray, distance: np.ndarray, share: float = ARRIVAL_SHARE) -> np.ndarray:
    """First frame (index into T) with progress >= share * D, (..., T), (...) -> (...) int; T if never."""
    reached = prog >= share * distance[..., None]
    first = np.argmax(reached, axis=-1)
    return np.where(reached.any(axis=-1), first, prog.shape[-1])


backtrack = runtime_timing.backtrack
"""How far (m) the root comes back toward the start after having been further, (..., T) -> (...)."""


def overshoot(prog: np.ndarray, distance: np.ndarray) -> np.ndarray:
    """How far (m) the root goes past the target along the line: max(progress - D, 0), (..., T) -> (...)."""
    return np.maximum(np.max(prog, axis=-1) - distance, 0.0)


def gap_timing(pred_hips: np.ndarray, true_hips: np.ndarray) -> dict[str, np.ndarray]:
    """Per-gap timing of a method against the capture, hips (S, T, 3) each (keys included) -> arrays (S,):

    distance_m, progress_error (share of D), arrival_pred / arrival_true (frame after the start key),
    arrival_delta (pred - true, frames), backtrack_cm / backtrack_true_cm, overshoot_cm / overshoot_true_cm.
    """
    p, dist = progress(pred_hips)
    t, dist_true = progress(true_hips)
    a_p, a_t = arrival_frame(p, dist_true), arrival_frame(t, dist_true)
    return {"distance_m": dist_true, "progress_error": progress_error(p, t, dist_true),
            "arrival_pred": a_p, "arrival_true": a_t, "arrival_delta": a_p - a_t,
            "backtrack_cm": 100 * backtrack(p), "backtrack_true_cm": 100 * backtrack(t),
            "overshoot_cm": 100 * overshoot(p, dist_true), "overshoot_true_cm": 100 * overshoot(t, dist_true)}
