"""Train the Periodic Autoencoder and extract per-frame phases for every take.

    python -m training.train_pae [--epochs 12] [--samples 60000] [--batch 256] [--lr 1e-3] [--seed 23456]
    python -m training.train_pae --extract-only

Trains on the training split (standard + mirrored takes), checkpoints every
epoch to ``runs/pae/checkpoint.pt`` and resumes from it; then writes
``.cache/phases/<run-id>/<take>.npz`` with ``std_phase``/``mir_phase`` arrays
(F, C, 3) = (phi in cycles, f in Hz, A) for every take, validation included.
Deterministic for a fixed seed.
"""
from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import pathlib
import time

import numpy as np
import torch

from training.common import REPO, RUNS, Progress, prepared_dir, save_checkpoint, split_takes, write_json
from training.pae import PAE, PAEConfig, root_space_velocities, windows
from training.prepare import load_prepared

RUN_DIR = RUNS / "pae"
CKPT = RUN_DIR / "checkpoint.pt"


def curves_of(take: dict, prefix: str, cfg: PAEConfig) -> np.ndarray:
    return root_space_velocities(take[prefix + "world_pos"], take[prefix + "root_pos"], take[prefix + "root_rot"], cfg)


def phases_dir() -> pathlib.Path:
    """Where the extracted phases of the current PAE checkpoint live."""
    meta = json.loads((RUN_DIR / "final.json").read_text())
    return REPO / ".cache" / "phases" / meta["run_id"]


def train(args) -> None:
    cfg = PAEConfig()
    torch.manual_seed(args.seed)
    torch.set_num_threads(args.threads)
    takes = load_prepared(prepared_dir())
    train_takes, _ = split_takes([{"name": str(t["name"]), **t} for t in takes])
    curves = [curves_of(t, p, cfg) for t in train_takes for p in ("std_", "mir_")]
    lengths = np.array([len(c) for c in curves])
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    flat = np.concatenate(curves)
    print(f"pae: {len(train_takes)} training takes, {len(flat)} frames (with mirrors)", flush=True)

    model = PAE(cfg)
    opt = torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=1e-4)
    steps_per_epoch = args.samples // args.batch
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, T_max=args.epochs * steps_per_epoch, eta_min=args.lr * 0.01)
    epoch, history = 0, []
    if CKPT.exists():
        st = torch.load(CKPT, weights_only=False)
        model.load_state_dict(st["model"]); opt.load_state_dict(st["opt"]); sched.load_state_dict(st["sched"])
        epoch, history = st["epoch"], st["history"]
        print(f"pae: resumed at epoch {epoch}", flush=True)
    prog = Progress("pae train", args.epochs * steps_per_epoch)
    while epoch < args.epochs:
        rng = np.random.default_rng(args.seed + epoch)
        seq = rng.integers(0, len(curves), args.samples)
        frame = (rng.random(args.samples) * lengths[seq]).astype(np.int64)
        model.train()
        losses = []
        for s in range(steps_per_epoch):
            sl = slice(s * args.batch, (s + 1) * args.batch)
            xb = np.stack([windows(curves[q], np.array([f]), cfg)[0] for q, f in zip(seq[sl], frame[sl])])
            x = torch.from_numpy(xb)
            out, _ = model(x)
            loss = torch.mean((out - x) ** 2)
            opt.zero_grad(); loss.backward(); opt.step(); sched.step()
            losses.append(loss.item())
            prog.update(epoch * steps_per_epoch + s + 1, f"epoch {epoch + 1} loss {np.mean(losses[-50:]):.4f}")
        epoch += 1
        history.append(float(np.mean(losses)))
        save_checkpoint(CKPT, {"model": model.state_dict(), "opt": opt.state_dict(), "sched": sched.state_dict(),
                               "epoch": epoch, "history": history, "config": dataclasses.asdict(cfg), "args": vars(args)})
        print(f"pae: epoch {epoch} mean loss {history[-1]:.5f} (checkpoint saved)", flush=True)
    digest = hashlib.sha256(CKPT.read_bytes()).hexdigest()[:12]
    write_json(RUN_DIR / "final.json", {"run_id": digest, "history": history, "config": dataclasses.asdict(cfg),
                                        "args": vars(args)})


@torch.no_grad()
def extract(args) -> pathlib.Path:
    cfg = PAEConfig()
    torch.set_num_threads(args.threads)
    st = torch.load(CKPT, weights_only=False)
    model = PAE(cfg)
    model.load_state_dict(st["model"])
    model.eval()
    out_dir = phases_dir()
    out_dir.mkdir(parents=True, exist_ok=True)
    takes = json.loads((prepared_dir() / "takes.json").read_text())
    prog = Progress("pae extract", len(takes))
    for i, meta in enumerate(takes, 1):
        dst = out_dir / f"{meta['name']}.npz"
        if dst.exists():
            continue
        (t,) = load_prepared(prepared_dir(), [meta["name"]])
        res = {}
        for p in ("std_", "mir_"):
            c = curves_of(t, p, cfg)
            phis = []
            for s in range(0, len(c), 512):
                x = torch.from_numpy(windows(c, np.arange(s, min(s + 512, len(c))), cfg))
                _, phi, f, A, _b = model.encode(x)
                phis.append(torch.stack([phi, f, A], -1).numpy())
            res[p + "phase"] = np.concatenate(phis).astype(np.float32)
        np.savez(dst, **res)
        prog.update(i)
    (out_dir / "DONE").write_text("ok")
    print(out_dir)
    return out_dir


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--epochs", type=int, default=12)
    ap.add_argument("--samples", type=int, default=60000, help="windows per epoch")
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--lr", type=float, default=1e-3)
    ap.add_argument("--seed", type=int, default=23456)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--extract-only", action="store_true")
    a = ap.parse_args(argv)
    t0 = time.time()
    if not a.extract_only:
        train(a)
    extract(a)
    print(f"pae: done in {time.time() - t0:.0f} s")


if __name__ == "__main__":
    main()
