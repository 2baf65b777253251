"""Train the phase-manifold mixture-of-experts in-betweener.

    python -m training.train_moe --epochs 14 --samples 500000 --threads 2               # the shipped run (runs/moe)
    python -m training.train_moe --epochs 14 --samples 500000 --threads 1 --zero-phase  # no-phase ablation
                                                                                        # (runs/moe_nophase)
    python -m training.train_moe [--epochs 14] [--samples 500000] [--batch 512] [--lr 5e-4] [--seed 23456]
                                 [--experts 8] [--hidden 512] [--run NAME] [--stop-after N]
                                 [--fresh-share F] [--phaseless-history F] [--init-from MODEL]

The defaults are the shipped base run's recipe, ``training/recipes/moe.toml``;
``training/recipes/moe_ft.toml`` is the fine-tuning's. ``--init-from`` starts
from the weights (and z-score statistics) of an exported ``.onnx`` model or a
``runs/<run>/checkpoint.pt`` instead of random ones: a fine-tuning run with its
own cosine schedule.

Needs ``python -m training.prepare`` and ``python -m training.train_pae``.
Draws fresh random samples every epoch (training split, standard + mirrored,
targets 1..60 frames ahead, 25 % cold starts, 30 % style dropout), z-scores
with statistics computed once from the training split, and minimises the MSE
of normalised outputs with AdamW (decoupled, normalised weight decay) under a
cosine schedule.  Checkpoints every epoch to ``runs/<run>/checkpoint.pt`` with
the recipe it follows and resumes from it (rerun the same command: other
settings are refused; ``--stop-after N`` ends this invocation once N epochs are
done); prints progress with an ETA; logs train and
validation loss to ``runs/<run>/history.json``.  Deterministic for a fixed seed
and thread count; a resumed run equals an uninterrupted one (the torch random
state is checkpointed too).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import math
import pathlib
import time

import numpy as np
import torch

from model_runtime import contract
from training import recipe
from training.common import RUNS, Progress, prepared_dir, save_checkpoint, split_takes, write_json
from training.moe import MoE, MoEConfig, n_parameters
from training.prepare import load_prepared
from training.samples import SampleBank, SampleConfig
from training.train_pae import phases_dir

CHUNK = 65536
RECIPE = recipe.defaults("train_moe")


def load_banks(prepared=None, phases=None):
    """(training bank, validation bank) from the prepared takes and the PAE phases (default: current run)."""
    takes = load_prepared(prepared or prepared_dir())
    pdir = phases or phases_dir()
    phases = {}
    for t in takes:
        with np.load(pdir / f"{t['name']}.npz") as z:
            phases[str(t["name"])] = {k: z[k] for k in z.files}
    tr, va = split_takes([dict(t, name=str(t["name"])) for t in takes])
    mk = lambda ts: SampleBank(ts, [phases[t["name"]] for t in ts])  # noqa: E731
    return mk(tr), mk(va)


def norm_stats(bank: SampleBank, scfg: SampleConfig, n: int = 200_000, seed: int = 1):
    rng = np.random.default_rng(seed)
    X, Y = bank.sample(rng, n, dataclasses.replace(scfg, style_dropout=0.0))
    def ms(a):
        m, s = a.mean(0, dtype=np.float64), a.std(0, dtype=np.float64)
        s[s < 1e-5] = 1.0
        return m.astype(np.float32), s.astype(np.float32)
    return (*ms(X), *ms(Y))


def chunks(bank, scfg, seed, epoch, n_samples):
    """Yield (X, Y) chunks of one epoch.

    Generated in the training thread on purpose: a background thread would hold the
    GIL between numpy calls and stall every torch op dispatch (measured 4x slower).
    """
    rng = np.random.default_rng([seed, epoch])
    left = n_samples
    while left > 0:
        m = min(CHUNK, left)
        yield bank.sample(rng, m, scfg)
        left -= m


def lr_wd(args, progress: float, n_samples: int):
    """Cosine schedule; decoupled weight decay normalised as in the reference.

    docs/network.md §Optimiser and schedule.
    """
    eta = 0.5 * (1 + math.cos(math.pi * min(progress, 1.0)))
    lr = 1e-7 + (args.lr - 1e-7) * eta
    wd = args.wd * eta * math.sqrt(args.batch / (n_samples * args.epochs))
    return lr, wd


@torch.no_grad()
def evaluate(model, Xv, Yv):
    model.eval()
    tot = 0.0
    for s in range(0, len(Xv), 4096):
        x, y = Xv[s:s + 4096], Yv[s:s + 4096]
        yn, _ = model.forward_normalised((x - model.x_mean) / model.x_std)
        tot += ((yn - (y - model.y_mean) / model.y_std) ** 2).mean().item() * len(x)
    model.train()
    return tot / len(Xv)


def starting_point(path: pathlib.Path) -> tuple[dict, dict]:
    """(MoE state dict with the z-score buffers, base run info {epochs, history, training_config, base_model,
    recipe}) of an exported ``.onnx`` model or a ``checkpoint.pt``; base_model is the run it was fine-tuned from,
    if any, so that a chain of fine-tunings keeps every run (a bare state dict has no run info: None)."""
    if path.suffix == ".onnx":
        import onnx
        from onnx import numpy_helper
        m = onnx.load(str(path))
        meta = {p.key: p.value for p in m.metadata_props}
        info = json.loads(meta.get(contract.KEY_INFO, "{}"))
        if info.get("precision"):
            raise SystemExit(f"{path} is a quantized model ({info['precision']}); fine-tune from the float32 "
                             f"export it was made from (phasebetween_addon/models/float32/"
                             f"{info.get('quantized_from') or path.name})")
        state = {i.name.removeprefix("model."): torch.from_numpy(numpy_helper.to_array(i).copy())
                 for i in m.graph.initializer}
        stages = json.loads(meta.get(contract.KEY_RECIPE, "[]"))
        return state, {**{k: info.get(k) for k in ("epochs", "history", "training_config", "base_model")},
                       "recipe": stages}
    st = torch.load(path, weights_only=True)
    if "model" not in st:
        return st, {"epochs": None, "history": None, "training_config": None, "base_model": None, "recipe": []}
    return st["model"], {"epochs": st.get("epoch"), "history": st.get("history"),
                         "training_config": {"moe": st.get("moe_config"), "samples": st.get("sample_config"),
                                             "args": st.get("args")},
                         "base_model": recipe.base_run(st),
                         "recipe": recipe.stages(st)}


def parser() -> argparse.ArgumentParser:
    """The options; the recipe's defaults are training/recipes/moe.toml."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--epochs", type=int, default=RECIPE["epochs"])
    ap.add_argument("--samples", type=int, default=RECIPE["samples"], help="samples per epoch")
    ap.add_argument("--batch", type=int, default=RECIPE["batch"])
    ap.add_argument("--lr", type=float, default=RECIPE["lr"])
    ap.add_argument("--wd", type=float, default=RECIPE["wd"])
    ap.add_argument("--experts", type=int, default=RECIPE["experts"])
    ap.add_argument("--hidden", type=int, default=RECIPE["hidden"])
    ap.add_argument("--seed", type=int, default=RECIPE["seed"])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--zero-phase", action="store_true", default=RECIPE["zero_phase"],
                    help="no-phase ablation: gating input zeroed")
    ap.add_argument("--fresh-share", type=float, default=RECIPE["fresh_share"],
                    help="share of cold / phaseless samples at a gap's first step (every phase key zero)")
    ap.add_argument("--phaseless-history", type=float, default=RECIPE["phaseless_history"],
                    help="share of samples with history whose phases start at the key, as at runtime")
    ap.add_argument("--init-from", type=pathlib.Path, default=RECIPE["init_from"], metavar="MODEL",
                    help="start from an exported .onnx model or a checkpoint.pt (fine-tuning)")
    ap.add_argument("--run", default=None, help="run name (default moe or moe_nophase)")
    ap.add_argument("--stop-after", type=int, default=None, metavar="N",
                    help="end this invocation once N epochs are done (rerun to resume)")
    ap.add_argument("--norm-samples", type=int, default=RECIPE["norm_samples"],
                    help="samples for the z-score statistics")
    ap.add_argument("--long-share", type=float, default=RECIPE["long_share"],
                    help="share of samples with target offsets up to --long-target frames (longer gaps)")
    ap.add_argument("--long-target", type=int, default=RECIPE["long_target"])
    ap.add_argument("--val-samples", type=int, default=RECIPE["val_samples"],
                    help="validation samples with history (half as many cold starts)")
    return ap


def train(a, bank: SampleBank, vbank: SampleBank, rdir) -> dict:
    """Train (or resume) the run in ``rdir`` with the arguments ``a`` of :func:`parser`; returns the history."""
    run = rdir.name
    ckpt = rdir / "checkpoint.pt"
    torch.manual_seed(a.seed)
    torch.set_num_threads(a.threads)
    scfg = SampleConfig(zero_phase=a.zero_phase, fresh_share=a.fresh_share, phaseless_history=a.phaseless_history,
                        long_share=a.long_share, long_target=a.long_target)
    mcfg = MoEConfig(experts=a.experts, hidden=a.hidden, zero_gating=a.zero_phase)
    model = MoE(mcfg)
    opt = torch.optim.AdamW(model.parameters(), lr=a.lr, weight_decay=0.0)
    epoch, history = 0, {"train": [], "val": [], "val_cold": [], "epoch_s": []}
    base_info = None
    if ckpt.exists():
        st = torch.load(ckpt, weights_only=True)
        checked = recipe.check_resume(st, "train_moe", a, ckpt)
        model.load_state_dict(st["model"])
        opt.load_state_dict(st["opt"])
        epoch, history = st["epoch"], st["history"]
        base_info = st.get("base_info")
        if "torch_rng" in st:      # older checkpoints lack it: the run then continues with a fresh stream
            torch.set_rng_state(st["torch_rng"])
        print(f"{run}: resumed at epoch {epoch}" + ("" if checked else " (its checkpoint records no recipe)"),
              flush=True)
    elif a.init_from:
        state, base_info = starting_point(a.init_from)
        model.load_state_dict(state)
        print(f"{run}: starting from the weights of {a.init_from.name}", flush=True)
    else:
        model.set_normalisation(*norm_stats(bank, scfg, a.norm_samples))
    print(f"{run}: {n_parameters(model)} parameters, {a.epochs} epochs x {a.samples} samples", flush=True)
    vrng = np.random.default_rng(7)
    Xv, Yv = (torch.from_numpy(v) for v in vbank.sample(vrng, a.val_samples, dataclasses.replace(scfg, cold_share=0.0)))
    Xc, Yc = (torch.from_numpy(v) for v in vbank.sample(vrng, a.val_samples // 2,
                                                        dataclasses.replace(scfg, cold_share=1.0)))
    steps = a.samples // a.batch
    prog = Progress(run, a.epochs * steps, every=30)
    stop = min(a.epochs, a.stop_after or a.epochs)
    while epoch < stop:
        te = time.time()
        losses, step = [], 0
        for X, Y in chunks(bank, scfg, a.seed, epoch, steps * a.batch):
            X, Y = torch.from_numpy(X), torch.from_numpy(Y)
            perm = torch.randperm(len(X))
            for s in range(0, len(X) - a.batch + 1, a.batch):
                idx = perm[s:s + a.batch]
                lr, wd = lr_wd(a, (epoch + step / steps) / a.epochs, a.samples)
                for gp in opt.param_groups:
                    gp["lr"], gp["weight_decay"] = lr, wd / lr
                xn = (X[idx] - model.x_mean) / model.x_std
                yn = (Y[idx] - model.y_mean) / model.y_std
                out, _ = model.forward_normalised(xn)
                loss = torch.mean((out - yn) ** 2)
                opt.zero_grad(set_to_none=True)
                loss.backward()
                opt.step()
                losses.append(loss.item())
                step += 1
                prog.update(epoch * steps + step, f"epoch {epoch + 1} loss {np.mean(losses[-100:]):.4f} lr {lr:.2e}")
        epoch += 1
        history["train"].append(float(np.mean(losses)))
        history["val"].append(evaluate(model, Xv, Yv))
        history["val_cold"].append(evaluate(model, Xc, Yc))
        history["epoch_s"].append(time.time() - te)
        save_checkpoint(ckpt, {"model": model.state_dict(), "opt": opt.state_dict(), "epoch": epoch,
                               "history": history, "moe_config": dataclasses.asdict(mcfg),
                               "sample_config": dataclasses.asdict(scfg),
                               "args": {k: str(v) if isinstance(v, pathlib.Path) else v for k, v in vars(a).items()},
                               "torch_rng": torch.get_rng_state(), "base_info": base_info,
                               "recipe": recipe.record("train_moe", a)})
        torch.save(model.state_dict(), rdir / f"epoch{epoch:03d}.pt")   # for equal-budget ablation comparisons
        write_json(rdir / "history.json", history)
        print(f"{run}: epoch {epoch}/{a.epochs} train {history['train'][-1]:.4f} val {history['val'][-1]:.4f} "
              f"val_cold {history['val_cold'][-1]:.4f} ({history['epoch_s'][-1]:.0f} s, checkpoint saved)", flush=True)
    if epoch < a.epochs:
        print(f"{run}: stopped after epoch {epoch} of {a.epochs}; rerun to resume", flush=True)
    return history


def main(argv=None):
    a = parser().parse_args(argv)
    run = a.run or ("moe_nophase" if a.zero_phase else "moe")
    t0 = time.time()
    bank, vbank = load_banks()
    print(f"{run}: {bank.n_frames} training frames, {vbank.n_frames} validation frames "
          f"(with mirrors), loaded in {time.time() - t0:.0f} s", flush=True)
    train(a, bank, vbank, RUNS / run)
    print(f"{run}: done, {time.time() - t0:.0f} s total")


if __name__ == "__main__":
    main()
