"""The style recogniser (training/style_recogniser.py, training/train_style.py): its features, its numpy
forward pass against torch, and the committed recogniser's accuracy on the validation split's capture."""
from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from training import style_recogniser as sr
from training import train_style
from training.common import prepared_dir, validation_names
from training.prepare import load_prepared

CAPTURE_WINDOW = 62
"""Frames of the rated windows: a 60-frame gap with its two keys, about 2 s."""


@pytest.fixture(scope="module", autouse=True)
def prepared():
    """The whole training data prepared (training/prepare.py), as the recogniser's training reads it; a fresh
    checkout prepares it here (about 2 min)."""
    from training.data_access import dataset_root
    from training.prepare import default_out, prepare
    if not (default_out() / "DONE").exists():
        prepare(dataset_root(), default_out(), workers=2)
    return prepared_dir()


@pytest.fixture(scope="module")
def val_takes(prepared):
    return train_style.load_feature_takes(names=validation_names())


def test_features_of_a_crop_are_the_crop_of_the_features():
    take, = load_prepared(prepared_dir(), ["dataset-2_walk_normal_008"])
    q, p = take["std_local_rot"], take["std_world_pos"][:, 0]
    whole = sr.frame_features(q, p)
    assert whole.shape == (len(q) - 1, 6 * q.shape[1])
    np.testing.assert_allclose(sr.frame_features(q[40:102], p[40:102]), whole[40:101], atol=1e-5)
    moved = p + np.array([3.0, 0.0, -2.0])        # the features do not depend on where the walk happens
    np.testing.assert_allclose(sr.frame_features(q, moved), whole, atol=1e-4)


def test_a_short_training_run_writes_a_recogniser_whose_numpy_pass_equals_torch(tmp_path, val_takes):
    """Toy size: two training takes per dataset-2 style and some dataset-1 ones, 30 steps; the saved .npz
    gives the torch model's logits (within 1e-4) on validation windows through the numpy forward pass."""
    val = validation_names()
    names = {}
    for t in json.loads((prepared_dir() / "takes.json").read_text()):
        if t["name"] not in val and len(names.setdefault((t["part"], t["style"]), [])) < 2:
            names[(t["part"], t["style"])].append(t["name"])
    takes = train_style.load_feature_takes(names={n for v in names.values() for n in v})
    a = train_style.parser().parse_args(["--steps", "30", "--batch", "32", "--out", str(tmp_path / "toy.npz")])
    model = train_style.train(a, takes=takes, vtakes=val_takes[:40] + [t for t in val_takes if
                                                                        t["part"] == "dataset-1"])
    rec = sr.load(tmp_path / "toy.npz")
    for part in sr.PARTS:
        items = train_style.capture_windows([t for t in val_takes if t["part"] == part], CAPTURE_WINDOW, 40)[part]
        x = np.stack([f for f, _, _ in items[:16]])
        with torch.no_grad():
            want = model(torch.from_numpy(x), part).numpy()
        np.testing.assert_allclose(rec.logits(x, part), want, atol=1e-4)


def test_the_committed_recogniser_reads_the_validation_capture(val_takes):
    """Issue target: right on at least 80 % of 2 s windows of the validation split's dataset-2 locomotion
    (its 7 styles, chance 14 %); every style is recognised on most of its own windows."""
    rec = sr.load()
    items = train_style.capture_windows(val_takes, CAPTURE_WINDOW, 15)["dataset-2"]
    loco = [(f, y) for f, y, i in items if val_takes[i]["content"] in sr.LOCOMOTION]
    x, y = np.stack([f for f, _ in loco]), np.array([y for _, y in loco])
    pred = np.concatenate([np.argmax(rec.logits(x[k:k + 256], "dataset-2"), 1) for k in range(0, len(x), 256)])
    per_style = {s: float(np.mean(pred[y == i] == i)) for i, s in enumerate(sr.PARTS["dataset-2"])}
    print(f"\n{len(y)} windows, right {100 * np.mean(pred == y):.1f} %; " +
          ", ".join(f"{s} {100 * v:.0f} %" for s, v in per_style.items()))
    assert np.mean(pred == y) >= 0.8
    assert min(per_style.values()) > 0.5
