"""Whole-take gap evaluation: joint error and root timing of every method on the gaps of :mod:`.gaps`.

Per gap and method: the mean world-space joint position error (cm) over the generated frames, and
(:mod:`.timing`) the progress error, the arrival frame against the capture's, the backtrack and the
overshoot. The joint error is averaged over every gap; the timing numbers over the *moving* gaps,
where the root travels at least ``MOVING_M = 1`` m between the keys. Model methods run the shipped
runtime cold (only the two keys; landing and foot IK on), their starting phases from
:data:`.phase_sources.PHASE_SOURCES`; ``interp`` and ``bezier`` are the two-key baselines.

Result (JSON-ready)::

    {"takes", "methods", "moving_m", "seconds",
     "lengths": {"30": {"gaps": S, "moving": M,
                        "groups": {"all" | group: {"gaps", "moving",
                                                   "capture": {"backtrack_cm", "backtrack_max_cm", "backtracking",
                                                               "overshoot_cm"},
                                                   method: {"joint_error_cm", "progress_error", "arrival_abs",
                                                            "arrival_abs_max", "arrival_mean", "on_time",
                                                            "backtrack_cm", "backtrack_max_cm", "backtracking",
                                                            "overshoot_cm"}}},
                        "per_gap": {"labels", "groups", "distance_m", "arrival_true", method: {...}}}}}
"""
from __future__ import annotations

import time

import numpy as np

from model_runtime import quat
from model_runtime.skeleton import SKELETON

from . import methods, timing
from .gaps import GROUPS, Gaps, cut_gaps
from .phase_sources import PHASE_SOURCES

MOVING_M = 1.0
BASELINES = ("interp", "bezier")
DEFAULT_METHODS = ("model", "model_zero_phase", "model_one_scale", "oracle_phase", "interp", "bezier")
KNOWN_METHODS = tuple(PHASE_SOURCES) + BASELINES


def joint_error_cm(gaps: Gaps, rot: np.ndarray, hips: np.ndarray) -> np.ndarray:
    """Mean world-space joint position error (cm) over the generated frames: (S, n, J, 4), (S, n, 3) -> (S,)."""
    fk = lambda q, p: quat.fk(q, p, SKELETON.offsets, SKELETON.parents)[0]  # noqa: E731
    sl = gaps.transition
    err = np.linalg.norm(fk(rot, hips) - fk(gaps.local_rot[:, sl], gaps.hips_pos[:, sl]), axis=-1)
    return 100.0 * err.mean(axis=(1, 2))


def per_gap(gaps: Gaps, rot: np.ndarray, hips: np.ndarray) -> dict[str, np.ndarray]:
    """Every per-gap number of one method (arrays (S,)): joint_error_cm and the timing of :func:`timing.gap_timing`."""
    full = gaps.hips_pos.copy()
    full[:, gaps.transition] = hips
    return {"joint_error_cm": joint_error_cm(gaps, rot, hips), **timing.gap_timing(full, gaps.hips_pos)}


def _mean(v) -> float | None:
    return float(np.mean(v)) if len(v) else None


def _max(v) -> float | None:
    return float(np.max(v)) if len(v) else None


def summarise(rec: dict[str, np.ndarray], moving: np.ndarray) -> dict:
    """One method's numbers over a set of gaps (rec: arrays of those gaps; moving: their moving mask)."""
    m = {k: v[moving] for k, v in rec.items()}
    backtracking = (m["backtrack_cm"] > 100 * timing.BACKTRACK_M) & (m["backtrack_true_cm"] <= 100 * timing.BACKTRACK_M)
    return {"joint_error_cm": _mean(rec["joint_error_cm"]), "progress_error": _mean(m["progress_error"]),
            "arrival_abs": _mean(np.abs(m["arrival_delta"])), "arrival_abs_max": _max(np.abs(m["arrival_delta"])),
            "arrival_mean": _mean(m["arrival_delta"]),
            "on_time": _mean(np.abs(m["arrival_delta"]) <= timing.ON_TIME_FRAMES),
            "backtrack_cm": _mean(m["backtrack_cm"]), "backtrack_max_cm": _max(m["backtrack_cm"]),
            "backtracking": int(backtracking.sum()),
            "overshoot_cm": _mean(m["overshoot_cm"])}


def capture_summary(rec: dict[str, np.ndarray], moving: np.ndarray) -> dict:
    """The capture's own backtrack and overshoot on the moving gaps (the reference)."""
    b, o = rec["backtrack_true_cm"][moving], rec["overshoot_true_cm"][moving]
    return {"backtrack_cm": _mean(b), "backtrack_max_cm": _max(b),
            "backtracking": int((b > 100 * timing.BACKTRACK_M).sum()),
            "overshoot_cm": _mean(o)}


def run_method(name: str, gaps: Gaps, takes, model, on_frames=None) -> tuple[np.ndarray, np.ndarray]:
    """(rot (S, n, J, 4), hips (S, n, 3)) of one method on every gap."""
    if name in BASELINES:
        return methods.BASELINES[name](gaps)
    phases = PHASE_SOURCES[name](gaps, takes)
    setting = methods.ModelSetting("main", history=False, **methods.RUNTIME_VARIANTS.get(name, {}))
    return methods.run_model(model, gaps, setting, on_frames, initial_phases=phases)


def _lists(rec: dict[str, np.ndarray]) -> dict[str, list]:
    keep = ("joint_error_cm", "progress_error", "backtrack_cm", "overshoot_cm")
    return {"arrival_pred": [int(x) for x in rec["arrival_pred"]], **{k: [round(float(x), 4) for x in rec[k]]
                                                                      for k in keep}}


def evaluate(takes, groups: list[str], lengths, model, method_names=DEFAULT_METHODS, limit: int | None = None,
             progress=None) -> dict:
    """Run every method on the whole-take gaps of each length; the result dict of the module docstring.

    groups: content group per take; model: an Inbetweener (None leaves the model methods out);
    progress: a :class:`~evaluation.progress.Progress` counting generated frames of model methods.
    """
    names = [m for m in method_names if m in BASELINES or model is not None]
    unknown = sorted(set(names) - set(KNOWN_METHODS))
    if unknown:
        raise ValueError(f"unknown whole-take methods {unknown}; choose from {', '.join(KNOWN_METHODS)}")
    t0 = time.monotonic()
    out = {"takes": len(takes), "methods": names, "moving_m": MOVING_M, "lengths": {}}
    done = progress.done if progress is not None else 0
    for n in lengths:
        gaps = cut_gaps(takes, n, groups, limit)
        recs = {}
        for name in names:
            base = done
            if progress is not None:
                progress.update(done, f"whole takes: {name}, N={n}", force=True)
            on = (lambda f, _b=base: progress.update(_b + f)) if progress is not None else None
            rot, hips = run_method(name, gaps, takes, model, on)
            recs[name] = per_gap(gaps, rot, hips)
            if name not in BASELINES:
                done += len(gaps) * n
        out["lengths"][str(n)] = length_entry(gaps, recs)
    out["seconds"] = round(time.monotonic() - t0, 1)
    return out


def length_entry(gaps: Gaps, recs: dict[str, dict]) -> dict:
    """The JSON entry of one length: counts, summaries per content group (and 'all'), per-gap lists."""
    any_rec = next(iter(recs.values()), None)
    dist = any_rec["distance_m"] if any_rec is not None else np.zeros(len(gaps))
    moving = dist >= MOVING_M
    grp = np.array(gaps.groups, dtype=object)
    entry = {"gaps": len(gaps), "moving": int(moving.sum()), "groups": {}}
    present = [g for g in GROUPS if g in set(gaps.groups)] + sorted(set(gaps.groups) - set(GROUPS))
    for g in ["all"] + present:
        sel = np.ones(len(gaps), bool) if g == "all" else grp == g
        if not sel.any():
            continue
        e = {"gaps": int(sel.sum()), "moving": int((moving & sel).sum())}
        if any_rec is not None:
            e["capture"] = capture_summary({k: v[sel] for k, v in any_rec.items()}, moving[sel])
        for name, rec in recs.items():
            e[name] = summarise({k: v[sel] for k, v in rec.items()}, moving[sel])
        entry["groups"][g] = e
    entry["per_gap"] = {"labels": list(gaps.labels), "groups": list(gaps.groups),
                        "distance_m": [round(float(x), 4) for x in dist],
                        "arrival_true": [int(x) for x in any_rec["arrival_true"]] if any_rec is not None else [],
                        **{name: _lists(rec) for name, rec in recs.items()}}
    return entry


def planned_frames(takes, lengths, limit: int | None, n_model_methods: int) -> int:
    """Progress units of a run: generated frames of every model method."""
    from .gaps import gap_starts
    per = sum(min(sum(len(gap_starts(t.n_frames, n)) for t in takes), limit or 10 ** 9) * n for n in lengths)
    return per * max(n_model_methods, 1)
