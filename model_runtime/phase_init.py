"""Starting phases for a gap: the phase initializer graph and the phase buffer it fills.

The in-betweener's gating network reads 13 phase keys x 5 channels around the fed
frame. At a gap's first step there is no motion to extract them from, so a small
second graph (``models/phase_init.onnx``, trained by ``training/phase_init.py`` on
the periodic autoencoder's phases) predicts them from the in-betweener's own
input at that step: start pose (and history when given), target pose, time to
target and style. Without that file the buffer starts at zero (amplitude 0), as
models trained for it expect.

Phase buffer layout (rollout.py): (B, 61, C, 4) samples of frames -30..+30 around
the fed frame, each (u_x, u_y, A, F) with u = (sin, cos) of 2 pi phi, A the
amplitude and F the frequency in Hz; keys are every 5th sample.
"""
from __future__ import annotations

import os
import pathlib

import numpy as np

from . import contract, features, phase
from .errors import ModelError
from .session import import_onnxruntime, session_options

FILE = "phase_init.onnx"
ROLE = "phase_init"
KEY_ROLE = "phasebetween.role"
OUTPUT_NAME = "P"
SAMPLES = (features.TRAJ_KEYS - 1) * features.KEY_STEP + 1     # 61


def path_beside(model_path: str | os.PathLike) -> pathlib.Path:
    """The initializer that belongs to a model: ``phase_init.onnx`` in the model's folder."""
    return pathlib.Path(model_path).with_name(FILE)


class PhaseInitializer:
    """onnxruntime session over a phase initializer: predict(X (B, INPUT.size)) -> P (B, 13, C, 3).

    P = (A sin 2 pi phi, A cos 2 pi phi, f Hz) per key (-1 s .. +1 s around the fed frame) and channel.
    """

    def __init__(self, path: str | os.PathLike, threads: int = 1):
        self.path = pathlib.Path(path)
        ort = import_onnxruntime()
        try:
            self._sess = ort.InferenceSession(str(self.path), sess_options=session_options(ort, threads),
                                              providers=["CPUExecutionProvider"])
        except Exception as e:  # onnxruntime raises its own exception types
            raise ModelError(f"phase initializer {self.path} is not a loadable ONNX model ({type(e).__name__}); "
                             "reinstall the extension or delete the file to run without it.") from None
        meta = dict(self._sess.get_modelmeta().custom_metadata_map)
        where = f"phase initializer {self.path.name}"
        if meta.get(KEY_ROLE) != ROLE:
            raise ModelError(f"{where} is not a phase initializer (role {meta.get(KEY_ROLE)!r}); "
                             "reinstall the extension.")
        if meta.get(contract.KEY_FINGERPRINT) != features.fingerprint():
            raise ModelError(f"{where} was trained for other feature layouts than this runtime's; "
                             "reinstall the extension or re-export it.")
        shape = self._sess.get_outputs()[0].shape
        want = [features.TRAJ_KEYS, features.PHASE_CHANNELS, 3]
        if list(shape[1:]) != want:
            raise ModelError(f"{where}: output shape {shape}, expected (batch, {want}); re-export it.")

    def predict(self, X: np.ndarray) -> np.ndarray:
        """X (B, INPUT.size) float32 in-betweener input of a gap's first step -> P (B, 13, C, 3) float64."""
        P = self._sess.run([OUTPUT_NAME], {contract.INPUT_NAME: np.ascontiguousarray(X, np.float32)})[0]
        return np.asarray(P, np.float64)


def buffer_from_keys(P: np.ndarray) -> np.ndarray:
    """P (B, 13, C, 3) = (A sin, A cos, f) per key -> phase buffer (B, 61, C, 4) = (u_x, u_y, A, F).

    A = |(A sin, A cos)|, u its direction ((0, 1) where A = 0), F = |f|; the samples between keys are
    interpolated by rotating forward from the earlier key (phase.interpolate).
    """
    P = np.asarray(P, np.float64)
    A = np.linalg.norm(P[..., :2], axis=-1)
    u = np.where(A[..., None] > 1e-9, P[..., :2] / np.maximum(A, 1e-9)[..., None], np.array([0.0, 1.0]))
    F = np.abs(P[..., 2])
    B, K, C = P.shape[:3]
    out = np.zeros((B, SAMPLES, C, 4))
    step = features.KEY_STEP
    for k in range(K - 1):
        w = (np.arange(step) / step)[None, :, None]
        ui, Ai, Fi = phase.interpolate(u[:, k:k + 1], u[:, k + 1:k + 2], A[:, k:k + 1], A[:, k + 1:k + 2],
                                       F[:, k:k + 1], F[:, k + 1:k + 2], w)
        out[:, k * step:(k + 1) * step] = np.concatenate([ui, Ai[..., None], Fi[..., None]], -1)
    out[:, -1] = np.concatenate([u[:, -1], A[:, -1, :, None], F[:, -1, :, None]], -1)
    return out
