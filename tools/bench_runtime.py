"""Benchmark the runtime loop: ms per 30 Hz step at batch 1 and 16, and one and ten 120-frame gaps end to end.

    python tools/bench_runtime.py [--model PATH] [--json PATH] [--threads N] [--repeats 5] [--p99-steps 1200]

Prints and writes (with --json) ``ms_per_step_batch1``, ``ms_per_step_batch16`` (rollouts of 60 steps),
``gap120_s`` (wall time of ``Inbetweener.fill`` for one 4 s gap at 30 fps: rollout with its timing
candidates, landing, foot IK, resampling), ``gap120_one_scale_s`` (the same without timing candidates),
``gap10_s`` (ten such gaps in one fill) and ``gap10_over_gap1``, plus the model name,
``ms_per_step_network_batch1`` (onnxruntime alone, on a zero input) and the machine.

``ms_per_step_outside_network_batch1`` is the batch-1 step time minus the time spent in the network in
the same rollouts (numpy work of the loop). ``ms_per_step_p99_batch1`` / ``ms_per_step_p99_batch16``:
99th percentile of the individual step times (the interval between two calls of the loop's progress
hook; the first step, which includes the rollout's setup, is left out) over at least --p99-steps steps.
Default model: the shipped one. Keys come from a prepared validation take when the
training cache is there, else from a synthetic pose. Each other time is the best of --repeats.
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import pathlib
import platform
import time

import numpy as np

from model_runtime import GapRequest, Inbetweener, quat
from model_runtime.features import INPUT
from model_runtime.gapsetup import build_setup, validate
from model_runtime.rollout import rollout
from model_runtime.session import DEFAULT_THREADS
from model_runtime.skeleton import SKELETON

REPO = pathlib.Path(__file__).resolve().parents[1]

STEPS = 60


def _keys():
    """(local_rot (F, J, 4), hips (F, 3), source) of a real take if the prepared cache exists, else synthetic."""
    try:
        from training.prepare import default_out, load_prepared
        d = default_out()
        names = [n.strip() for n in (REPO / "training" / "validation_split.txt").read_text().splitlines()
                 if n.strip().startswith("dataset-2_walk_")]
        if (d / "DONE").exists() and names:
            t = load_prepared(d, names[:1])[0]
            return t["std_local_rot"].astype(np.float64), t["std_world_pos"][:, 0].astype(np.float64), names[0]
    except Exception:
        pass
    F = 400
    rng = np.random.default_rng(0)
    q = quat.normalize(quat.identity((F, SKELETON.n_joints)) + 0.05 * rng.normal(size=(F, SKELETON.n_joints, 4)))
    hips = np.stack([np.zeros(F), np.full(F, 0.93), np.arange(F) * 0.04], -1)
    return q, hips, "synthetic"


def _requests(q, hips, n, frames):
    out = []
    for b in range(n):
        s = (13 * b) % max(1, len(q) - frames - 1)
        out.append(GapRequest(q[s], hips[s], q[s + frames], hips[s + frames], frames / 30.0))
    return out


def _best(fn, repeats):
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


class StepClock:
    """A rollout's timing hooks: ``run`` wraps the network and sums its time, ``progress`` (the loop's
    progress hook, called after every step) records the intervals between steps."""

    def __init__(self, run):
        self._run, self.network_s, self.steps_s, self._last = run, 0.0, [], None

    def run(self, X):
        t0 = time.perf_counter()
        Y = self._run(X)
        self.network_s += time.perf_counter() - t0
        return Y

    def progress(self, done, total):
        now = time.perf_counter()
        if done > 1:
            self.steps_s.append(now - self._last)
        self._last = now

    def rollout(self, setups, options):
        """One timed rollout -> (wall s, network s)."""
        self.network_s = 0.0
        t0 = time.perf_counter()
        rollout(self.run, setups, options, progress=self.progress)
        return time.perf_counter() - t0, self.network_s


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", type=pathlib.Path, default=None)
    ap.add_argument("--json", type=pathlib.Path, default=None)
    ap.add_argument("--threads", type=int, default=DEFAULT_THREADS,
                    help=f"onnxruntime intra-op threads (default: the runtime's, {DEFAULT_THREADS})")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--p99-steps", type=int, default=1200, help="least number of steps the p99 is taken over")
    a = ap.parse_args(argv)
    ib = Inbetweener.load(a.model, threads=a.threads)
    if ib.max_gap_s < 4.0:
        print(f"note: the model's max_gap_s is {ib.max_gap_s:g} s; the 120-frame benchmark gap is allowed here")
        ib.max_gap_s = 4.0
    q, hips, source = _keys()
    res = {"model": ib.info.get("name"), "model_path": str(ib.session.path), "keys": source,
           "threads": a.threads, "machine": f"{platform.machine()} {platform.processor() or ''} "
                                            f"{os.cpu_count()} logical CPUs".strip()}
    for batch in (1, 16):
        setups = [build_setup(validate(r, i, 30.0, ib.styles, ib.max_gap_s), ib.styles)
                  for i, r in enumerate(_requests(q, hips, batch, STEPS + 1))]
        clock = StepClock(ib.session.run)
        wall, network = min(clock.rollout(setups, ib.options) for _ in range(max(1, a.repeats)))
        res[f"ms_per_step_batch{batch}"] = 1e3 * wall / STEPS
        if batch == 1:
            res["ms_per_step_outside_network_batch1"] = 1e3 * (wall - network) / STEPS
        while len(clock.steps_s) < a.p99_steps:
            clock.rollout(setups, ib.options)
        res[f"ms_per_step_p99_batch{batch}"] = 1e3 * float(np.percentile(clock.steps_s, 99))
    X = np.zeros((1, INPUT.size), np.float32)
    res["ms_per_step_network_batch1"] = 1e3 * _best(lambda: [ib.session.run(X) for _ in range(100)], a.repeats) / 100
    req = _requests(q, hips, 1, 120)
    res["gap120_s"] = _best(lambda: ib.fill(req, 30.0), a.repeats)
    one = dataclasses.replace(ib.options, time_scales=(1.0,))      # without the timing candidates
    res["gap120_one_scale_s"] = _best(lambda: ib.fill(req, 30.0, options=one), a.repeats)
    ten = _requests(q, hips, 10, 120)
    res["gap10_s"] = _best(lambda: ib.fill(ten, 30.0), a.repeats)
    res["gap10_over_gap1"] = res["gap10_s"] / res["gap120_s"]
    res["batch16_over_batch1"] = res["ms_per_step_batch16"] / res["ms_per_step_batch1"]
    for k, v in res.items():
        print(f"{k}: {v:.4f}" if isinstance(v, float) else f"{k}: {v}")
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(res, indent=2) + "\n")


if __name__ == "__main__":
    main()
