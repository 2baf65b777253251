"""How many onnxruntime threads: network step times at 1 and 2 threads, quiet and beside a busy core.

    python tools/bench_threads.py [--model PATH ...] [--steps 400] [--json PATH]

For each model and thread count: median and 99th-percentile time of one network step at batch 1 and 16
(random z-scored inputs: the time does not depend on the values), first on a quiet machine, then
while another process keeps one core busy (what Blender's UI or a second program does to a fill), and the
CPU time the process burns in the second after the last run (idle worker threads must not spin).
"""
from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import pathlib
import time

import numpy as np

from model_runtime.features import INPUT
from model_runtime.session import ModelSession

REPO = pathlib.Path(__file__).resolve().parents[1]

def _busy(stop):
    while not stop.is_set():
        sum(range(10_000))


def _inputs(n: int) -> np.ndarray:
    """(n, INPUT.size) float32 network inputs: random around zero (the z-scored range the network sees)."""
    rng = np.random.default_rng(0)
    return rng.normal(size=(n, INPUT.size)).astype(np.float32)


def _times(session: ModelSession, X: np.ndarray, batch: int, steps: int) -> np.ndarray:
    for i in range(10):
        session.run(X[i * batch:(i + 1) * batch])
    out = np.empty(steps)
    for i in range(steps):
        x = X[(i * batch) % (len(X) - batch):][:batch]
        t = time.perf_counter()
        session.run(x)
        out[i] = time.perf_counter() - t
    return out * 1e3


def measure(path, threads: int, steps: int, X: np.ndarray) -> dict:
    s = ModelSession(path, threads=threads)
    res = {}
    for load in ("quiet", "busy_core"):
        stop = mp.Event()
        proc = mp.Process(target=_busy, args=(stop,)) if load == "busy_core" else None
        if proc:
            proc.start()
            time.sleep(0.3)
        try:
            for batch in (1, 16):
                t = _times(s, X, batch, steps)
                res[f"{load}_batch{batch}_median_ms"] = float(np.median(t))
                res[f"{load}_batch{batch}_p99_ms"] = float(np.percentile(t, 99))
        finally:
            if proc:
                stop.set()
                proc.join()
    c0 = time.process_time()
    time.sleep(1.0)
    res["idle_cpu_s_per_s"] = time.process_time() - c0
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", type=pathlib.Path, action="append", default=None)
    ap.add_argument("--steps", type=int, default=400)
    ap.add_argument("--json", type=pathlib.Path, default=None)
    a = ap.parse_args(argv)
    models = a.model or [None]
    X = _inputs(16 * (a.steps + 20))
    out = {"machine": f"{os.cpu_count()} logical CPUs", "steps": a.steps, "results": []}
    for path in models:
        name = pathlib.Path(path).name if path else "shipped"
        for threads in (1, 2):
            r = measure(path, threads, a.steps, X)
            out["results"].append({"model": name, "threads": threads, **r})
            print(f"{name} threads {threads}: " + ", ".join(f"{k} {v:.3f}" for k, v in r.items()), flush=True)
    if a.json:
        a.json.write_text(json.dumps(out, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
