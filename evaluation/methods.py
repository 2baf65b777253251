"""What fills each window's transition: the baselines and the model's batched rollouts.

Every method maps :class:`~evaluation.data.Windows` (S windows, transition length n)
to local_rot (S, n, J, 4) and hips_pos (S, n, 3): the frames strictly inside the gap between
the start key (window frame 9) and the target key (frame 10 + n). Anything with the same
``start_key``, ``target``, ``transition``, ``n`` and arrays works too (the whole-take
:class:`~evaluation.gaps.Gaps`: start key 0, target key n + 1).
"""
from __future__ import annotations

import dataclasses
import inspect

import numpy as np

from model_runtime.skeleton import FPS
from model_runtime.types import FillOptions, GapRequest

from . import baselines
from .data import Windows

CHUNK = 1024
"""Windows per ``Inbetweener.fill`` call (one batched rollout each): on the validation split every
length fits one call, which was 25 % faster than chunks of 256 (fewer per-step Python overheads)."""


def run_baseline(fn, w: Windows) -> tuple[np.ndarray, np.ndarray]:
    """A two-key baseline of evaluation.baselines applied to every window."""
    k = w.start_key
    out = [fn(w.local_rot[s, k], w.hips_pos[s, k], w.local_rot[s, w.target],
              w.hips_pos[s, w.target], w.n) for s in range(len(w))]
    if not out:
        return w.local_rot[:, w.transition].copy(), w.hips_pos[:, w.transition].copy()
    return np.stack([r for r, _ in out]), np.stack([p for _, p in out])


def interp(w: Windows):
    """LaFAN1's interpolation: lerp of the Hips, slerp of every joint."""
    return run_baseline(baselines.interpolate_linear_slerp, w)


def bezier(w: Windows):
    """Blender's default two-key Bezier ease on every quaternion and Hips channel."""
    return run_baseline(baselines.interpolate_bezier_ease, w)


BASELINES = {"interp": interp, "bezier": bezier}


@dataclasses.dataclass(frozen=True)
class ModelSetting:
    """One model configuration: which model file (key into the loaded models), history or cold start,
    bi-directional control on (the reference) or off (lambda = 0, the ablation), and "pure" (the raw
    network rollout: no landing correction on the keys, no foot IK) or the full runtime."""

    model: str
    history: bool
    bidirectional: bool = True
    pure: bool = False
    phase_init: bool = FillOptions().phase_init      # True: starting phases from the phase initializer
    foot_ik: bool = True                             # False: no foot IK and no floor pass (GapRequest.foot_ik)
    time_scales: tuple = FillOptions().time_scales   # (1.0,): the network's own timing only

    def options(self) -> FillOptions:
        return FillOptions(bidirectional=self.bidirectional, landing=not self.pure, phase_init=self.phase_init,
                           time_scales=self.time_scales)


RUNTIME_VARIANTS = {
    "model_phase_init": {"phase_init": True},        # starting phases from the phase initializer (the shipped default)
    "model_zero_phase": {"phase_init": False},       # every starting phase zero (the shipped default before)
    "model_one_scale": {"time_scales": (1.0,)},      # no timing candidates: the network's own timing
    "model_no_ik": {"foot_ik": False},               # no foot IK, no floor pass
}
"""Model methods that differ from the shipped runtime in one FillOptions setting (name -> ModelSetting fields)."""


def requests_for(w: Windows, history: bool, foot_ik: bool = True, initial_phases=None) -> list[GapRequest]:
    """One GapRequest per window: keys at frames 9 and 10 + n, duration (n + 1) / 30 s;
    with history, frames 0..8 are the history (the last row 1/30 s before the start key).
    initial_phases: (S, 61, C, 3) starting phases per window (GapRequest.initial_phases), or None."""
    reqs, k = [], w.start_key
    for s in range(len(w)):
        extra = {}
        if history:
            extra = {"history_local_rot": w.local_rot[s, :k], "history_hips_pos": w.hips_pos[s, :k]}
        if initial_phases is not None:
            extra["initial_phases"] = initial_phases[s]
        reqs.append(GapRequest(start_local_rot=w.local_rot[s, k], start_hips_pos=w.hips_pos[s, k],
                               target_local_rot=w.local_rot[s, w.target], target_hips_pos=w.hips_pos[s, w.target],
                               duration_s=(w.n + 1) / FPS, foot_ik=foot_ik, **extra))
    return reqs


def _fill(inbetweener, reqs, options: FillOptions, progress):
    """Inbetweener.fill with the loop options, whichever way this runtime takes them."""
    params = inspect.signature(inbetweener.fill).parameters
    if "options" in params:
        return inbetweener.fill(reqs, FPS, progress=progress, options=options)
    if options != FillOptions():
        if not hasattr(inbetweener, "options"):
            raise RuntimeError("this runtime's Inbetweener takes no FillOptions; the ablation cannot run")
        saved = inbetweener.options
        inbetweener.options = options
        try:
            return inbetweener.fill(reqs, FPS, progress=progress)
        finally:
            inbetweener.options = saved
    return inbetweener.fill(reqs, FPS, progress=progress)


def run_model(inbetweener, w: Windows, setting: ModelSetting, on_frames=None, chunk: int = CHUNK,
              initial_phases=None):
    """The model's in-betweens of every window, ``chunk`` windows per fill call.

    on_frames(frames_done): called as the rollouts advance (frames = windows x steps done);
    initial_phases: (S, 61, C, 3) starting phases per window, or None (all zero, the runtime's default).
    """
    options = setting.options()
    reqs = requests_for(w, setting.history, foot_ik=setting.foot_ik and not setting.pure, initial_phases=initial_phases)
    rot, hips, done = [], [], 0
    for c0 in range(0, len(reqs), chunk):
        part = reqs[c0:c0 + chunk]

        n_part = len(part)

        def progress(steps_done, steps_total, _base=done, _n=n_part):
            if on_frames is not None and steps_total:
                on_frames(_base + int(_n * w.n * steps_done / steps_total))

        results = _fill(inbetweener, part, options, progress)
        for r in results:
            if r.local_rot.shape[0] != w.n:
                raise RuntimeError(f"the runtime returned {r.local_rot.shape[0]} frames for a gap of "
                                   f"{w.n + 1} frames; expected {w.n} (frames strictly inside the gap)")
            rot.append(r.local_rot)
            hips.append(r.hips_pos)
        done += len(part) * w.n
        if on_frames is not None:
            on_frames(done)
    if not rot:
        return w.local_rot[:, w.transition].copy(), w.hips_pos[:, w.transition].copy()
    return np.stack(rot).astype(np.float64), np.stack(hips).astype(np.float64)
