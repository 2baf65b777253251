"""The style recogniser: a measuring instrument that says which style a motion reads as (numpy only).

It is not part of the extension: nothing in ``model_runtime`` or ``phasebetween_addon`` imports it.
The evaluation (``tools/style_report.py``) and the tests ask it whether an in-between reads as the
style that was asked for. Training: :mod:`training.train_style` (torch); weights:
``training/assets/style_recogniser.npz``; docs/evaluation.md §Style accuracy.

Input: a window of T >= ``MIN_FRAMES`` frames of canonical motion, local_rot (T, J, 4) and hips_pos
(T, 3) at 30 Hz. Per frame t = 1..T-1 (:func:`frame_features`, each frame from frames t-1 and t only,
so a crop of a take's features equals the features of the crop): in the frame's root (the Hips on
the floor, facing from the hip and shoulder lines, ``motion.raw_facing``) the joints' positions
relative to the root (J x 3) and the change of those relative positions per second (J x 3, the
PAE's root-space velocities without its low-pass). Network (:func:`forward`): z-score, three
valid Conv1d layers (k = 5, dilations 1, 2, 2, ELU) over time, mean and standard deviation over
time, one linear layer per dataset part to that part's styles (dataset-2: its 7 styles; dataset-1:
all 15 canonical styles, its labels mapped as in ``model_runtime.styles``).
"""
from __future__ import annotations

import json
import pathlib

import numpy as np

from model_runtime import motion, quat
from model_runtime.kinematics import yaw_to_local
from model_runtime.skeleton import FPS, HIPS, SKELETON
from model_runtime.styles import STYLES

ASSET = pathlib.Path(__file__).resolve().parent / "assets" / "style_recogniser.npz"
PARTS: dict[str, tuple[str, ...]] = {
    "dataset-2": STYLES[:7],
    "dataset-1": STYLES,
}
"""Styles each dataset part is labelled with, in head order (canonical names)."""
KERNEL = 5
DILATIONS = (1, 2, 2)
MIN_FRAMES = 2 + sum((KERNEL - 1) * d for d in DILATIONS)
"""Shortest window (frames) the network accepts: one frame for the first difference + the receptive field."""
LOCOMOTION = {"walk", "run", "walk-turn-left", "walk-turn-right", "dash", "walk-back", "walk-left", "walk-right"}
"""Content labels that count as locomotion (dataset-2: walk, run, the two turns)."""


def frame_features(local_rot: np.ndarray, hips_pos: np.ndarray) -> np.ndarray:
    """(T, J, 4), (T, 3) canonical motion at 30 Hz -> (T - 1, 6 J) float32 per-frame features of frames 1..T-1."""
    wp = quat.fk(np.asarray(local_rot, np.float64), np.asarray(hips_pos, np.float64),
                 SKELETON.offsets, SKELETON.parents)[0]
    f = motion.raw_facing(wp)                                    # (T, 3)
    root = wp[:, HIPS] * np.array([1.0, 0.0, 1.0])
    rel = wp - root[:, None]                                     # (T, J, 3) world axes
    fb = np.broadcast_to(f[:, None], rel.shape)
    pos = yaw_to_local(fb, rel)[1:]
    vel = yaw_to_local(fb[1:], rel[1:] - rel[:-1]) * FPS
    T = len(wp) - 1
    return np.concatenate([pos.reshape(T, -1), vel.reshape(T, -1)], axis=1).astype(np.float32)


def _elu(x):
    return np.where(x > 0, x, np.expm1(np.minimum(x, 0.0)))


def _conv1d(x, w, b, dilation):
    """Valid 1-D convolution: x (B, T, Cin), w (Cout, Cin, K), b (Cout,) -> (B, T - (K-1) d, Cout)."""
    K = w.shape[2]
    T = x.shape[1] - (K - 1) * dilation
    out = np.broadcast_to(b, (x.shape[0], T, w.shape[0])).copy()
    for k in range(K):
        out += x[:, k * dilation:k * dilation + T] @ w[:, :, k].T
    return out


class StyleRecogniser:
    """The committed recogniser's numpy forward pass. weights: dict of arrays (:func:`load`)."""

    def __init__(self, weights: dict[str, np.ndarray], meta: dict):
        self.w = {k: np.asarray(v, np.float64) for k, v in weights.items()}
        self.meta = meta

    def logits(self, feats: np.ndarray, part: str) -> np.ndarray:
        """(B, T', 6J) frame features (:func:`frame_features`, T' >= MIN_FRAMES - 1) -> (B, S) logits over
        ``PARTS[part]``."""
        w = self.w
        x = (np.asarray(feats, np.float64) - w["mean"]) / w["std"]
        for i, d in enumerate(DILATIONS):
            x = _elu(_conv1d(x, w[f"conv{i}.weight"], w[f"conv{i}.bias"], d))
        pooled = np.concatenate([x.mean(axis=1), x.std(axis=1)], axis=1)
        return pooled @ w[f"head.{part}.weight"].T + w[f"head.{part}.bias"]

    def predict(self, local_rot: np.ndarray, hips_pos: np.ndarray, part: str) -> np.ndarray:
        """Windows (B, T, J, 4), (B, T, 3) of one part -> (B,) index into ``PARTS[part]`` of the style recognised."""
        feats = np.stack([frame_features(q, p) for q, p in zip(local_rot, hips_pos, strict=False)])
        return np.argmax(self.logits(feats, part), axis=1)

    def predict_names(self, local_rot, hips_pos, part: str) -> list[str]:
        return [PARTS[part][i] for i in self.predict(local_rot, hips_pos, part)]


def load(path: str | pathlib.Path = ASSET) -> StyleRecogniser:
    """The recogniser from a ``.npz`` written by :func:`training.train_style.save` (meta in ``__meta__``)."""
    with np.load(path) as z:
        meta = json.loads(str(z["__meta__"]))
        weights = {k: z[k] for k in z.files if k != "__meta__"}
    if meta.get("parts") != {k: list(v) for k, v in PARTS.items()}:
        raise ValueError(f"{path}: trained for other styles than model_runtime.styles ({meta.get('parts')})")
    return StyleRecogniser(weights, meta)
