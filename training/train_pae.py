"""Train the Periodic Autoencoder and extract per-frame phases for every take.

    python -m training.train_pae --epochs 8 --samples 50000     # the shipped run (857 s on 2 CPU cores)
    python -m training.train_pae [--epochs 8] [--samples 50000] [--batch 256] [--lr 1e-3] [--seed 23456]
                                 [--threads 2] [--stop-after N]
    python -m training.train_pae --extract-only      # phases from runs/pae, or else the committed weights
    python -m training.train_pae --save-weights training/assets/pae.npz

The defaults are the shipped recipe, ``training/recipes/pae.toml``. Trains on
the training split (standard + mirrored takes), checkpoints every epoch to
``runs/pae/checkpoint.pt`` with the recipe it follows and resumes from it
(rerun the same command: other settings are refused; ``--stop-after N`` ends
this invocation once N epochs are done); then
writes ``runs/pae/final.json`` (run id, loss history) and
``.cache/phases/<run-id>/<take>.npz`` with ``std_phase``/``mir_phase`` arrays
(F, C, 3) = (phi in cycles, f in Hz, A) for every take, validation included
(takes already extracted are skipped).  ``--save-weights`` writes the trained
weights as a small ``.npz`` (see :func:`training.pae.save_weights`); without a
``runs/pae`` run, ``--extract-only`` uses the committed ``training/assets/pae.npz``
(the shipped PAE), so the MoE can be retrained without retraining the PAE.
Deterministic for a fixed seed and thread count; a resumed run equals an
uninterrupted one.
"""
from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import os
import pathlib
import time

import numpy as np
import torch

from training import recipe
from training.common import REPO, RUNS, Progress, prepared_dir, save_checkpoint, split_takes, write_json
from training.pae import PAE, PAEConfig, load_weights, root_space_velocities, save_weights, windows
from training.prepare import load_prepared

RUN_DIR = RUNS / "pae"
CKPT = RUN_DIR / "checkpoint.pt"
SHIPPED_WEIGHTS = REPO / "training" / "assets" / "pae.npz"
RECIPE = recipe.defaults("train_pae")


def curves_of(take: dict, prefix: str, cfg: PAEConfig) -> np.ndarray:
    return root_space_velocities(take[prefix + "world_pos"], take[prefix + "root_pos"], take[prefix + "root_rot"], cfg)


def _run_id(run_dir: pathlib.Path) -> str:
    """Run id of the run's final checkpoint or, for the default run when it was never trained here, of the
    committed weights."""
    final = run_dir / "final.json"
    if not final.exists() and run_dir == RUN_DIR and SHIPPED_WEIGHTS.exists():
        return load_weights(SHIPPED_WEIGHTS)[1]["run_id"]
    return json.loads(final.read_text())["run_id"]


def phases_dir(run_dir: pathlib.Path = RUN_DIR) -> pathlib.Path:
    """Where the extracted phases of the run's final PAE checkpoint (or of the committed weights) live."""
    return REPO / ".cache" / "phases" / _run_id(run_dir)


def train(args, run_dir: pathlib.Path = RUN_DIR, prepared: pathlib.Path | None = None) -> bool:
    """Train (or resume) the PAE of ``run_dir`` on the prepared takes; True once all epochs are done."""
    cfg = PAEConfig()
    ckpt = run_dir / "checkpoint.pt"
    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)
    takes = load_prepared(prepared or prepared_dir())
    train_takes, _ = split_takes([{"name": str(t["name"]), **t} for t in takes])
    curves = [curves_of(t, p, cfg) for t in train_takes for p in ("std_", "mir_")]
    lengths = np.array([len(c) for c in curves])
    flat = np.concatenate(curves)
    print(f"pae: {len(train_takes)} training takes, {len(flat)} frames (with mirrors)", flush=True)

    model = PAE(cfg)
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=1e-4)
    steps_per_epoch = args.samples // args.batch
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=args.epochs * steps_per_epoch, eta_min=args.lr * 0.01)
    epoch, history = 0, []
    if ckpt.exists():
        st = torch.load(ckpt, weights_only=True)
        checked = recipe.check_resume(st, "train_pae", args, ckpt)
        model.load_state_dict(st["model"])
        opt.load_state_dict(st["opt"])
        sched.load_state_dict(st["sched"])
        epoch, history = st["epoch"], st["history"]
        print(f"pae: resumed at epoch {epoch}" + ("" if checked else " (its checkpoint records no recipe)"),
              flush=True)
    prog = Progress("pae train", args.epochs * steps_per_epoch)
    stop = min(args.epochs, getattr(args, "stop_after", None) or args.epochs)
    while epoch < stop:
        rng = np.random.default_rng(args.seed + epoch)
        seq = rng.integers(0, len(curves), args.samples)
        frame = (rng.random(args.samples) * lengths[seq]).astype(np.int64)
        model.train()
        losses = []
        for s in range(steps_per_epoch):
            sl = slice(s * args.batch, (s + 1) * args.batch)
            xb = np.stack([windows(curves[q], np.array([f]), cfg)[0] for q, f in zip(seq[sl], frame[sl], strict=False)])
            x = torch.from_numpy(xb)
            out, _ = model(x)
            loss = torch.mean((out - x) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            losses.append(loss.item())
            prog.update(epoch * steps_per_epoch + s + 1, f"epoch {epoch + 1} loss {np.mean(losses[-50:]):.4f}")
        epoch += 1
        history.append(float(np.mean(losses)))
        save_checkpoint(ckpt, {"model": model.state_dict(), "opt": opt.state_dict(), "sched": sched.state_dict(),
                               "epoch": epoch, "history": history, "config": dataclasses.asdict(cfg),
                               "args": vars(args), "recipe": recipe.record("train_pae", args)})
        print(f"pae: epoch {epoch} mean loss {history[-1]:.5f} (checkpoint saved)", flush=True)
    if epoch < args.epochs:
        print(f"pae: stopped after epoch {epoch} of {args.epochs}; rerun to resume", flush=True)
        return False
    digest = hashlib.sha256(ckpt.read_bytes()).hexdigest()[:12]
    write_json(run_dir / "final.json", {"run_id": digest, "history": history, "config": dataclasses.asdict(cfg),
                                        "args": vars(args), "recipe": recipe.record("train_pae", args)})
    return True


@torch.no_grad()
def extract(args, run_dir: pathlib.Path = RUN_DIR, prepared: pathlib.Path | None = None,
            out_dir: pathlib.Path | None = None) -> pathlib.Path:
    """Per-frame (phi, f, A) of every prepared take with the run's checkpoint -> ``out_dir`` (default phases_dir)."""
    torch.set_num_threads(args.threads)
    if (run_dir / "checkpoint.pt").exists():
        model, _ = load_weights(run_dir / "checkpoint.pt")
    elif run_dir == RUN_DIR and SHIPPED_WEIGHTS.exists():
        print(f"pae extract: no run in {run_dir.name}/, using the committed weights", flush=True)
        model, _ = load_weights(SHIPPED_WEIGHTS)
    else:
        raise SystemExit(f"pae extract: no checkpoint in {run_dir}; train the PAE first")
    prepared = prepared or prepared_dir()
    out_dir = out_dir or phases_dir(run_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    takes = json.loads((prepared / "takes.json").read_text())
    prog = Progress("pae extract", len(takes))
    for i, meta in enumerate(takes, 1):
        dst = out_dir / f"{meta['name']}.npz"
        if dst.exists():
            continue
        (t,) = load_prepared(prepared, [meta["name"]])
        res = {}
        for p in ("std_", "mir_"):
            res[p + "phase"] = take_phases(model, curves_of(t, p, model.cfg))
        tmp = dst.with_suffix(".tmp.npz")
        np.savez(tmp, **res)
        os.replace(tmp, dst)
        prog.update(i)
    (out_dir / "DONE").write_text("ok")
    print(out_dir)
    return out_dir


@torch.no_grad()
def take_phases(model: PAE, curves: np.ndarray) -> np.ndarray:
    """Curves (F, 3J) of one take -> (F, C, 3) float32 = (phi in cycles, f in Hz, A) per frame (model in eval())."""
    phis = []
    for s in range(0, len(curves), 512):
        x = torch.from_numpy(windows(curves, np.arange(s, min(s + 512, len(curves))), model.cfg))
        _, phi, f, A, _b = model.encode(x)
        phis.append(torch.stack([phi, f, A], -1).numpy())
    return np.concatenate(phis).astype(np.float32)


def parser() -> argparse.ArgumentParser:
    """The options; the recipe's defaults are training/recipes/pae.toml."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--epochs", type=int, default=RECIPE["epochs"])
    ap.add_argument("--samples", type=int, default=RECIPE["samples"], help="windows per epoch")
    ap.add_argument("--batch", type=int, default=RECIPE["batch"])
    ap.add_argument("--lr", type=float, default=RECIPE["lr"])
    ap.add_argument("--seed", type=int, default=RECIPE["seed"])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--stop-after", type=int, default=None, metavar="N",
                    help="end this invocation once N epochs are done (rerun to resume)")
    ap.add_argument("--extract-only", action="store_true")
    ap.add_argument("--save-weights", type=pathlib.Path, default=None, metavar="NPZ",
                    help="write the checkpoint's weights to NPZ and exit")
    return ap


def main(argv=None):
    a = parser().parse_args(argv)
    t0 = time.time()
    if a.save_weights:
        meta = json.loads((RUN_DIR / "final.json").read_text())
        save_weights(torch.load(CKPT, weights_only=True)["model"], a.save_weights, PAEConfig(),
                     run_id=meta["run_id"], history=meta["history"], args=meta["args"])
        print(f"pae: wrote {a.save_weights} ({a.save_weights.stat().st_size / 1e6:.2f} MB)")
        return
    if not a.extract_only and not train(a):
        return
    extract(a)
    print(f"pae: done in {time.time() - t0:.0f} s")


if __name__ == "__main__":
    main()
