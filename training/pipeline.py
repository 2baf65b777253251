"""Run the whole training pipeline in order; every step resumes where it stopped.

The recipe of each training stage is its file in ``training/recipes/`` (``pae``, ``moe``, ``moe_ft``,
``phase_init``; see training/recipe.py): the pipeline passes each script the settings of its stage's
file that differ from the script's defaults, plus the epochs and samples, which its options below
override.

    python -m training.pipeline                  # prepare -> PAE + phases -> MoE -> fine-tune -> ONNX
                                                 #   -> phase initializer -> int8 gate -> shipped model
    python -m training.pipeline --ablation       # also the no-phase ablation at the same budget (runs/moe_nophase*)
    python -m training.pipeline --dry-run        # print the commands only

Steps (each its own process, so memory is returned between them):

1. ``python -m training.prepare``                 BVH -> ``.cache/prepared/<fingerprint>/`` (skips done takes)
2. ``python -m training.train_pae --epochs 8 --samples 50000``
                                                  -> ``runs/pae/`` + ``.cache/phases/<run-id>/`` (resumes; skipped
                                                  when ``runs/pae/final.json`` holds a finished run of these settings)
3. ``python -m training.train_moe --epochs 14 --samples 500000 --threads 2``   -> ``runs/moe/`` (resumes)
4. ``python -m training.train_moe --run moe_ft --init-from runs/moe/checkpoint.pt --epochs 10 --samples 500000
   --lr 2.5e-4 --seed 34567 --fresh-share 0.25 --phaseless-history 0.2 --threads 2``
                                                  -> ``runs/moe_ft/`` (resumes): fine-tuning with the phases as
                                                  the runtime has them (zero at a gap's start; see
                                                  ``training/samples.py``)
5. ``python -m training.export_onnx --run moe_ft`` -> ``phasebetween_addon/models/float32/phasebetween.onnx``
6. ``python -m training.phase_init --epochs 6 --samples 400000 --threads 2``
                                                  -> ``runs/phase_init/`` (resumes) and
                                                  ``phasebetween_addon/models/phase_init.onnx``: the starting
                                                  phases of a gap, predicted from its keys
7. ``python tools/int8_gate.py --ship``             quantizes the float32 model (``training.quantize``), compares
                                                  the two (-> ``docs/int8_gate.json``) and ships the int8 model
                                                  if it passed, else the float32 one, as
                                                  ``phasebetween_addon/models/phasebetween.onnx`` with its card

With ``--ablation``, after step 4 and with the same settings, the no-phase ablation (gating input zeroed)
gets the shipped model's whole budget, base run and fine-tuning, and is exported where
``tools/evaluate.py`` looks for it:

4b. ``python -m training.train_moe --zero-phase --epochs 14 --samples 500000 --threads 2`` -> ``runs/moe_nophase/``
4c. ``python -m training.train_moe --zero-phase --run moe_nophase_ft --init-from runs/moe_nophase/checkpoint.pt``
    + step 4's fine-tuning settings -> ``runs/moe_nophase_ft/``
4d. ``python -m training.export_onnx --run moe_nophase_ft --out runs/moe_nophase/nophase.onnx``

Interrupt it at any time and run the same command again.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time

from training import recipe
from training.common import REPO, RUNS

FINE_TUNE_RUN = "moe_ft"
ABLATION_RUN, ABLATION_FINE_TUNE_RUN = "moe_nophase", "moe_nophase_ft"
ABLATION_MODEL = "runs/moe_nophase/nophase.onnx"       # tools/evaluate.py's NO_PHASE_DEFAULT


def pae_finished(epochs: int, samples: int) -> bool:
    """True if runs/pae/final.json records a finished PAE run with these settings (its phases may still be missing)."""
    path = RUNS / "pae" / "final.json"
    if not path.exists():
        return False
    args = json.loads(path.read_text()).get("args", {})
    return args.get("epochs") == epochs and args.get("samples") == samples


def commands(a) -> list[list[str]]:
    py = [sys.executable, "-m"]
    threads = ["--threads", str(a.threads)]
    prep = py + ["training.prepare", "--workers", str(a.threads)] + (["--data", str(a.data)] if a.data else [])
    pae = py + ["training.train_pae"] + recipe.flags("pae", epochs=a.pae_epochs, samples=a.pae_samples) + threads
    if pae_finished(a.pae_epochs, a.pae_samples):
        pae.append("--extract-only")
    moe = recipe.flags("moe", epochs=a.epochs, samples=a.samples or recipe.load("moe")["samples"]) + threads
    ft_settings = recipe.flags("moe_ft", epochs=a.ft_epochs, samples=a.samples or recipe.load("moe_ft")["samples"],
                               init_from=None) + threads
    fine_tune = ["--run", FINE_TUNE_RUN, "--init-from", recipe.load("moe_ft")["init_from"]] + ft_settings
    steps = [prep, pae, py + ["training.train_moe"] + moe, py + ["training.train_moe"] + fine_tune]
    if a.ablation:      # the same budget as the shipped model: base run + fine-tuning, gating input zeroed
        steps += [py + ["training.train_moe", "--zero-phase"] + moe,
                  py + ["training.train_moe", "--zero-phase", "--run", ABLATION_FINE_TUNE_RUN, "--init-from",
                        f"runs/{ABLATION_RUN}/checkpoint.pt"] + ft_settings]
        if not a.skip_export:
            steps.append(py + ["training.export_onnx", "--run", ABLATION_FINE_TUNE_RUN, "--out", ABLATION_MODEL])
    init = py + ["training.phase_init"] + recipe.flags("phase_init") + threads
    if a.skip_export:
        steps.append(init + ["--no-export"])
    else:
        steps += [py + ["training.export_onnx", "--run", FINE_TUNE_RUN], init,
                  [sys.executable, "tools/int8_gate.py", "--ship"]]
    return steps


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data", default=None, help="dataset folder (default: training.data_access.dataset_root())")
    pae, moe, ft = recipe.load("pae"), recipe.load("moe"), recipe.load("moe_ft")
    ap.add_argument("--pae-epochs", type=int, default=pae["epochs"])
    ap.add_argument("--pae-samples", type=int, default=pae["samples"])
    ap.add_argument("--epochs", type=int, default=moe["epochs"], help="epochs of the base run")
    ap.add_argument("--samples", type=int, default=None,
                    help="samples per epoch of the base run and the fine-tuning (default: their recipes')")
    ap.add_argument("--ft-epochs", type=int, default=ft["epochs"], help="epochs of the fine-tuning run")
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
