"""Prepare the training data: BVH takes -> cached per-take canonical arrays.

    python -m training.prepare                 # the shipped run: 2792 takes in 26 s on 2 CPU cores
    python -m training.prepare [--data DIR] [--out DIR] [--workers 2]

For every take (and its mirror) writes ``<out>/<take>.npz`` with the arrays of
:class:`model_runtime.motion.Motion` (prefixed ``std_`` and ``mir_``) plus the
take's labels.  ``--data`` defaults to :func:`training.data_access.dataset_root`,
``--out`` to ``.cache/prepared/<fingerprint>`` in the repository.  Takes already
prepared with the same code fingerprint are skipped, so the step resumes.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import multiprocessing as mp
import os
import pathlib
import time

import numpy as np

from model_runtime import motion
from model_runtime.skeleton import SKELETON
from model_runtime.styles import canonical_style
from training import bvh

REPO = pathlib.Path(__file__).resolve().parents[1]

PREPARE_VERSION = 1


def code_fingerprint() -> str:
    """Changes whenever the code that defines the prepared arrays changes."""
    h = hashlib.sha256()
    for mod in (bvh, motion):
        h.update(pathlib.Path(mod.__file__).read_bytes())
    h.update(json.dumps(SKELETON.as_dict(), sort_keys=True).encode())
    h.update(str(PREPARE_VERSION).encode())
    return h.hexdigest()[:12]


def default_out() -> pathlib.Path:
    return REPO / ".cache" / "prepared" / code_fingerprint()


def find_takes(root: pathlib.Path) -> list[dict]:
    """Every ``*.bvh`` under root with its labels (from the sibling .json and cfg/ label files)."""
    takes = []
    for path in sorted(root.rglob("*.bvh")):
        labels = {"content": "", "style": ""}
        js = path.with_suffix(".json")
        cfg = path.parent / "cfg"
        if js.exists() and cfg.exists():
            lab = json.loads(js.read_text())
            contents = (cfg / "content_label.txt").read_text().split()
            styles = (cfg / "style_label.txt").read_text().split()
            prefix = path.parent.name + "_"
            labels["content"] = contents[lab["content"]].removeprefix(prefix)
            labels["style"] = styles[lab["style"]].removeprefix(prefix)
        takes.append({"name": path.stem, "path": str(path), "part": path.parent.name, **labels})
    return takes


def prepare_take(take: dict, out_dir: pathlib.Path) -> str:
    out = out_dir / f"{take['name']}.npz"
    if out.exists():
        return "skip"
    m = motion.from_bvh(bvh.read_bvh(take["path"]))
    mm = motion.mirror(m)
    arrays = {}
    for prefix, mo in (("std_", m), ("mir_", mm)):
        for k, v in mo.arrays().items():
            arrays[prefix + k] = v.astype(np.float32)
    style = canonical_style(take["style"]) if take["style"] else ""
    tmp = out.with_suffix(".tmp.npz")
    np.savez(tmp, **arrays, name=take["name"], part=take["part"], content=take["content"], style=style,
             fps=np.float32(m.fps))
    os.replace(tmp, out)
    return "done"


def _work(args):
    take, out_dir = args
    return prepare_take(take, out_dir)


class _InProcess:
    """Stand-in for a Pool with ``workers <= 1``: runs the jobs in this process."""

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False

    def imap_unordered(self, fn, jobs, chunksize=1):
        return map(fn, jobs)


def prepare(data: pathlib.Path, out: pathlib.Path, workers: int = 2) -> pathlib.Path:
    out.mkdir(parents=True, exist_ok=True)
    takes = find_takes(data)
    if not takes:
        raise SystemExit(f"no BVH files under {data}")
    (out / "takes.json").write_text(json.dumps(takes, indent=0))
    t0 = time.time()
    jobs = [(t, out) for t in takes]
    with mp.Pool(workers) if workers > 1 else _InProcess() as pool:
        for i, _ in enumerate(pool.imap_unordered(_work, jobs, chunksize=8), 1):
            if i % 100 == 0 or i == len(jobs):
                el = time.time() - t0
                eta = el / i * (len(jobs) - i)
                print(f"prepare: {i}/{len(jobs)} takes, {el:.0f} s elapsed, ETA {eta:.0f} s", flush=True)
    (out / "DONE").write_text(code_fingerprint())
    return out


def load_prepared(out: pathlib.Path, names: list[str] | None = None) -> list[dict]:
    """Load prepared takes -> list of dicts of arrays (np.load'ed, fully in memory)."""
    takes = json.loads((out / "takes.json").read_text())
    if names is not None:
        keep = set(names)
        takes = [t for t in takes if t["name"] in keep]
    res = []
    for t in takes:
        with np.load(out / f"{t['name']}.npz") as z:
            res.append({k: z[k] for k in z.files})
    return res


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", type=pathlib.Path, default=None)
    ap.add_argument("--out", type=pathlib.Path, default=None)
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args(argv)
    if a.data is None:
        from training.data_access import dataset_root
        a.data = dataset_root()
    out = prepare(a.data, a.out or default_out(), a.workers)
    print(out)


if __name__ == "__main__":
    main()
