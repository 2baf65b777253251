"""The oracle_phase evaluation method: the capture's PAE phases around each start key, as training computes
them, reflected past the take's edges like the training samples, and fed to the runtime as initial_phases."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from model_runtime import motion
from model_runtime.inbetween import Inbetweener
from training import bvh
from evaluation import data, gaps, phase_sources, whole_take
from training.pae import load_weights
from training.train_pae import curves_of, take_phases

REPO = Path(__file__).resolve().parents[2]
FIXTURES = REPO / "tests" / "fixtures"


def cycles_apart(a, b):
    return np.abs(np.angle(np.exp(2j * np.pi * (np.asarray(a) - np.asarray(b))))) / (2 * np.pi)


@pytest.fixture(scope="module")
def run_take():
    return data.take_from_bvh(FIXTURES / "run.bvh")


def test_phases_are_the_ones_training_extracts(run_take, tmp_path):
    m = motion.from_bvh(bvh.read_bvh(FIXTURES / "run.bvh"))
    prepared = {f"std_{k}": v.astype(np.float32) for k, v in m.arrays().items()}
    model, _ = load_weights(phase_sources.PAE_WEIGHTS)
    ref = take_phases(model, curves_of(prepared, "std_", model.cfg))
    src = phase_sources.PaePhases(cache_dir=tmp_path)              # an empty cache: computed here
    ph = src.of(run_take)
    assert src.computed == 1 and ph.shape == ref.shape == (run_take.n_frames, 5, 3)
    big = ref[..., 2] > 0.05                                         # the phase of a silent channel is arbitrary
    assert cycles_apart(ph[..., 0], ref[..., 0])[big].max() < 0.01
    np.testing.assert_allclose(ph[..., 1:], ref[..., 1:], atol=0.01)


def test_cached_phases_are_used_when_present(run_take, tmp_path):
    src = phase_sources.PaePhases(cache_dir=tmp_path)
    fake = np.random.default_rng(1).random((run_take.n_frames, 5, 3)).astype(np.float32)
    (tmp_path / src.run_id()).mkdir()
    np.savez(tmp_path / src.run_id() / f"{run_take.name}.npz", std_phase=fake, mir_phase=fake)
    np.testing.assert_array_equal(src.of(run_take), fake.astype(np.float64))
    assert src.cached == 1 and src.computed == 0


def test_window_reflects_the_phase_before_the_first_frame():
    F, C = 50, 5
    phi = np.linspace(0.2, 3.0, F)[:, None] + np.arange(C)[None] * 0.1
    per_frame = np.stack([phi, np.full((F, C), 1.5), np.full((F, C), 0.7)], -1)
    w = phase_sources.reflected_window(per_frame, 3)                 # frames -27..33
    assert w.shape == (61, C, 3)
    np.testing.assert_array_equal(w[27:], per_frame[0:34])           # frames 0..33 as they are
    np.testing.assert_allclose(w[26, :, 0], 2 * phi[0] - phi[1])     # frame -1: mirrored frame 1, phase reflected
    np.testing.assert_allclose(w[0, :, 0], 2 * phi[0] - phi[27])
    end = phase_sources.reflected_window(per_frame, F - 5)           # frames F-35 .. F+25
    np.testing.assert_allclose(end[35, :, 0], 2 * phi[-1] - phi[-2])  # frame F: mirrored F-2


def test_oracle_phase_method_feeds_the_capture_phases_and_changes_the_fill(run_take):
    g = gaps.cut_gaps([run_take], 30)
    ph = phase_sources.oracle(g, [run_take])
    per_frame = phase_sources._PAE.of(run_take)
    assert ph.shape == (len(g), 61, 5, 3)
    np.testing.assert_array_equal(ph[1, 30], per_frame[43])            # row 30 is the start key (frame 43)
    np.testing.assert_array_equal(ph[1, 0], per_frame[13])
    ib = Inbetweener.load(threads=2)
    rot_m, hips_m = whole_take.run_method("model", g, [run_take], ib)
    rot_o, hips_o = whole_take.run_method("oracle_phase", g, [run_take], ib)
    moved = np.abs(hips_o - hips_m).max()
    print(f"oracle phases move the Hips by up to {100 * moved:.1f} cm")
    assert moved > 0.005
    for rec in (whole_take.per_gap(g, rot_m, hips_m), whole_take.per_gap(g, rot_o, hips_o)):
        assert np.all(np.isfinite(rec["joint_error_cm"])) and np.all(rec["joint_error_cm"] > 0)


def test_window_evaluation_runs_oracle_phase_beside_model(tmp_path):
    import json
    from tools import evaluate as ev
    folder = tmp_path / "takes"
    folder.mkdir()
    (folder / "walk.bvh").write_bytes((FIXTURES / "walk.bvh").read_bytes())
    out = tmp_path / "out.json"
    assert ev.main(["--data", str(folder), "--lengths", "15", "--methods", "model,oracle_phase", "--json", str(out),
                    "--quiet"]) == 0
    res = json.loads(out.read_text())["lengths"]["15"]
    assert res["windows"] == 3 and res["model"]["L2P"] > 0 and res["oracle_phase"]["L2P"] > 0
    assert res["model"]["L2P"] != res["oracle_phase"]["L2P"], "the starting phases must reach the model"
