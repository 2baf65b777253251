"""L2P normalisation statistics from the training split, computed once and stored beside this file.

    python evaluation/normalisation.py [--out PATH]    # (re)compute from the training takes

The statistics (LaFAN1 rule: per-coordinate mean and std of the canonical global
joint positions over windows of 50 frames, stride 20) come from every take of the training
data that is NOT listed in ``training/validation_split.txt``. The data folder comes from
``training.data_access.dataset_root()`` (no torch is imported).
"""
from __future__ import annotations

import os
import sys
from pathlib import Path

from evaluation.metrics import NormStats, compute_norm_stats
from evaluation.data import take_from_bvh
from evaluation.progress import Progress

DEFAULT_PATH = Path(__file__).resolve().with_name("norm_stats.json")


def validation_names() -> set[str]:
    """Take names of the validation split (``training/validation_split.txt``)."""
    from training.common import validation_names as names
    return names()


def validation_folder() -> Path:
    """The folder holding the training data (``training.data_access.dataset_root()``)."""
    from training.data_access import dataset_root
    return dataset_root()


def training_split_files() -> list[Path]:
    """BVH files of every training take that is not in the validation split."""
    from training.data_access import dataset_root, list_takes
    val = validation_names()
    return [t.path for t in list_takes(dataset_root()) if t.name not in val]


def compute_training_stats(quiet: bool = False) -> NormStats:
    """NormStats over the training split (reads every training BVH; about a minute of CPU)."""
    files = training_split_files()
    prog = Progress(len(files), prefix="norm-stats", unit="takes", quiet=quiet)

    def motions():
        for i, path in enumerate(files):
            take = take_from_bvh(path)
            prog.update(i + 1, f"{take.name}")
            yield take.local_rot, take.hips_pos

    stats = compute_norm_stats(motions())
    prog.finish()
    return stats


def load_norm_stats(path: str | os.PathLike | None = None, quiet: bool = False) -> NormStats:
    """The given statistics file, else the stored default; computes and stores the default if it is missing."""
    if path is not None:
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(f"normalisation statistics {path} not found; "
                                    "omit --norm-stats to use the stored training-split statistics")
        return NormStats.load(path)
    if not DEFAULT_PATH.is_file():
        if not quiet:
            print(f"evaluate: computing L2P statistics from the training split into {DEFAULT_PATH.name} (once)",
                  file=sys.stderr)
        compute_training_stats(quiet).save(DEFAULT_PATH)
    return NormStats.load(DEFAULT_PATH)


def main(argv=None) -> int:
    import argparse
    ap = argparse.ArgumentParser(description="Compute the L2P normalisation statistics from the training split.")
    ap.add_argument("--out", type=Path, default=DEFAULT_PATH)
    a = ap.parse_args(argv)
    stats = compute_training_stats()
    stats.save(a.out)
    print(f"wrote {a.out}: {stats.n_windows} windows, mean std {stats.std.mean():.4f} m")
    return 0


if __name__ == "__main__":
    sys.exit(main())
