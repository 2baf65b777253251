"""Run the whole training pipeline in order; every step resumes where it stopped.

    python -m training.pipeline                  # prepare -> PAE + phases -> MoE -> ONNX (the shipped recipe)
    python -m training.pipeline --ablation       # also the no-phase ablation (runs/moe_nophase)
    python -m training.pipeline --dry-run        # print the commands only

Steps (each its own process, so memory is returned between them):

1. ``python -m training.prepare``                 BVH -> ``.cache/prepared/<fingerprint>/`` (skips done takes)
2. ``python -m training.train_pae --epochs 8 --samples 50000``
                                                  -> ``runs/pae/`` + ``.cache/phases/<run-id>/`` (resumes; skipped
                                                  when ``runs/pae/final.json`` holds a finished run of these settings)
3. ``python -m training.train_moe --epochs 14 --samples 500000 --threads 2``   -> ``runs/moe/`` (resumes)
4. ``python -m training.export_onnx``             -> ``phasebetween_addon/models/phasebetween.onnx``

Interrupt it at any time and run the same command again.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

from training.common import REPO, RUNS


def pae_finished(epochs: int, samples: int) -> bool:
    """True if runs/pae/final.json records a finished PAE run with these settings (its phases may still be missing)."""
    path = RUNS / "pae" / "final.json"
    if not path.exists():
        return False
    args = json.loads(path.read_text()).get("args", {})
    return args.get("epochs") == epochs and args.get("samples") == samples


def commands(a) -> list[list[str]]:
    py = [sys.executable, "-m"]
    prep = py + ["training.prepare", "--workers", str(a.threads)] + (["--data", str(a.data)] if a.data else [])
    pae = py + ["training.train_pae", "--epochs", str(a.pae_epochs), "--samples", str(a.pae_samples),
                "--threads", str(a.threads)]
    if pae_finished(a.pae_epochs, a.pae_samples):
        pae.append("--extract-only")
    moe = ["--epochs", str(a.epochs), "--samples", str(a.samples), "--threads", str(a.threads)]
    steps = [prep, pae, py + ["training.train_moe"] + moe]
    if a.ablation:
        steps.append(py + ["training.train_moe", "--zero-phase"] + moe)
    if not a.skip_export:
        steps.append(py + ["training.export_onnx"])
    return steps


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default=None, help="dataset folder (default: training.data_access.dataset_root())")
    ap.add_argument("--pae-epochs", type=int, default=8)
    ap.add_argument("--pae-samples", type=int, default=50_000)
    ap.add_argument("--epochs", type=int, default=14)
    ap.add_argument("--samples", type=int, default=500_000)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--ablation", action="store_true", help="also train the no-phase ablation")
    ap.add_argument("--skip-export", action="store_true")
    ap.add_argument("--dry-run", action="store_true", help="print the commands and exit")
    a = ap.parse_args(argv)
    for cmd in commands(a):
        shown = " ".join(["python"] + cmd[1:])
        print(f"pipeline: {shown}", flush=True)
        if a.dry_run:
            continue
        t0 = time.time()
        rc = subprocess.run(cmd, cwd=REPO).returncode
        if rc != 0:
            print(f"pipeline: step failed (exit status {rc}); fix it and rerun: finished steps are skipped",
                  file=sys.stderr)
            return rc
        print(f"pipeline: step done in {time.time() - t0:.0f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
