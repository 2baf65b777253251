"""Plot the training results: the PAE's phase channels and the loss curves.

    .venv/bin/python tools/plot_training.py                   # both figures -> docs/img/
    .venv/bin/python tools/plot_training.py --only phases     # or --only loss
    .venv/bin/python tools/plot_training.py --weights runs/pae/checkpoint.pt

``docs/img/pae_phases.png`` (after DeepPhase's Fig. 3): for a walk and a wave
take of the validation split, the motion itself (toe heights / right-hand
height) and, per latent channel, the phase phi (a sawtooth in cycles, grey)
and the parametrised curve A sin(2 pi phi) (colour), per frame.  The takes are
read from the prepared cache (``python -m training.prepare``) or, without it,
from their excerpts in ``tests/fixtures``.  The PAE weights default to the
committed ``training/assets/pae.npz``.

``docs/img/moe_loss.png``: per-epoch training and validation loss (normalised
MSE; validation with history and cold starts) of ``runs/moe``, the fine-tuning
run ``runs/moe_ft`` (drawn after it) and the no-phase ablation
``runs/moe_nophase`` from their ``history.json``, and the PAE's
reconstruction loss from ``runs/pae/final.json``.  Runs still in progress are
plotted as far as they got (labelled "k/N epochs" from their logs).
"""
from __future__ import annotations

import argparse
import json
import pathlib
import re
import sys

import numpy as np

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

REPO = pathlib.Path(__file__).resolve().parents[1]

RUNS = REPO / "runs"
OUT = REPO / "docs" / "img"
WEIGHTS = REPO / "training" / "assets" / "pae.npz"
# (label, validation take, its excerpt in tests/fixtures, joints whose height shows the motion)
TAKES = (
    ("walk", "dataset-2_walk_normal_008", "walk.bvh", ("Toes_L", "Toes_R")),
    ("wave (right hand)", "dataset-2_wave-right-hand_normal_005", "wave.bvh", ("Hand_R",)),
)
SECONDS = 6.0


def load_take(name: str, fixture: str) -> tuple[dict, str]:
    """Prepared arrays of a take (std_* keys) from the cache, else from its fixture excerpt -> (arrays, source)."""
    from training.prepare import default_out, load_prepared
    cache = default_out()
    if (cache / f"{name}.npz").exists():
        (t,) = load_prepared(cache, [name])
        return t, name
    from model_runtime import motion
    from training import bvh
    m = motion.from_bvh(bvh.read_bvh(REPO / "tests" / "fixtures" / fixture))
    return {"std_" + k: v for k, v in m.arrays().items()}, f"tests/fixtures/{fixture} (excerpt of {name})"


def plot_phases(weights: pathlib.Path, out: pathlib.Path) -> pathlib.Path:
    from model_runtime.skeleton import FPS, SKELETON
    from training.pae import load_weights
    from training.train_pae import curves_of, take_phases

    model, meta = load_weights(weights)
    C = model.cfg.channels
    fig, axes = plt.subplots(C + 1, len(TAKES), figsize=(6.2 * len(TAKES), 1.55 * (C + 1) + 0.8),
                             sharex="col", squeeze=False)
    colours = plt.cm.viridis(np.linspace(0.0, 0.85, C))
    for col, (label, name, fixture, joints) in enumerate(TAKES):
        take, source = load_take(name, fixture)
        ph = take_phases(model, curves_of(take, "std_", model.cfg))          # (F, C, 3) phi, f, A
        n = min(len(ph), int(SECONDS * FPS))
        t = np.arange(n) / FPS
        ax = axes[0, col]
        for j in joints:
            ax.plot(t, take["std_world_pos"][:n, SKELETON.names.index(j), 1], label=f"{j} height")
        ax.set_ylabel("m")
        ax.legend(loc="upper right", fontsize=7, ncol=len(joints))
        ax.set_title(f"{label}: {source}", fontsize=9)
        for c in range(C):
            ax = axes[c + 1, col]
            phi, f, A = ph[:n, c, 0], ph[:n, c, 1], ph[:n, c, 2]
            tw = ax.twinx()
            tw.plot(t, np.mod(phi, 1.0), color="0.75", lw=0.9)
            tw.set_ylim(-0.05, 1.05)
            tw.set_yticks([0, 1])
            tw.tick_params(labelsize=7, colors="0.5")
            ax.plot(t, A * np.sin(2 * np.pi * phi), color=colours[c], lw=1.6)
            ax.set_zorder(tw.get_zorder() + 1)
            ax.patch.set_visible(False)
            ax.set_ylabel(f"ch {c + 1}", fontsize=8)
            ax.tick_params(labelsize=7)
            ax.text(0.01, 0.92, f"f ≈ {np.median(f):.2f} Hz, A ≈ {np.median(A):.2f}", transform=ax.transAxes,
                    fontsize=7, va="top", ha="left", bbox=dict(fc="white", ec="none", alpha=0.7, pad=1))
        axes[-1, col].set_xlabel("time (s)")
    fig.suptitle("PAE phase channels: A·sin(2πφ) (colour) and φ in cycles (grey, right axis); "
                 f"validation takes, PAE run {meta.get('run_id', '?')}", fontsize=10)
    fig.tight_layout()
    path = out / "pae_phases.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def planned_epochs(run: str) -> int | None:
    """The epoch count a run was started with, from the 'N epochs x M samples' line of runs/<run>.log."""
    log = RUNS / f"{run}.log"
    if not log.exists():
        return None
    m = re.findall(r"(\d+) epochs x \d+ samples", log.read_text(errors="replace"))
    return int(m[-1]) if m else None


def plot_loss(out: pathlib.Path) -> pathlib.Path:
    from matplotlib.ticker import MaxNLocator

    fig, (ax, axp) = plt.subplots(1, 2, figsize=(12, 4.2), gridspec_kw={"width_ratios": [2, 1]})
    styles = {"train": ("-", "training (dropout on)"), "val": ("--", "validation"),
              "val_cold": (":", "validation, cold start")}
    progress, last = [], 1
    base = RUNS / "moe" / "history.json"
    base_epochs = len(json.loads(base.read_text())["train"]) if base.exists() else 0
    for run, colour, label, offset in (("moe", "tab:blue", "phase MoE", 0),
                                       ("moe_ft", "tab:purple", "fine-tuned from it (runtime phases)", base_epochs),
                                       ("moe_nophase", "tab:orange", "no-phase ablation", 0)):
        path = RUNS / run / "history.json"
        planned = planned_epochs(run)
        hist = json.loads(path.read_text()) if path.exists() else {"train": []}
        done = len(hist["train"])
        if not (done or planned):
            continue                      # no such run here (never started, or its files not kept)
        last = max(last, offset + done, offset + (planned or 0))
        if planned and done < planned:
            progress.append(f"{label}: {done}/{planned} epochs")
        if not done:
            ax.plot([], [], color=colour, label=f"{label}: no epoch finished yet")
            continue
        ep = offset + np.arange(1, done + 1)
        for key, (ls, what) in styles.items():
            if hist.get(key):
                ax.plot(ep, hist[key], ls, color=colour, marker="o", ms=3, label=f"{label}: {what}")
    ax.set_yscale("log")
    ax.set_xlim(0.5, last + 0.5)
    ax.xaxis.set_major_locator(MaxNLocator(integer=True))
    ax.set_xlabel("epoch")
    ax.set_ylabel("MSE of normalised outputs")
    ax.set_title("In-betweener (MoE)" + (" — in progress: " + ", ".join(progress) if progress else ""), fontsize=10)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=7)
    pae = RUNS / "pae" / "final.json"
    if pae.exists():
        fin = json.loads(pae.read_text())
        hist, args = fin["history"], fin.get("args", {})
        axp.plot(np.arange(1, len(hist) + 1), hist, "-o", color="tab:green", ms=3,
                 label=f"training ({args.get('samples', '?')} windows/epoch)")
        axp.xaxis.set_major_locator(MaxNLocator(integer=True))
        axp.legend(fontsize=7)
    else:
        axp.text(0.5, 0.5, "runs/pae/final.json missing", ha="center", transform=axp.transAxes)
    axp.set_yscale("log")
    axp.set_xlabel("epoch")
    axp.set_ylabel("reconstruction MSE")
    axp.set_title("Periodic autoencoder (PAE)", fontsize=10)
    axp.grid(alpha=0.3, which="both")
    fig.tight_layout()
    path = out / "moe_loss.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--weights", type=pathlib.Path, default=WEIGHTS, help="PAE .npz or runs/pae/checkpoint.pt")
    ap.add_argument("--out", type=pathlib.Path, default=OUT)
    ap.add_argument("--only", choices=("phases", "loss"), default=None)
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    if a.only in (None, "phases"):
        print(plot_phases(a.weights, a.out))
    if a.only in (None, "loss"):
        print(plot_loss(a.out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
