"""GapRequest.initial_phases: the starting phases of a gap's phase buffer (None = the runtime's rule: all zero by
default, the phase initializer's prediction with FillOptions.phase_init on).

Given zeros reproduce the runtime without the initializer exactly, given phases reach the network's gating input at the
first step and change the rollout, 31 rows equal 61 rows with the later frames zero, bad arrays
are refused naming the fix.
"""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from model_runtime.errors import InputError
from model_runtime.features import INPUT, PHASE_CHANNELS, TRAJ_KEYS
from model_runtime.gapsetup import build_setup, validate
from model_runtime.rollout import rollout
from model_runtime.types import FillOptions

C = PHASE_CHANNELS


def _setup(ib, req):
    return build_setup(validate(req, 0, 30.0, ib.styles, ib.max_gap_s), ib.styles)


def _walk_phases(frames: int = 61, seed: int = 5) -> np.ndarray:
    """(frames, C, 3) phases advancing at 1-2 Hz with amplitudes 0.2-1 (frames -30.. around the key)."""
    rng = np.random.default_rng(seed)
    f = rng.uniform(1.0, 2.0, C)
    phi0 = rng.uniform(0.0, 1.0, C)
    t = (np.arange(frames) - 30)[:, None] / 30.0
    phi = np.mod(phi0 + f * t, 1.0)
    A = np.broadcast_to(rng.uniform(0.2, 1.0, C), phi.shape)
    return np.stack([phi, np.broadcast_to(f, phi.shape), A], axis=-1)


class Recorder:
    def __init__(self, run):
        self.run, self.X = run, []

    def __call__(self, X):
        self.X.append(X.copy())
        return self.run(X)


@pytest.mark.needs_model
def test_zero_phases_reproduce_the_runtime_without_initializer_exactly(model, walk_takes, key_request):
    """Given phases win over the phase initializer: given zeros are exactly the runtime without it."""
    reqs = [key_request(walk_takes[0], 40, 30), key_request(walk_takes[1], 20, 45, foot_ik=False)]
    zero = [dataclasses.replace(r, initial_phases=np.zeros((61, C, 3))) for r in reqs]
    short = [dataclasses.replace(r, initial_phases=np.zeros((31, C, 3))) for r in reqs]
    base = model.fill(reqs, 30.0, options=FillOptions(phase_init=False))
    assert model.phase_init is not None       # the shipped model has one: switched on, it differs from zeros
    predicted = model.fill(reqs, 30.0, options=FillOptions(phase_init=True))
    assert max(np.abs(a.hips_pos - b.hips_pos).max() for a, b in zip(base, predicted, strict=False)) > 1e-4
    # the runtime's default: the initializer on
    for a, b in zip(predicted, model.fill(reqs, 30.0), strict=False):
        np.testing.assert_array_equal(a.local_rot, b.local_rot)
        np.testing.assert_array_equal(a.hips_pos, b.hips_pos)
    for other in (model.fill(zero, 30.0), model.fill(short, 30.0)):       # given (zero) phases win
        for a, b in zip(base, other, strict=False):
            np.testing.assert_array_equal(a.local_rot, b.local_rot)
            np.testing.assert_array_equal(a.hips_pos, b.hips_pos)
            np.testing.assert_array_equal(a.contacts, b.contacts)


@pytest.mark.needs_model
def test_given_phases_are_the_first_gating_input_and_change_the_rollout(model, walk_takes, key_request):
    req = key_request(walk_takes[0], 40, 30)
    phases = _walk_phases()
    rec = Recorder(model.session.run)
    rollout(rec, [_setup(model, dataclasses.replace(req, initial_phases=phases))])
    gate = INPUT.get(rec.X[0], "phase")[0].reshape(TRAJ_KEYS, C, 2)
    keys = phases[::5]                                        # frames -30, -25, ..., +30
    want = keys[..., 2:3] * np.stack([np.sin(2 * np.pi * keys[..., 0]), np.cos(2 * np.pi * keys[..., 0])], -1)
    np.testing.assert_allclose(gate, want, atol=1e-6)
    # the past half shifts on frame by frame: the second step sees frames -29, -24, ... of the given phases
    gate1 = INPUT.get(rec.X[1], "phase")[0].reshape(TRAJ_KEYS, C, 2)
    np.testing.assert_allclose(gate1[:6], want_at(phases, np.arange(1, 31, 5)), atol=1e-6)

    default, = model.fill([req], 30.0)
    given, = model.fill([dataclasses.replace(req, initial_phases=phases)], 30.0)
    moved = np.abs(given.hips_pos - default.hips_pos).max()
    print(f"given phases move the Hips by up to {100 * moved:.2f} cm")
    assert moved > 1e-3, "starting phases must change the rollout"


def want_at(phases, rows):
    p = phases[rows]
    return p[..., 2:3] * np.stack([np.sin(2 * np.pi * p[..., 0]), np.cos(2 * np.pi * p[..., 0])], -1)


def test_31_rows_equal_61_with_the_later_frames_zero(tiny, walk_takes, key_request):
    req = key_request(walk_takes[2], 30, 40)
    past = _walk_phases(31)
    full = np.concatenate([past, np.zeros((30, C, 3))])
    a, = tiny.fill([dataclasses.replace(req, initial_phases=past)], 30.0)
    b, = tiny.fill([dataclasses.replace(req, initial_phases=full)], 30.0)
    np.testing.assert_array_equal(a.hips_pos, b.hips_pos)
    np.testing.assert_array_equal(a.local_rot, b.local_rot)


@pytest.mark.parametrize("bad, words", [
    (np.zeros((60, C, 3)), "61 (frames -30..+30"),
    (np.zeros((61, C + 1, 3)), "expected (any, 5, 3)"),
    (np.full((61, C, 3), np.nan), "NaN"),
    (np.concatenate([np.zeros((61, C, 2)), -np.ones((61, C, 1))], -1), "amplitude >= 0"),
])
def test_bad_initial_phases_are_refused(tiny, walk_takes, key_request, bad, words):
    req = dataclasses.replace(key_request(walk_takes[0], 40, 30), initial_phases=bad)
    with pytest.raises(InputError, match="initial_phases") as e:
        tiny.fill([req], 30.0)
    assert words in str(e.value)
