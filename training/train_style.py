"""Train the style recogniser (:mod:`training.style_recogniser`) on the training split; write its ``.npz``.

    python -m training.train_style                      # the committed run -> training/assets/style_recogniser.npz
    python -m training.train_style --steps 4000 --seed 0 --out PATH

Windows of 32-122 frames (1-4 s, the lengths of the evaluated gaps with their keys) are cut at random
from the prepared training takes and their mirrors, each batch one length; styles are drawn evenly
within a part, dataset-1 (few takes) a quarter of every batch. Cross-entropy on the part's head,
AdamW, one cosine cycle, dropout 0.3 before the heads, torch on one thread. Prints the accuracy on
windows of the validation split's capture at the end (``tools/style_report.py`` reports it fully).
"""
from __future__ import annotations

import argparse
import json
import os
import pathlib
import time

import numpy as np

from training import style_recogniser as sr
from training.common import prepared_dir, validation_names

REPO = pathlib.Path(__file__).resolve().parents[1]

LENGTHS = (32, 122)
"""Shortest and longest training window (frames, both keys included)."""
DATASET1_SHARE = 0.25


def load_feature_takes(names: set[str] | None = None, exclude: set[str] | None = None) -> list[dict]:
    """Prepared takes -> [{name, part, content, style, feats: (std (F-1, 6J), mirror (F-1, 6J))}]."""
    from training.prepare import load_prepared
    d = prepared_dir()
    takes = json.loads((d / "takes.json").read_text())
    keep = [t["name"] for t in takes if (names is None or t["name"] in names)
            and (exclude is None or t["name"] not in exclude)]
    out = []
    for t in load_prepared(d, keep):
        if not str(t["style"]):
            continue
        feats = tuple(sr.frame_features(t[f"{m}_local_rot"], t[f"{m}_world_pos"][:, 0]) for m in ("std", "mir"))
        out.append({"name": str(t["name"]), "part": str(t["part"]), "content": str(t["content"]),
                    "style": str(t["style"]), "feats": feats})
    return out


def build_model(n_in: int, width: int, dropout: float):
    """The recogniser network (torch); :class:`training.style_recogniser.StyleRecogniser` is its numpy twin."""
    import torch
    import torch.nn as nn

    class Net(nn.Module):
        def __init__(self):
            super().__init__()
            self.register_buffer("mean", torch.zeros(n_in))
            self.register_buffer("std", torch.ones(n_in))
            chans = [n_in] + [width] * len(sr.DILATIONS)
            self.convs = nn.ModuleList(nn.Conv1d(chans[i], chans[i + 1], sr.KERNEL, dilation=d)
                                       for i, d in enumerate(sr.DILATIONS))
            self.drop = nn.Dropout(dropout)
            self.heads = nn.ModuleDict({p.replace("-", "_"): nn.Linear(2 * width, len(s))
                                        for p, s in sr.PARTS.items()})

        def forward(self, x, part: str):
            """x (B, T', n_in) -> (B, S) logits of ``part``'s head."""
            x = ((x - self.mean) / self.std).transpose(1, 2)
            for c in self.convs:
                x = torch.nn.functional.elu(c(x))
            pooled = torch.cat([x.mean(2), x.std(2, unbiased=False)], 1)
            return self.heads[part.replace("-", "_")](self.drop(pooled))

    return Net()


class Sampler:
    """Random training windows: per batch one length, styles evenly within the part."""

    def __init__(self, takes: list[dict], seed: int):
        self.rng = np.random.default_rng(seed)
        self.by = {}
        for i, t in enumerate(takes):
            if t["style"] in sr.PARTS[t["part"]]:
                self.by.setdefault(t["part"], {}).setdefault(t["style"], []).append(i)
        self.takes = takes

    def batch(self, size: int, part: str, length: int) -> tuple[np.ndarray, np.ndarray]:
        """-> features (size, length - 1, 6J) float32, labels (size,) index into PARTS[part]."""
        styles = sr.PARTS[part]
        xs, ys, misses = [], [], 0
        while len(xs) < size:
            if misses > 100 * size:
                raise ValueError(f"train_style: too few {part} takes of {length} frames or more")
            s = int(self.rng.integers(len(styles)))
            cands = self.by.get(part, {}).get(styles[s], [])
            if not cands:
                misses += 1
                continue
            t = self.takes[cands[int(self.rng.integers(len(cands)))]]
            f = t["feats"][int(self.rng.integers(2))]
            if len(f) < length - 1:
                misses += 1
                continue
            o = int(self.rng.integers(len(f) - (length - 1) + 1))
            xs.append(f[o:o + length - 1])
            ys.append(s)
        return np.stack(xs), np.array(ys)


def capture_windows(takes: list[dict], length: int, stride: int) -> dict[str, list]:
    """Windows of ``length`` frames every ``stride`` frames of each take (standard side) ->
    {part: [(features (length-1, 6J), label index, take index), ...]}."""
    out: dict[str, list] = {}
    for i, t in enumerate(takes):
        if t["style"] not in sr.PARTS[t["part"]]:
            continue
        f = t["feats"][0]
        for o in range(0, len(f) - (length - 1) + 1, stride):
            out.setdefault(t["part"], []).append((f[o:o + length - 1], sr.PARTS[t["part"]].index(t["style"]), i))
    return out


def save(model, path: pathlib.Path, **meta) -> None:
    """Weights as float32 arrays (conv{i}.weight/bias, head.<part>.weight/bias, mean, std) + ``__meta__``."""
    sd = model.state_dict()
    arrays = {"mean": sd["mean"].numpy(), "std": sd["std"].numpy()}
    for i in range(len(sr.DILATIONS)):
        arrays[f"conv{i}.weight"] = sd[f"convs.{i}.weight"].numpy()
        arrays[f"conv{i}.bias"] = sd[f"convs.{i}.bias"].numpy()
    for p in sr.PARTS:
        arrays[f"head.{p}.weight"] = sd[f"heads.{p.replace('-', '_')}.weight"].numpy()
        arrays[f"head.{p}.bias"] = sd[f"heads.{p.replace('-', '_')}.bias"].numpy()
    info = {"parts": {k: list(v) for k, v in sr.PARTS.items()}, "kernel": sr.KERNEL,
            "dilations": list(sr.DILATIONS), **meta}
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez_compressed(tmp, __meta__=np.array(json.dumps(info, sort_keys=True)),
                        **{k: v.astype(np.float32) for k, v in arrays.items()})
    os.replace(tmp, path)


def train(a, takes: list[dict] | None = None, vtakes: list[dict] | None = None):
    """Train with the options ``a`` (:func:`parser`) on ``takes`` (default: the training split, from
    :func:`load_feature_takes`), rate on ``vtakes`` (default: the validation split), save to ``a.out``.
    Returns the torch model (eval mode)."""
    import torch
    torch.set_num_threads(a.threads)
    torch.manual_seed(a.seed)
    t0 = time.time()
    val = validation_names()
    if takes is None:
        takes = load_feature_takes(exclude=val)
    if any(t["name"] in val for t in takes):
        raise ValueError("train_style: a validation take is among the training takes")
    print(f"train_style: {len(takes)} training takes loaded in {time.time() - t0:.0f} s", flush=True)
    allf = np.concatenate([t["feats"][k] for t in takes for k in (0, 1)])
    model = build_model(allf.shape[1], a.width, a.dropout)
    model.mean.copy_(torch.from_numpy(allf.mean(0)))
    model.std.copy_(torch.from_numpy(np.maximum(allf.std(0), 1e-3)))
    del allf
    opt = torch.optim.AdamW(model.parameters(), lr=a.lr, weight_decay=a.weight_decay)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: 0.5 * (1 + np.cos(np.pi * min(s / a.steps, 1.0))))
    samp = Sampler(takes, a.seed)
    n1 = int(round(a.batch * DATASET1_SHARE))
    losses = []
    t1 = time.time()
    for step in range(1, a.steps + 1):
        length = int(samp.rng.integers(LENGTHS[0], LENGTHS[1] + 1))
        model.train()
        loss = 0.0
        for part, size in (("dataset-2", a.batch - n1), ("dataset-1", n1)):
            x, y = samp.batch(size, part, length)
            logits = model(torch.from_numpy(x), part)
            loss = loss + torch.nn.functional.cross_entropy(logits, torch.from_numpy(y)) * size / a.batch
        opt.zero_grad()
        loss.backward()
        opt.step()
        sched.step()
        losses.append(float(loss.detach()))
        if step % 200 == 0 or step == a.steps:
            print(f"train_style: step {step}/{a.steps} loss {np.mean(losses[-200:]):.3f} "
                  f"({time.time() - t1:.0f} s)", flush=True)
    model.eval()
    vtakes = load_feature_takes(names=val) if vtakes is None else vtakes
    acc = {}
    with torch.no_grad():
        for length in (32, 62, 122):
            for part, items in capture_windows(vtakes, length, 15).items():
                x = torch.from_numpy(np.stack([f for f, _, _ in items]))
                pred = model(x, part).argmax(1).numpy()
                y = np.array([lab for _, lab, _ in items])
                loco = np.array([vtakes[i]["content"] in sr.LOCOMOTION for _, _, i in items])
                e = {"all": float(np.mean(pred == y)), "windows": len(y),
                     "locomotion": float(np.mean(pred[loco] == y[loco])) if loco.any() else None}
                acc[f"{part}@{length}"] = e
                loco_text = "–" if e["locomotion"] is None else f"{100 * e['locomotion']:.1f} %"
                print(f"train_style: validation capture {part}, {length} frames: {len(y)} windows, "
                      f"right {100 * e['all']:.1f} %, locomotion {loco_text}", flush=True)
    save(model, a.out, steps=a.steps, batch=a.batch, lr=a.lr, width=a.width, dropout=a.dropout, seed=a.seed,
         weight_decay=a.weight_decay, threads=a.threads, lengths=list(LENGTHS), train_seconds=round(time.time() - t1),
         final_loss=float(np.mean(losses[-200:])), validation_capture=acc)
    print(f"train_style: wrote {a.out} ({a.out.stat().st_size / 1e3:.0f} kB)")
    return model


def parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--steps", type=int, default=2000)
    ap.add_argument("--batch", type=int, default=128)
    ap.add_argument("--lr", type=float, default=2e-3)
    ap.add_argument("--weight-decay", type=float, default=1e-2)
    ap.add_argument("--width", type=int, default=64)
    ap.add_argument("--dropout", type=float, default=0.3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--out", type=pathlib.Path, default=sr.ASSET)
    return ap


def main(argv=None) -> None:
    train(parser().parse_args(argv))


if __name__ == "__main__":
    main()
