"""Train the phase initializer: the phases of a gap's first step, predicted from what the runtime knows there.

    python -m training.phase_init --epochs 6 --samples 400000 --threads 2   # -> runs/phase_init/
    python -m training.phase_init --export-only        # -> phasebetween_addon/models/phase_init.onnx

The in-betweener's gating network reads the phase manifold (13 keys x 5 PAE
channels around the fed frame).  At a gap's first step the runtime has no
phases: the network would see zeros.  This small MLP maps the in-betweener's
own input features at that step (the main block: trajectory, style, start pose
and velocities, target pose, contacts; cold start or with history) to the PAE
phases of the capture at the 13 keys around the start key, so the gating network
sees the phase the poses imply.  Targets: the PAE phases of ``train_pae`` (the
committed ``training/assets/pae.npz`` by default).

Graph: ``X`` (B, INPUT.size) raw in-betweener input (the phase block is ignored)
-> ``P`` (B, 13, 5, 3) = (A sin 2 pi phi, A cos 2 pi phi, f in Hz) per key and
channel, keys at -1 s .. +1 s around the fed frame (``model_runtime.features.KEY_TIMES``).
The defaults are the shipped recipe, ``training/recipes/phase_init.toml``.
Checkpoints every epoch with the recipe it follows and resumes like the other
steps (other settings are refused).
"""
from __future__ import annotations

import argparse
import json
import math
import pathlib
import time

import numpy as np
import torch
import torch.nn as nn

from model_runtime import contract
from model_runtime import features as FT
from model_runtime import phase_init as rt_phase_init
from training import recipe
from training.common import REPO, RUNS, Progress, save_checkpoint, write_json
from training.samples import SampleBank, SampleConfig

DEFAULT_OUT = REPO / "phasebetween_addon" / "models" / "phase_init.onnx"
N_MAIN = FT.MAIN.stop - FT.MAIN.start
N_OUT = FT.TRAJ_KEYS * FT.PHASE_CHANNELS * 3
COLD_SHARE, PARTIAL_SHARE = 0.6, 0.2   # the rest has 1 s of real history (the longest the features see)
RECIPE = recipe.defaults("phase_init")


class PhaseInit(nn.Module):
    """MLP (N_MAIN -> hidden -> hidden -> 13*5*3) with z-scoring inside; forward(X raw (B, INPUT.size))."""

    def __init__(self, hidden: int = 512, dropout: float = 0.2):
        super().__init__()
        self.register_buffer("x_mean", torch.zeros(N_MAIN))
        self.register_buffer("x_std", torch.ones(N_MAIN))
        self.register_buffer("y_mean", torch.zeros(N_OUT))
        self.register_buffer("y_std", torch.ones(N_OUT))
        self.net = nn.Sequential(nn.Dropout(dropout), nn.Linear(N_MAIN, hidden), nn.ELU(),
                                 nn.Dropout(dropout), nn.Linear(hidden, hidden), nn.ELU(),
                                 nn.Linear(hidden, N_OUT))

    def forward_normalised(self, xn):
        return self.net(xn)

    def forward(self, X):
        xn = (X[:, FT.MAIN] - self.x_mean) / self.x_std
        y = self.net(xn) * self.y_std + self.y_mean
        return y.view(-1, FT.TRAJ_KEYS, FT.PHASE_CHANNELS, 3)


def draw(bank: SampleBank, rng: np.random.Generator, n: int):
    """n samples of a gap's first step -> (X main (n, N_MAIN), targets (n, N_OUT)) float32.

    60 % cold starts (only the start key), 20 % with 1..29 frames of history, 20 % with full history;
    target offsets 1..60 frames; 30 % style dropout, as the in-betweener's samples.
    """
    cfg = SampleConfig()
    seq, i, k, _, drop, _ = bank.draw(rng, n, cfg)
    u = rng.random(n)
    age = np.where(u < COLD_SHARE, 0, np.where(u < COLD_SHARE + PARTIAL_SHARE, rng.integers(1, 30, n), -1))
    age = np.where(age >= 0, np.minimum(age, i), -1)
    X, _ = bank.build(seq, i, k, age, drop, phase_age=-np.ones(n, np.int64), cfg=cfg)
    pk = i[:, None] + FT.KEY_STEP * (np.arange(FT.TRAJ_KEYS) - FT.TRAJ_KEYS // 2)[None]
    ph = bank._phase(seq, pk)                                   # (n, 13, C, 3) = (phi, f, A)
    ang = 2 * np.pi * ph[..., 0]
    T = np.stack([ph[..., 2] * np.sin(ang), ph[..., 2] * np.cos(ang), ph[..., 1]], -1)
    return X[:, FT.MAIN].astype(np.float32), T.reshape(n, -1).astype(np.float32)


def parser():
    """The options; the recipe's defaults are training/recipes/phase_init.toml."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--epochs", type=int, default=RECIPE["epochs"])
    ap.add_argument("--samples", type=int, default=RECIPE["samples"])
    ap.add_argument("--batch", type=int, default=RECIPE["batch"])
    ap.add_argument("--lr", type=float, default=RECIPE["lr"])
    ap.add_argument("--hidden", type=int, default=RECIPE["hidden"])
    ap.add_argument("--seed", type=int, default=RECIPE["seed"])
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--run", default="phase_init")
    ap.add_argument("--out", type=pathlib.Path, default=DEFAULT_OUT)
    ap.add_argument("--export-only", action="store_true", help="export runs/<run>/checkpoint.pt only")
    ap.add_argument("--no-export", action="store_true", help="train only")
    ap.add_argument("--stop-after", type=int, default=None, metavar="N",
                    help="end this invocation once N epochs are done (rerun to resume)")
    return ap


@torch.no_grad()
def val_loss(model, Xv, Tv):
    model.eval()
    out = model.forward_normalised((Xv - model.x_mean) / model.x_std)
    model.train()
    return float(((out - (Tv - model.y_mean) / model.y_std) ** 2).mean())


def train(a, bank, vbank, rdir: pathlib.Path) -> PhaseInit:
    torch.manual_seed(a.seed)
    torch.set_num_threads(a.threads)
    model = PhaseInit(a.hidden)
    opt = torch.optim.AdamW(model.parameters(), lr=a.lr, weight_decay=1e-4)
    ckpt = rdir / "checkpoint.pt"
    epoch, history = 0, {"train": [], "val": [], "val_zero": None, "epoch_s": []}
    if ckpt.exists():
        st = torch.load(ckpt, weights_only=True)
        checked = recipe.check_resume(st, "phase_init", a, ckpt)
        model.load_state_dict(st["model"])
        opt.load_state_dict(st["opt"])
        epoch, history = st["epoch"], st["history"]
        torch.set_rng_state(st["torch_rng"])
        print(f"{rdir.name}: resumed at epoch {epoch}" + ("" if checked else " (its checkpoint records no recipe)"),
              flush=True)
    else:
        Xs, Ts = draw(bank, np.random.default_rng(1), 100_000)
        for name, v in (("x", Xs), ("y", Ts)):
            m, s = v.mean(0, dtype=np.float64), v.std(0, dtype=np.float64)
            s[s < 1e-5] = 1.0
            getattr(model, f"{name}_mean").copy_(torch.from_numpy(m.astype(np.float32)))
            getattr(model, f"{name}_std").copy_(torch.from_numpy(s.astype(np.float32)))
    Xv, Tv = (torch.from_numpy(v) for v in draw(vbank, np.random.default_rng(7), 20_000))
    # the loss of predicting zero phases (what the runtime fed before), in the same normalised units
    history["val_zero"] = float((((torch.zeros_like(Tv) - model.y_mean) / model.y_std) ** 2).mean())
    steps = a.samples // a.batch
    prog = Progress(rdir.name, a.epochs * steps, every=30)
    stop = min(a.epochs, a.stop_after or a.epochs)
    while epoch < stop:
        te = time.time()
        X, T = (torch.from_numpy(v) for v in draw(bank, np.random.default_rng([a.seed, epoch]), steps * a.batch))
        perm = torch.randperm(len(X))
        losses = []
        for s in range(steps):
            idx = perm[s * a.batch:(s + 1) * a.batch]
            lr = 1e-6 + (a.lr - 1e-6) * 0.5 * (1 + math.cos(math.pi * (epoch + s / steps) / a.epochs))
            for g in opt.param_groups:
                g["lr"] = lr
            out = model.forward_normalised((X[idx] - model.x_mean) / model.x_std)
            loss = ((out - (T[idx] - model.y_mean) / model.y_std) ** 2).mean()
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            losses.append(loss.item())
            prog.update(epoch * steps + s + 1, f"epoch {epoch + 1} loss {np.mean(losses[-100:]):.4f}")
        epoch += 1
        history["train"].append(float(np.mean(losses)))
        history["val"].append(val_loss(model, Xv, Tv))
        history["epoch_s"].append(time.time() - te)
        save_checkpoint(ckpt, {"model": model.state_dict(), "opt": opt.state_dict(), "epoch": epoch,
                               "history": history, "hidden": a.hidden, "torch_rng": torch.get_rng_state(),
                               "recipe": recipe.record("phase_init", a)})
        write_json(rdir / "history.json", history)
        print(f"{rdir.name}: epoch {epoch}/{a.epochs} train {history['train'][-1]:.4f} val {history['val'][-1]:.4f} "
              f"(zero phases: {history['val_zero']:.4f}; {history['epoch_s'][-1]:.0f} s, checkpoint saved)", flush=True)
    if epoch < a.epochs:
        print(f"{rdir.name}: stopped after epoch {epoch} of {a.epochs}; rerun to resume", flush=True)
    model.eval()
    return model


def export(rdir: pathlib.Path, out: pathlib.Path) -> pathlib.Path:
    """runs/<run>/checkpoint.pt -> ONNX graph X -> P with fingerprint, role, info and recipe metadata (the names
    of model_runtime.contract and model_runtime.phase_init); ORT parity < 1e-4."""
    import onnx
    import onnxruntime as ort
    from training.export_onnx import LICENCE, save_with_metadata

    st = torch.load(rdir / "checkpoint.pt", weights_only=True)
    model = PhaseInit(st["hidden"])
    model.load_state_dict(st["model"])
    model.eval()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp.onnx")
    torch.onnx.export(model, (torch.zeros(2, FT.INPUT.size),), str(tmp), input_names=["X"], output_names=["P"],
                      dynamic_axes={"X": {0: "batch"}, "P": {0: "batch"}}, opset_version=17, dynamo=False)
    m = onnx.load(str(tmp))
    info = {"name": "PhaseBetween phase initializer", "licence": LICENCE, "licence_spdx": "CC-BY-NC-4.0",
            "epochs": st["epoch"], "history": st["history"], "hidden": st["hidden"],
            "output": "P (batch, 13 keys, 5 channels, 3) = (A sin 2 pi phi, A cos 2 pi phi, f Hz)"}
    meta = {contract.KEY_FINGERPRINT: FT.fingerprint(), rt_phase_init.KEY_ROLE: rt_phase_init.ROLE,
            contract.KEY_INFO: json.dumps(info, sort_keys=True)}
    if recipe.stages(st):
        meta[contract.KEY_RECIPE] = json.dumps(recipe.stages(st), sort_keys=True)
    save_with_metadata(m, meta, tmp)
    X = np.random.default_rng(0).standard_normal((16, FT.INPUT.size)).astype(np.float32)
    X[:, FT.MAIN] = X[:, FT.MAIN] * model.x_std.numpy() + model.x_mean.numpy()
    p_ort = ort.InferenceSession(str(tmp), providers=["CPUExecutionProvider"]).run(["P"], {"X": X})[0]
    with torch.no_grad():
        p_t = model(torch.from_numpy(X)).numpy()
    err = float(np.abs(p_ort - p_t).max())
    print(f"phase_init export: ORT vs torch max abs error {err:.2e}")
    if not err < 1e-4:
        tmp.unlink()
        raise SystemExit(f"parity check failed ({err:.2e}); not written")
    tmp.replace(out)
    print(f"phase_init export: wrote {out} ({out.stat().st_size / 1e6:.2f} MB)")
    return out


def main(argv=None):
    a = parser().parse_args(argv)
    rdir = RUNS / a.run
    if not a.export_only:
        from training.train_moe import load_banks
        t0 = time.time()
        bank, vbank = load_banks()
        print(f"{a.run}: banks loaded in {time.time() - t0:.0f} s", flush=True)
        train(a, bank, vbank, rdir)
        if a.no_export or (a.stop_after and a.stop_after < a.epochs):
            return
    export(rdir, a.out)


if __name__ == "__main__":
    main()
