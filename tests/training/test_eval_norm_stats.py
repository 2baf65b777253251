"""The committed L2P statistics (evaluation/norm_stats.json) come from exactly the training split."""
from __future__ import annotations

import re

import numpy as np

from evaluation.metrics import NormStats, canonicalize_window, window_starts
from evaluation import data, normalisation


def header_frames(path) -> int:
    with open(path, encoding="utf-8", errors="replace") as fh:
        for line in fh:
            m = re.match(r"\s*Frames:\s*(\d+)", line)
            if m:
                return int(m.group(1))
    raise AssertionError(f"{path}: no Frames line")


def test_stats_cover_every_training_window_and_no_validation_take():
    stats = NormStats.load(normalisation.DEFAULT_PATH)
    files = normalisation.training_split_files()
    assert not {p.stem for p in files} & normalisation.validation_names()
    expected = sum(len(window_starts(header_frames(p), stats.window, stats.stride)) for p in files)
    assert stats.n_windows == expected


def test_stats_are_plausible_for_one_training_take():
    """The windows of one training take lie within a few standard deviations of the stored mean."""
    stats = NormStats.load(normalisation.DEFAULT_PATH)
    take = data.take_from_bvh(normalisation.training_split_files()[0])
    idx = np.asarray(window_starts(take.n_frames, 50, 20))[:, None] + np.arange(50)
    pos = canonicalize_window(take.local_rot[idx], take.hips_pos[idx]).world_pos.reshape(-1, stats.mean.size)
    z = np.abs(pos - stats.mean) / stats.std
    assert np.median(z) < 2.0
