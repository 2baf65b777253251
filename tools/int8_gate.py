"""The int8 model's quality gate: compare it with the float32 model it was quantized from.

    python tools/int8_gate.py [--fp32 phasebetween_addon/models/float32/phasebetween.onnx] [--int8 PATH]
                              [--json docs/int8_gate.json] [--limit N] [--threads 1] [--ship]

The float32 model is the training export (``training.export_onnx``); the extension ships
``phasebetween_addon/models/phasebetween.onnx``. Without ``--int8`` the float32 model is first quantized by
``training.quantize`` (its default layers, calibrated on training takes) into ``build/int8/phasebetween.onnx``.

1. Metrics: L2P, L2Q and foot skate of both models (method ``model``, the shipped runtime) on the validation
   split's windows (tools/evaluate.py) at 30, 60 and 120 frames, cold start and with history. The gate holds
   when every int8 number is at most 1 % above the float32 one.
2. Parity: one network step on the inputs of real rollouts, the largest and the mean difference of the
   outputs in units of the output's standard deviation, and whether batched and one-at-a-time runs agree.
3. Rollout drift: the same 120-frame gaps (validation takes) filled by both models; mean and largest joint
   distance (cm) at frames 30, 60, 90, 119 and over the whole gap.

Prints a markdown table, writes the JSON; exit status 1 when the gate fails. With ``--ship`` (the last step of
``python -m training.pipeline``) the verdict is carried out: the int8 model, or the float32 model when the gate
fails, becomes the shipped model, with a fresh model card; the phase initializer beside the shipped model
(``training.phase_init`` exports it there) is the one both models are measured with. The exit status is then
0 either way.
"""
from __future__ import annotations

import argparse
import json
import pathlib
import shutil
import time

import numpy as np

from model_runtime import Inbetweener, quat
from model_runtime.phase_init import path_beside
from model_runtime.skeleton import SKELETON

REPO = pathlib.Path(__file__).resolve().parents[1]

MODELS = REPO / "phasebetween_addon" / "models"
SHIPPED = MODELS / "phasebetween.onnx"
FLOAT32 = MODELS / "float32" / "phasebetween.onnx"
LENGTHS = (30, 60, 120)
METRICS = ("L2P", "L2Q", "foot_skate")
TOLERANCE = 0.01          # int8 may be at most 1 % worse than float32 on every metric
DRIFT_FRAMES = (30, 60, 90, 119)


def metric_table(fp32: Inbetweener, int8: Inbetweener, limit: int | None) -> dict:
    """{mode: {length: {metric: (fp32, int8)}}} on the validation windows."""
    from tools import evaluate as ev
    from evaluation import data
    from evaluation.normalisation import load_norm_stats, validation_folder, validation_names

    takes = data.load_takes(validation_folder(), names=validation_names())
    stats = load_norm_stats(None)
    out = {}
    for mode, history in (("cold_start", False), ("history", True)):
        res = {}
        for name, model in (("fp32", fp32), ("int8", int8)):
            r = ev.evaluate(takes, list(LENGTHS), stats, {"main": model, "no_phase": None}, history, ["model"], limit)
            res[name] = r["lengths"]
        out[mode] = {str(n): {m: (float(res["fp32"][str(n)]["model"][m]), float(res["int8"][str(n)]["model"][m]))
                              for m in METRICS} for n in LENGTHS}
    return out


def _requests(n_takes: int = 24):
    """Two 120-frame gaps (near the start and in the middle) of validation takes at least 130 frames long."""
    from training.quantize import long_gaps
    names = [n.strip() for n in (REPO / "training" / "validation_split.txt").read_text().splitlines() if n.strip()]
    pick = np.random.default_rng(0).choice(len(names), n_takes, replace=False)
    return long_gaps([names[i] for i in pick])


def parity_and_drift(fp32: Inbetweener, int8: Inbetweener) -> dict:
    """Step parity on recorded rollout inputs and the rollout drift of 120-frame gaps (see module doc)."""
    from training.quantize import recorded_fill
    reqs = _requests()
    a, X = recorded_fill(fp32, reqs)
    b = int8.fill(reqs, 30.0)
    y32, y8 = fp32.session.run(X), int8.session.run(X)
    y_std = np.std(y32, axis=0) + 1e-6
    err = np.abs(y8 - y32) / y_std
    one = np.concatenate([int8.session.run(X[i:i + 1]) for i in range(0, min(len(X), 64))])
    fk = lambda r: quat.fk(r.local_rot, r.hips_pos, SKELETON.offsets, SKELETON.parents)[0]  # noqa: E731
    d = np.stack([np.linalg.norm(fk(p) - fk(q), axis=-1).mean(-1)
                  for p, q in zip(a, b, strict=False)]) * 100  # (gaps, 119)
    return {"gaps": len(reqs), "steps": int(len(X)),
            "step_error_mean_std": float(err.mean()), "step_error_max_std": float(err.max()),
            "batched_vs_single_max": float(np.abs(one - y8[:len(one)]).max()),
            "drift_cm": {str(f): {"mean": float(d[:, f - 1].mean()), "max": float(d[:, f - 1].max())}
                         for f in DRIFT_FRAMES},
            "drift_cm_gap_mean": float(d.mean()), "drift_cm_gap_max": float(d.max())}


def _commit() -> str | None:
    """The repository's short commit id (the runtime the numbers were measured with), or None."""
    import subprocess
    try:
        return subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=REPO, capture_output=True, text=True,
                              check=True).stdout.strip() or None
    except (OSError, subprocess.CalledProcessError):
        return None


def verdict(table: dict) -> tuple[bool, list[str]]:
    """(passes, markdown rows): every int8 metric at most TOLERANCE above float32."""
    rows, ok = [], True
    for mode, by_len in table.items():
        for n, ms in by_len.items():
            cells = []
            for m in METRICS:
                a, b = ms[m]
                rel = b / a - 1.0
                ok &= rel <= TOLERANCE
                cells.append(f"{a:.4f} / {b:.4f} ({100 * rel:+.1f} %)")
            rows.append(f"| {mode} | {n} | " + " | ".join(cells) + " |")
    return ok, rows


def with_initializer(fp32: pathlib.Path, int8: pathlib.Path) -> None:
    """Put the float32 model's phase initializer (``phase_init.onnx`` beside it) beside the int8 model, so the
    runtime starts the int8 model's gaps from the same phases (without it they start from zeros)."""
    src, dst = path_beside(fp32), path_beside(int8)
    if src.is_file() and src.resolve() != dst.resolve():
        shutil.copyfile(src, dst)


def same_initializer(fp32: pathlib.Path, int8: pathlib.Path) -> None:
    """Refuse to compare models whose runtimes would start from different phases (SystemExit)."""
    a, b = path_beside(fp32), path_beside(int8)
    if a.is_file() != b.is_file() or (a.is_file() and a.read_bytes() != b.read_bytes()):
        raise SystemExit(f"int8_gate: {fp32} and {int8} do not have the same phase initializer beside them "
                         f"({a.name}); copy the float32 model's next to the int8 model")


def ship(fp32: pathlib.Path, int8: pathlib.Path, passes: bool, shipped: pathlib.Path = SHIPPED) -> pathlib.Path:
    """Make the int8 model (``passes``) or the float32 one the shipped model and write its model card; returns
    the shipped path."""
    from training.model_card import write_card

    src = int8 if passes else fp32
    if src.resolve() != shipped.resolve():
        tmp = shipped.with_suffix(".tmp")
        shutil.copyfile(src, tmp)
        tmp.replace(shipped)
    write_card(shipped)
    return shipped


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--fp32", type=pathlib.Path, default=FLOAT32)
    ap.add_argument("--int8", type=pathlib.Path, default=None, help="int8 model (default: quantize --fp32)")
    ap.add_argument("--json", type=pathlib.Path, default=REPO / "docs" / "int8_gate.json")
    ap.add_argument("--limit", type=int, default=None, help="at most this many windows per length (quick look)")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--ship", action="store_true", help=f"ship the winner as {SHIPPED.relative_to(REPO)}")
    a = ap.parse_args(argv)
    t0 = time.monotonic()
    if a.ship:                       # the pipeline's phase initializer, exported beside the shipped model
        with_initializer(SHIPPED, a.fp32)
    if a.int8 is None:
        from training.quantize import DEFAULT_OUT, calibrate, quantize_model
        a.int8 = DEFAULT_OUT
        print(f"{a.int8}: {quantize_model(a.fp32, a.int8, calibration=calibrate(a.fp32))['precision']}")
        with_initializer(a.fp32, a.int8)
    fp32, int8 = (Inbetweener.load(p, threads=a.threads) for p in (a.fp32, a.int8))
    same_initializer(a.fp32, a.int8)
    for m in (fp32, int8):
        m.max_gap_s = max(m.max_gap_s, 4.0)
    par = parity_and_drift(fp32, int8)
    table = metric_table(fp32, int8, a.limit)
    ok, rows = verdict(table)
    print("| mode | frames | L2P fp32 / int8 | L2Q fp32 / int8 | foot skate fp32 / int8 |")
    print("|---|---|---|---|---|")
    print("\n".join(rows))
    print(f"\nstep error (output std units): mean {par['step_error_mean_std']:.4f}, "
          f"max {par['step_error_max_std']:.3f}; "
          f"batched vs one at a time: {par['batched_vs_single_max']:.2e}")
    print("rollout drift over 120 frames (cm, mean joint distance, mean / max over "
          f"{par['gaps']} gaps): " + ", ".join(f"frame {f} {v['mean']:.2f} / {v['max']:.2f}"
                                              for f, v in par["drift_cm"].items()))
    print(f"gate (every metric at most {100 * TOLERANCE:.0f} % above float32): {'PASS' if ok else 'FAIL'}")
    result = {"fp32": a.fp32.name, "int8": a.int8.name, "int8_precision": int8.info.get("precision"), "sizes_mb": {
        "fp32": round(a.fp32.stat().st_size / 1e6, 2), "int8": round(a.int8.stat().st_size / 1e6, 2)},
        "limit": a.limit, "tolerance": TOLERANCE, "passes": bool(ok), "metrics": table, "parity": par,
        "seconds": round(time.monotonic() - t0), "commit": _commit()}
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(result, indent=2) + "\n")
    if a.ship:
        print(f"shipped: {ship(a.fp32, a.int8, ok)} ({'int8' if ok else 'float32'})")
        return 0
    return 0 if ok else 1


if __name__ == "__main__":
    raise SystemExit(main())
