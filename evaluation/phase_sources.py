"""Where a model method's starting phases come from: the registry of phase sources.

A phase source maps the gaps of one length and the takes they were cut from to the starting
phases of every gap, ``GapRequest.initial_phases`` (S, 61, C, 3) = (phi in cycles, f in Hz, A)
of frames -30..+30 around each start key, or None for the runtime's default (all zero).

    PHASE_SOURCES = {"model": zero, "model_phase_init": zero, "model_zero_phase": zero, "model_one_scale": zero,
                 "oracle_phase": oracle}

``model`` is what ships (no given phases: zero, unless the runtime's phase initializer is switched on);
``model_phase_init`` and ``model_zero_phase`` switch the phase initializer (``model_runtime/phase_init.py``) on or
off, ``model_one_scale`` has no timing candidates (``methods.RUNTIME_VARIANTS``); ``oracle_phase`` feeds the
PAE phases of the capture itself (it sees up to 1 s past the start key, so it bounds what any phase initializer can
gain; it never ships). A further source is one entry: ``PHASE_SOURCES["phase_init"] = fn``.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from model_runtime import motion
from model_runtime.features import PHASE_CHANNELS
from model_runtime.skeleton import FPS

REPO = Path(__file__).resolve().parents[1]
PAE_WEIGHTS = REPO / "training" / "assets" / "pae.npz"
HALF = 30            # frames each side of the start key
CACHE_DIR = REPO / ".cache" / "phases"


def zero(gaps, takes) -> None:
    """No given phases: the runtime's own rule (zeros, or the phase initializer where it is switched on)."""
    return None


def reflected_window(phases: np.ndarray, centre: int, half: int = HALF) -> np.ndarray:
    """Per-frame phases (F, C, 3) -> (2 half + 1, C, 3) of frames centre - half .. centre + half.

    Outside the take the frames are mirrored about its first / last frame and the phase is
    continued by reflection (phi = 2 phi_edge - phi), the rule of the training samples.
    """
    F = len(phases)
    t = centre + np.arange(-half, half + 1)
    idx = np.clip(np.where(t < 0, -t, np.where(t > F - 1, 2 * (F - 1) - t, t)), 0, F - 1)
    out = phases[idx].astype(np.float64)
    for outside, edge in ((t < 0, 0), (t > F - 1, F - 1)):
        out[outside, :, 0] = 2 * phases[edge, :, 0] - out[outside, :, 0]
    return out


class PaePhases:
    """Per-frame PAE phases (F, C, 3) of takes, by take: from the training cache
    (``.cache/phases/<PAE run id>/<take>.npz``, ``std_phase``) when it holds the take, else computed
    here with the committed PAE (``training/assets/pae.npz``; needs torch)."""

    def __init__(self, weights: Path = PAE_WEIGHTS, cache_dir: Path = CACHE_DIR):
        self.weights, self.cache_dir = Path(weights), Path(cache_dir)
        self._model = None
        self._done: dict[str, np.ndarray] = {}
        self.computed = self.cached = 0

    def _load(self):
        if self._model is None:
            try:
                from training.pae import load_weights
            except ImportError as e:
                raise RuntimeError(f"oracle_phase needs torch for the PAE ({e}); run it with the training "
                                   "virtual environment or extract the phases first "
                                   "(python -m training.train_pae --extract-only)") from None
            self._model, _ = load_weights(self.weights)
        return self._model

    def run_id(self) -> str:
        """The PAE's run id (from the weights file's metadata; no torch needed)."""
        import json
        with np.load(self.weights) as z:
            return json.loads(str(z["__meta__"]))["run_id"]

    def of(self, take) -> np.ndarray:
        """(F, C, 3) float64 phases of a :class:`~evaluation.data.Take` (kept per take name)."""
        if take.name not in self._done:
            cached = self.cache_dir / self.run_id() / f"{Path(take.name).name}.npz"
            ph = None
            if cached.is_file():
                with np.load(cached) as z:
                    ph = z["std_phase"].astype(np.float64)
            if ph is not None and len(ph) == take.n_frames:
                self.cached += 1
            else:
                ph = self.compute(take)
                self.computed += 1
            self._done[take.name] = ph
        return self._done[take.name]

    def compute(self, take) -> np.ndarray:
        """The PAE's per-frame phases of a take, from its motion as training/prepare.py builds it."""
        from training.pae import root_space_velocities
        from training.train_pae import take_phases
        model = self._load()
        m = motion.from_local(take.local_rot, take.hips_pos, FPS)
        curves = root_space_velocities(m.world_pos.astype(np.float32), m.root_pos.astype(np.float32),
                                       m.root_rot.astype(np.float32), model.cfg)
        return take_phases(model, curves).astype(np.float64)


_PAE = PaePhases()


def oracle(gaps, takes) -> np.ndarray:
    """The capture's own PAE phases around every start key: (S, 61, C, 3)."""
    out = np.zeros((len(gaps), 2 * HALF + 1, PHASE_CHANNELS, 3))
    for s in range(len(gaps)):
        take = takes[int(gaps.take[s])]
        out[s] = reflected_window(_PAE.of(take), int(gaps.start[s]) + gaps.start_key)
    return out


PHASE_SOURCES = {"model": zero, "model_phase_init": zero, "model_zero_phase": zero, "model_one_scale": zero,
                 "oracle_phase": oracle}
"""Method name -> phase source; every one runs the shipped model, cold, with the runtime's defaults except
the setting ``methods.RUNTIME_VARIANTS`` names for it."""
