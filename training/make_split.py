"""Make the fixed validation split by whole takes (about 10 %, stratified by part, content and style).

    python -m training.make_split [--data DIR] [--fraction 0.1] [--seed 23456]

Writes ``training/validation_split.txt`` (one take name per line). The released
model was trained with the committed file: do not regenerate it casually.
"""
from __future__ import annotations

import argparse
import collections
import pathlib

import numpy as np

from training.common import SPLIT_FILE
from training.prepare import find_takes


def make_split(takes: list[dict], fraction: float = 0.1, seed: int = 23456) -> list[str]:
    """Per (part, content, style) group pick round(fraction * n) takes (at least 1 where n >= 5).

    Groups too small to give a take (dataset-1 has one take per content and style) are pooled
    by (part, content) and sampled the same way, so every part is represented.
    """
    rng = np.random.default_rng(seed)
    groups = collections.defaultdict(list)
    for t in takes:
        groups[(t["part"], t["content"], t["style"])].append(t["name"])
    chosen, pooled = [], collections.defaultdict(list)
    for key in sorted(groups):
        names = sorted(groups[key])
        k = int(round(fraction * len(names)))
        if k == 0 and len(names) >= 5:
            k = 1
        if k:
            chosen += list(rng.choice(names, size=k, replace=False))
        else:
            pooled[key[:2]] += names
    for key in sorted(pooled):
        names = sorted(pooled[key])
        k = int(round(fraction * len(names)))
        chosen += list(rng.choice(names, size=k, replace=False)) if k else []
    return sorted(str(n) for n in chosen)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=pathlib.Path, default=None)
    ap.add_argument("--fraction", type=float, default=0.1)
    ap.add_argument("--seed", type=int, default=23456)
    a = ap.parse_args(argv)
    if a.data is None:
        from training.data_access import dataset_root
        a.data = dataset_root()
    names = make_split(find_takes(a.data), a.fraction, a.seed)
    SPLIT_FILE.write_text("# validation takes (whole takes); made by `python -m training.make_split`; frozen\n"
                          + "\n".join(names) + "\n")
    print(f"{len(names)} validation takes -> {SPLIT_FILE}")


if __name__ == "__main__":
    main()
