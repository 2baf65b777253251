"""Shared helpers of the training scripts: paths, splits, checkpoints, progress."""
from __future__ import annotations

import json
import os
import pathlib
import time

import numpy as np

REPO = pathlib.Path(__file__).resolve().parents[1]
RUNS = REPO / "runs"
SPLIT_FILE = REPO / "training" / "validation_split.txt"


def validation_names() -> set[str]:
    if not SPLIT_FILE.exists():
        raise SystemExit(f"missing {SPLIT_FILE.relative_to(REPO)}: run `python -m training.make_split` first")
    return {ln.strip() for ln in SPLIT_FILE.read_text().splitlines() if ln.strip() and not ln.startswith("#")}


def prepared_dir() -> pathlib.Path:
    from training.prepare import default_out
    d = default_out()
    if not (d / "DONE").exists():
        raise SystemExit(f"prepared data missing at {d}: run `python -m training.prepare` first")
    return d


def split_takes(takes: list[dict]) -> tuple[list[dict], list[dict]]:
    val = validation_names()
    return [t for t in takes if str(t["name"]) not in val], [t for t in takes if str(t["name"]) in val]


def save_checkpoint(path: pathlib.Path, state: dict) -> None:
    import torch
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(".tmp")
    torch.save(state, tmp)
    os.replace(tmp, path)


class Progress:
    """Prints 'label: i/n ... ETA' lines at most every `every` seconds."""

    def __init__(self, label: str, total: int, every: float = 10.0):
        self.label, self.total, self.every = label, total, every
        self.t0 = time.time()
        self.last = 0.0

    def update(self, i: int, extra: str = "", force: bool = False) -> None:
        now = time.time()
        if not force and now - self.last < self.every and i < self.total:
            return
        self.last = now
        el = now - self.t0
        eta = el / max(i, 1) * (self.total - i)
        print(f"{self.label}: {i}/{self.total} {extra} | {el:.0f} s elapsed, ETA {eta:.0f} s", flush=True)


def write_json(path: pathlib.Path, obj) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(obj, indent=2, sort_keys=True, default=lambda o: np.asarray(o).tolist()))
