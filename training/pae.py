"""Periodic Autoencoder (DeepPhase; docs/network.md §Periodic autoencoder) and its input features.

Input per frame: root-space joint velocities over a 2 s window,
``(3J channels, T = 61 frames)`` at 30 Hz, low-passed at 3.25 Hz.
Latent: C = 5 periodic channels with phase phi (cycles), frequency f (Hz),
amplitude A and offset b.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import torch
import torch.nn as nn

from model_runtime import quat
from model_runtime.features import PHASE_CHANNELS


@dataclasses.dataclass(frozen=True)
class PAEConfig:
    joints: int = 21
    channels: int = PHASE_CHANNELS
    window: int = 61            # frames (2 s at 30 Hz, inclusive)
    fps: float = 30.0
    cutoff_hz: float = 3.25

    @property
    def input_channels(self) -> int:
        return 3 * self.joints


# ---------------------------------------------------------------- input features (numpy)
def butter2_lowpass(cutoff: float, fps: float):
    """2nd-order Butterworth low-pass biquad coefficients (b, a) via the bilinear transform."""
    w = np.tan(np.pi * cutoff / fps)
    k = 1.0 / (1.0 + np.sqrt(2.0) * w + w * w)
    b = np.array([w * w * k, 2 * w * w * k, w * w * k])
    a = np.array([1.0, 2.0 * (w * w - 1.0) * k, (1.0 - np.sqrt(2.0) * w + w * w) * k])
    return b, a


def _lfilter(b, a, x):
    """Direct-form biquad along axis 0 of x (T, ...), initialised at the first sample's steady state."""
    y = np.empty_like(x)
    x1 = x2 = x[0]
    y1 = y2 = x[0] * (b.sum() / a.sum())
    for t in range(len(x)):
        yt = b[0] * x[t] + b[1] * x1 + b[2] * x2 - a[1] * y1 - a[2] * y2
        x2, x1 = x1, x[t]
        y2, y1 = y1, yt
        y[t] = yt
    return y


def filtfilt(x: np.ndarray, cutoff: float, fps: float) -> np.ndarray:
    """Zero-phase low-pass along axis 0 (forward then backward)."""
    b, a = butter2_lowpass(cutoff, fps)
    return _lfilter(b, a, _lfilter(b, a, x)[::-1])[::-1]


def root_space_velocities(world_pos, root_pos, root_rot, cfg: PAEConfig = PAEConfig()) -> np.ndarray:
    """(F,J,3), (F,3), (F,4) -> (F, 3J) low-passed velocities of root-relative joint positions."""
    local = quat.inv_rotate(root_rot[:, None], world_pos - root_pos[:, None])
    v = np.zeros_like(local)
    v[1:] = (local[1:] - local[:-1]) * cfg.fps
    v = v.reshape(len(v), -1)
    if len(v) > 3:
        v = filtfilt(v, cfg.cutoff_hz, cfg.fps)
    return v.astype(np.float32)


def windows(curves: np.ndarray, centres: np.ndarray, cfg: PAEConfig = PAEConfig()) -> np.ndarray:
    """curves (F, 3J), centre frames (N,) -> (N, 3J, T) windows with edge frames repeated."""
    h = cfg.window // 2
    idx = np.clip(centres[:, None] + np.arange(-h, h + 1)[None, :], 0, len(curves) - 1)
    return np.ascontiguousarray(curves[idx].transpose(0, 2, 1))


# ---------------------------------------------------------------- network
class LNTime(nn.Module):
    """Layer norm over the time axis per channel, affine per time step (the 33b1d99 variant)."""

    def __init__(self, steps: int):
        super().__init__()
        self.alpha = nn.Parameter(torch.ones(steps))
        self.beta = nn.Parameter(torch.zeros(steps))

    def forward(self, x):
        m = x.mean(-1, keepdim=True)
        s = x.var(-1, keepdim=True, unbiased=False)
        return (x - m) / torch.sqrt(s + 1e-5) * self.alpha + self.beta


class PAE(nn.Module):
    def __init__(self, cfg: PAEConfig = PAEConfig()):
        super().__init__()
        self.cfg = cfg
        T, C, D = cfg.window, cfg.channels, cfg.input_channels
        mid = D // 3
        pad = T // 2
        self.enc1 = nn.Conv1d(D, mid, T, padding=pad)
        self.norm1 = LNTime(T)
        self.enc2 = nn.Conv1d(mid, C, T, padding=pad)
        self.phase_fc = nn.ModuleList([nn.Linear(T, 2) for _ in range(C)])
        self.dec1 = nn.Conv1d(C, mid, T, padding=pad)
        self.norm2 = LNTime(T)
        self.dec2 = nn.Conv1d(mid, D, T, padding=pad)
        self.register_buffer("t", torch.linspace(-1.0, 1.0, T) * ((T - 1) / cfg.fps) / 2.0)
        freqs = torch.fft.rfftfreq(T, d=1.0 / cfg.fps)[1:]
        self.register_buffer("freqs", freqs)

    def encode(self, x):
        """x (B, 3J, T) -> latent curves (B, C, T) and (phi, f, A, b) each (B, C)."""
        y = self.enc2(nn.functional.elu(self.norm1(self.enc1(x))))
        spec = torch.fft.rfft(y, dim=-1)
        power = spec[..., 1:].abs() ** 2
        T = y.shape[-1]
        f = (power * self.freqs).sum(-1) / (power.sum(-1) + 1e-8)
        A = 2.0 * torch.sqrt(power.sum(-1) + 1e-12) / T
        b = spec[..., 0].real / T
        s = torch.stack([fc(y[:, c]) for c, fc in enumerate(self.phase_fc)], dim=1)  # (B, C, 2)
        phi = torch.atan2(s[..., 1], s[..., 0]) / (2 * np.pi)
        return y, phi, f, A, b

    def forward(self, x):
        y, phi, f, A, b = self.encode(x)
        lat = A[..., None] * torch.sin(2 * np.pi * (f[..., None] * self.t + phi[..., None])) + b[..., None]
        out = self.dec2(nn.functional.elu(self.norm2(self.dec1(lat))))
        return out, (phi, f, A, b)


# ---------------------------------------------------------------- weights file
def save_weights(state_dict: dict, path, cfg: PAEConfig = PAEConfig(), **meta) -> None:
    """State dict -> ``.npz`` of float32 arrays plus a ``__meta__`` JSON (config and ``meta``)."""
    import json
    import os
    import pathlib
    path = pathlib.Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    arrays = {k: v.detach().cpu().numpy() for k, v in state_dict.items()}
    info = json.dumps({"config": dataclasses.asdict(cfg), **meta}, sort_keys=True, default=str)
    tmp = path.with_name(path.name + ".tmp.npz")
    np.savez_compressed(tmp, __meta__=np.array(info), **arrays)
    os.replace(tmp, path)


def load_weights(path) -> tuple[PAE, dict]:
    """A trained PAE (in eval mode) from a ``.npz`` of :func:`save_weights` or a ``train_pae`` checkpoint
    (``.pt``) -> (model, meta)."""
    import json
    import pathlib
    path = pathlib.Path(path)
    if path.suffix == ".npz":
        with np.load(path) as z:
            meta = json.loads(str(z["__meta__"]))
            state = {k: torch.from_numpy(z[k]) for k in z.files if k != "__meta__"}
    else:
        st = torch.load(path, weights_only=True)
        meta = {"config": st["config"], "history": st["history"], "args": st["args"]}
        state = st["model"]
    model = PAE(PAEConfig(**meta["config"]))
    model.load_state_dict(state)
    model.eval()
    return model, meta
