"""Keeping the animator's timing: time-scale candidates, their retiming, and the choice among them.

The network plans its motion for the time it is told. On fast or unusual
locomotion it can plan too fast (it arrives early, overshoots and walks back)
or too slow. The runtime therefore rolls each gap out for a few told durations
``scale * T`` in one batch, retimes each candidate onto the real gap (poses
included, so a planted foot stays planted: retiming only changes *when* each
pose happens), and keeps the candidate whose root arrives on time and whose
feet slide least while the network says they stand (a candidate can keep time
by walking on a treadmill: the body stalls while the legs stride and the
standing foot slides back under it, which no foot IK can hide).

Root progress: the character root (Hips on the floor) projected on the line
from the start key's root to the target key's, as a share of that distance.
"""
from __future__ import annotations

import numpy as np

from . import quat
from .resample import resample

MIN_DISTANCE_M = 0.5
"""Below this root travel between the keys the gap has no timing to keep (its timing cost is zero), and a
candidate's planted slide is measured against this distance instead of the travel."""


def progress(hips: np.ndarray, start_hips: np.ndarray, target_hips: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Hips positions (..., T, 3), keys' Hips (..., 3) -> (root progress (..., T) in metres along the line from
    the start key's root to the target key's, the distance (...) between them in metres)."""
    root = np.asarray(hips, np.float64)[..., [0, 2]]
    s = np.asarray(start_hips, np.float64)[..., [0, 2]]
    d = np.asarray(target_hips, np.float64)[..., [0, 2]] - s
    dist = np.linalg.norm(d, axis=-1)
    u = d / np.maximum(dist, 1e-9)[..., None]
    return np.einsum("...tk,...k->...t", root - s[..., None, :], u), dist


def backtrack(prog: np.ndarray) -> np.ndarray:
    """How far the root comes back toward the start after having been further: max over frames of
    (max progress so far - progress), (..., T) -> (...), in the unit of ``prog``."""
    return np.max(np.maximum.accumulate(prog, axis=-1) - prog, axis=-1)


def timing_cost(hips: np.ndarray, start_hips: np.ndarray, target_hips: np.ndarray) -> float:
    """How far the raw motion of a candidate (retimed onto the real frames 1..K, (K, 3)) is from arriving on time.

    The sum, in shares of the key distance, of: the shortfall or excess at the last frame, the overshoot
    beyond the target, and the backtrack (the root moving back toward the start after having been further).
    """
    p, D = progress(hips, start_hips, target_hips)
    if len(p) == 0 or D < MIN_DISTANCE_M:
        return 0.0
    p = p / D
    end = abs(1.0 - p[-1])
    overshoot = max(0.0, float(p.max()) - 1.0)
    return end + 2.0 * (overshoot + float(backtrack(p)))


def planted_slide(feet_xz: np.ndarray, contacts: np.ndarray) -> float:
    """How far the network moves its feet along the floor while it says they stand (metres, both legs).

    feet_xz (K, 2, 2, 2): per frame, leg (L, R) and point (ankle, ball) the horizontal position (X, Z);
    contacts (K, 2) the legs' smoothed contacts in [0, 1]. Each frame-to-frame step of a leg counts the less
    moving of its two points (a rolling foot pivots on one of them), weighted by the contact at the later
    frame. Retiming a candidate does not change it: it sums a path, not a speed.
    """
    f = np.asarray(feet_xz, np.float64)
    if len(f) < 2:
        return 0.0
    step = np.linalg.norm(np.diff(f, axis=0), axis=-1).min(axis=-1)      # (K-1, 2)
    return float(np.sum(np.clip(np.asarray(contacts, np.float64)[1:], 0.0, 1.0) * step))


def slide_cost(slide: float, start_hips: np.ndarray, target_hips: np.ndarray) -> float:
    """A planted slide (m, :func:`planted_slide`) as a share of the key distance (at least
    :data:`MIN_DISTANCE_M`), the unit of :func:`timing_cost`."""
    d = np.asarray(target_hips, np.float64)[[0, 2]] - np.asarray(start_hips, np.float64)[[0, 2]]
    return float(slide) / max(float(np.linalg.norm(d)), MIN_DISTANCE_M)


def choose(costs: np.ndarray, scales: np.ndarray, preference: float) -> int:
    """Index of the candidate with the lowest cost + preference * |log2 scale| (ties favour scale 1)."""
    total = np.asarray(costs, np.float64) + preference * np.abs(np.log2(np.asarray(scales, np.float64)))
    return int(np.argmin(total))


def retime(scale: float, rot, hips, contacts, fwd, keys, duration: float, steps: int, dt: float):
    """A candidate rolled out for ``scale * duration`` -> the same motion on the real frames 1..steps.

    rot (M, J, 4) local, hips (M, 3), contacts (M, C), fwd (M, 3): its frames 1..M at (1..M) * dt of the told
    time; keys = (q0, p0, q1, p1) frame the motion at 0 and at the told end. Returns the four arrays with
    ``steps`` rows at times (1..steps) * dt, the candidate's told time t mapped to t / scale.
    """
    q0, p0, q1, p1 = keys
    M = len(rot)
    t_src = np.concatenate([[0.0], np.arange(1, M + 1) * dt, [duration * scale]]) / scale
    keep = np.concatenate([[True], np.diff(t_src) > 1e-9])   # the last frame may sit on the told end
    c = np.concatenate([contacts[:1], contacts, contacts[-1:]])
    f = np.concatenate([fwd[:1], fwd, fwd[-1:]])
    extra = np.concatenate([c, f], axis=1)
    q, p, e = resample(t_src[keep], np.concatenate([q0[None], rot, q1[None]])[keep],
                       np.concatenate([p0[None], hips, p1[None]])[keep], extra[keep], np.arange(1, steps + 1) * dt)
    n_c = contacts.shape[1]
    f_out = e[:, n_c:]
    f_out = f_out / np.maximum(np.linalg.norm(f_out, axis=1, keepdims=True), 1e-9)
    return quat.normalize(q), p, np.clip(e[:, :n_c], 0.0, 1.0), f_out
