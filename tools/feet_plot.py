"""Feet over one walk gap: toe heights and horizontal toe speed of the capture, the model without foot IK and
the model as shipped (foot IK and floor pass), with each one's foot skate over the gap.

    python tools/feet_plot.py [--model PATH] [--length 60] [--cold-start] [--out docs/img/feet_walk.png]

The gap is the evaluation report's walk strip window (``tools/eval_report.walk_window``: the middle window of
the first validation take named *_walk_normal_*). Foot skate is ``evaluation.metrics.foot_skate`` judged
against the take's lowest toe, as the evaluation does. Prints one line per source.
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from evaluation import data, methods
from evaluation.metrics import foot_skate
from evaluation.normalisation import validation_folder, validation_names
from evaluation.plots import _pyplot
from model_runtime import quat
from model_runtime.inbetween import Inbetweener
from model_runtime.skeleton import SKELETON, TOE_JOINTS
from tools.eval_report import walk_window

REPO = Path(__file__).resolve().parents[1]
SOURCES = (("capture", None), ("model, no foot IK", False), ("model (foot IK, floor)", True))


def feet(local_rot, hips_pos):
    """(F, J, 4), (F, 3) -> world positions (F, J, 3) m."""
    return quat.fk(local_rot, hips_pos, SKELETON.offsets, SKELETON.parents)[0]


def measure(model, w, index: int, history: bool) -> dict:
    """{source: world positions (F, J, 3) of the whole window} for one window of ``w``."""
    one = data.Windows(w.n, w.local_rot[index:index + 1], w.hips_pos[index:index + 1], w.floor[index:index + 1],
                       w.take[index:index + 1], w.start[index:index + 1], w.labels[index:index + 1])
    out = {}
    for label, ik in SOURCES:
        if ik is None:
            rot, hips = one.local_rot[0], one.hips_pos[0]
        else:
            r, h = methods.run_model(model, one, methods.ModelSetting("main", history, foot_ik=ik))
            lr, hp = one.with_transition(r, h)
            rot, hips = lr[0], hp[0]
        out[label] = feet(rot, hips)
    return out


def plot(positions: dict, w, ground: float, path: Path, title: str) -> None:
    plt = _pyplot()
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    gap = slice(data.START_KEY, w.target + 1)
    frames = np.arange(w.local_rot.shape[1])
    for (label, _), colour in zip(SOURCES, ("black", "tab:orange", "tab:blue"), strict=False):
        p = positions[label][:, list(TOE_JOINTS)]
        speed = np.r_[np.nan, 100.0 * np.linalg.norm(np.diff(p[:, :, [0, 2]], axis=0), axis=-1)[:, 0]]
        for side, style in ((0, "-"), (1, "--")):
            h = 100.0 * (p[:, side, 1] - ground)
            axes[0].plot(frames[gap], h[gap], style, color=colour, label=f"{label} {'LR'[side]}")
        axes[1].plot(frames[gap], speed[gap], color=colour, label=f"{label} L")
    axes[0].set_ylabel("toe height above the take's floor (cm)")
    axes[1].set_ylabel("left toe horizontal speed (cm/frame)")
    axes[1].set_xlabel("window frame (keys at the ends)")
    axes[0].legend(fontsize=7, ncol=3)
    axes[0].set_title(title, fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--model", type=Path, help="model .onnx (default: the shipped model)")
    p.add_argument("--length", type=int, default=60, help="generated frames of the gap")
    p.add_argument("--cold-start", action="store_true", help="no history: the model sees only the two keys")
    p.add_argument("--out", type=Path, default=REPO / "docs" / "img" / "feet_walk.png")
    p.add_argument("--threads", type=int, default=1)
    a = p.parse_args(argv)
    takes = data.load_takes(validation_folder(), names=validation_names())
    w, index = walk_window(takes, a.length)
    if w is None:
        raise SystemExit("feet_plot: no validation take has a window of that length")
    model = Inbetweener.load(a.model, threads=a.threads)
    positions = measure(model, w, index, history=not a.cold_start)
    take, frame = w.labels[index].rsplit("@", 1)
    ground = float(w.floor[index])
    gap = slice(data.START_KEY, w.target + 1)
    for label, _ in SOURCES:
        print(f"{label}: foot skate {foot_skate(positions[label][gap], ground=ground):.3f} cm/frame")
    mode = "cold start" if a.cold_start else "with history"
    title = f"{take}, gap of {w.n + 1} frames from frame {int(frame) + data.START_KEY}, {mode}"
    plot(positions, w, ground, a.out, title)
    print(f"feet_plot: wrote {a.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
