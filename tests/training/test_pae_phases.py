"""The committed, trained PAE (training/assets/pae.npz) on steady locomotion it never saw (validation takes):
its dominant phase channel advances smoothly at the gait frequency measured from the feet."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from model_runtime import motion
from model_runtime.skeleton import FPS, SKELETON
from training import bvh
from training.pae import PAE, PAEConfig, load_weights, save_weights
from training.train_pae import curves_of, take_phases

REPO = Path(__file__).resolve().parents[2]
WEIGHTS = REPO / "training" / "assets" / "pae.npz"
FIXTURES = REPO / "tests" / "fixtures"


@pytest.fixture(scope="module")
def pae():
    model, meta = load_weights(WEIGHTS)
    return model, meta


def autocorrelation_period(x: np.ndarray) -> float:
    """Period (frames, sub-frame by parabolic interpolation) of the first autocorrelation peak after the first
    zero crossing of x (F,)."""
    x = x - x.mean()
    ac = np.correlate(x, x, "full")[len(x) - 1:]
    ac = ac / ac[0]
    first_neg = int(np.argmax(ac < 0))
    lag = first_neg + int(np.argmax(ac[first_neg:len(x) // 2]))
    a, b, c = ac[lag - 1:lag + 2]
    return lag + 0.5 * (a - c) / (a - 2 * b + c)


def gait_frequency(m: motion.Motion) -> tuple[float, float]:
    """Stride frequency (Hz) from (toe-height periodicity, intervals between foot-contact onsets), both feet."""
    toes = [SKELETON.names.index(n) for n in ("Toes_L", "Toes_R")]
    from_toes = FPS / np.mean([autocorrelation_period(m.world_pos[:, j, 1]) for j in toes])
    cj = list(SKELETON.contact_joints)
    intervals = []
    for foot in ("Foot_L", "Foot_R"):
        c = m.contacts[:, cj.index(SKELETON.names.index(foot))]
        onsets = np.flatnonzero(np.diff(c) > 0)
        assert len(onsets) >= 2, f"{foot}: fewer than two touch-downs"
        intervals += list(np.diff(onsets))
    return float(from_toes), float(FPS / np.mean(intervals))


def phases_of(model: PAE, m: motion.Motion) -> np.ndarray:
    take = {"std_" + k: v for k, v in m.arrays().items()}
    return take_phases(model, curves_of(take, "std_", model.cfg))


def test_committed_weights_are_a_trained_pae(pae):
    model, meta = pae
    assert meta["config"] == {"channels": 5, "cutoff_hz": 3.25, "fps": 30.0, "joints": 21, "window": 61}
    assert meta["history"][-1] < 0.5 * meta["history"][0]
    assert sum(p.numel() for p in model.parameters()) > 150_000
    assert not model.training


@pytest.mark.parametrize("name", ["walk", "run"])
def test_dominant_phase_advances_smoothly_at_the_gait_frequency(pae, name):
    model, _ = pae
    m = motion.from_bvh(bvh.read_bvh(FIXTURES / f"{name}.bvh"))
    from_toes, from_contacts = gait_frequency(m)
    assert abs(from_toes - from_contacts) < 0.05 * from_contacts     # the two independent measures agree
    gait = 0.5 * (from_toes + from_contacts)

    ph = phases_of(model, m)                                         # (F, C, 3): phi (cycles), f (Hz), A
    assert ph.shape == (m.n_frames, model.cfg.channels, 3)
    half = model.cfg.window // 2
    inner = slice(half, m.n_frames - half)                           # windows entirely inside the clip
    dom = int(np.argmax(ph[inner, :, 2].mean(0)))
    dphi = np.diff(ph[:, dom, 0])
    dphi = (dphi + 0.5) % 1.0 - 0.5                                  # remove the wrap at 1 cycle
    rate = float(np.median(dphi[inner])) * FPS                       # cycles per second

    assert abs(rate - gait) < 0.15 * gait, (name, rate, gait)
    assert abs(float(np.median(ph[inner, dom, 1])) - gait) < 0.15 * gait   # its FFT frequency agrees
    # smooth: every frame (edges included) moves forward, by less than twice the typical step
    step = rate / FPS
    assert dphi.min() > 0.0, dphi.min() / step
    assert dphi.max() < 2.0 * step, dphi.max() / step


def test_walk_and_run_phases_run_at_different_rates(pae):
    """Not a constant oscillator: the dominant channel follows the motion's own tempo."""
    model, _ = pae
    rates = {}
    for name in ("walk", "run"):
        m = motion.from_bvh(bvh.read_bvh(FIXTURES / f"{name}.bvh"))
        ph = phases_of(model, m)
        half = model.cfg.window // 2
        dom = int(np.argmax(ph[half:-half, :, 2].mean(0)))
        d = (np.diff(ph[half:-half, dom, 0]) + 0.5) % 1.0 - 0.5
        rates[name] = float(np.median(d)) * FPS
    assert rates["run"] > 1.2 * rates["walk"], rates


def test_weights_file_round_trips(tmp_path, pae):
    model, meta = pae
    path = tmp_path / "w.npz"
    save_weights(model.state_dict(), path, model.cfg, run_id="x", history=[1.0])
    again, meta2 = load_weights(path)
    assert meta2["run_id"] == "x" and meta2["config"] == meta["config"]
    for (k, a), (k2, b) in zip(model.state_dict().items(), again.state_dict().items(), strict=False):
        assert k == k2 and torch.equal(a, b)
    x = torch.randn(3, PAEConfig().input_channels, PAEConfig().window)
    with torch.no_grad():
        assert torch.equal(model(x)[0], again(x)[0])
