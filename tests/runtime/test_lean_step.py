"""The lean loop (model_runtime/rollout.py) gives the results of the loop it replaced
(tests/runtime/reference_rollout.py, a frozen copy) on real validation keys with the shipped model,
for every loop option, and its batched results equal the gaps run one at a time."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from model_runtime.gapsetup import build_setup, validate
from model_runtime.rollout import rollout
from model_runtime.types import FillOptions
from tests.runtime.reference_rollout import rollout as reference_rollout

SAME = 1e-6          # metres and rotation-matrix entries: the lean loop only reorders float64 arithmetic
BATCHED = 1e-5       # onnxruntime's batched kernels round differently from batch 1


def _requests(takes, key_request):
    """Gaps of 9..90 frames from three walks: cold start, history, path + tau, styles, given phases."""
    a, b, c = takes[0], takes[1], takes[2]
    q, p = a["std_local_rot"].astype(float), a["std_world_pos"][:, 0].astype(float)
    rng = np.random.default_rng(11)
    phases = np.stack([rng.uniform(0, 1, (61, 5)), rng.uniform(0.5, 2.0, (61, 5)), rng.uniform(0, 1.5, (61, 5))], -1)
    return [
        key_request(a, 40, 30),
        key_request(b, 30, 60, path=b["std_root_pos"][30:91].astype(float), tau=0.5, style="elderly"),
        key_request(c, 10, 9),
        key_request(a, 60, 45, history_local_rot=q[20:60], history_hips_pos=p[20:60], style="normal"),
        key_request(c, 50, 90, path=c["std_root_pos"][50:141].astype(float) + [0.3, 0.0, -0.2], tau=1.0),
        key_request(b, 100, 37, initial_phases=phases),
        key_request(a, 5, 52, initial_phases=phases[:31], history_local_rot=q[:5], history_hips_pos=p[:5]),
    ]


def _setups(model, reqs):
    return [build_setup(validate(r, i, 30.0, model.styles, model.max_gap_s), model.styles) for i, r in enumerate(reqs)]


def _assert_same(got, want, atol):
    assert len(got) == len(want)
    for g, w in zip(got, want, strict=False):
        assert g.R.shape == w.R.shape and g.finite == w.finite
        for name in ("R", "hips", "contacts", "root_fwd", "root_pos"):
            np.testing.assert_allclose(getattr(g, name), getattr(w, name), atol=atol, rtol=0, err_msg=name)


OPTIONS = {
    "defaults": FillOptions(),
    "smoothstep, no pull": FillOptions(lambda_schedule="smoothstep", path_pulls_root=False, position_smoothing=0.5),
    "no bidirectional, partial correction": FillOptions(bidirectional=False, trajectory_correction=0.6,
                                                        contact_power=2.0, phase_stability=0.3),
}


@pytest.mark.needs_model
@pytest.mark.parametrize("name", list(OPTIONS))
def test_lean_loop_equals_the_reference(model, walk_takes, key_request, name):
    setups = _setups(model, _requests(walk_takes, key_request))
    assert any(s.desired is not None for s in setups) and any(s.desired is None for s in setups)
    assert any(s.phase_buffer is not None for s in setups) and any(s.phase_buffer is None for s in setups)
    assert len({s.steps for s in setups}) == len(setups), "gaps of different lengths leave the batch one by one"
    opts = OPTIONS[name]
    got = rollout(model.session.run, setups, opts)
    want = reference_rollout(model.session.run, setups, opts)
    _assert_same(got, want, SAME)
    moved = max(np.abs(r.hips[-1] - r.hips[0]).max() for r in got)
    assert moved > 0.1, "the gaps must move for the comparison to mean something"


@pytest.mark.needs_model
def test_lean_loop_equals_the_reference_with_the_phase_initializer_and_phase_interpolation(model, walk_takes,
                                                                                           key_request):
    """The lean loop never refills the phase samples between keys; the reference refills them here."""
    assert model.phase_init is not None, "the shipped model comes with its phase initializer"
    setups = _setups(model, _requests(walk_takes, key_request))
    init = model.phase_init.predict
    _assert_same(rollout(model.session.run, setups, FillOptions(), phase_init=init),
                 reference_rollout(model.session.run, setups, FillOptions(), phase_init=init, interpolate_phase=True),
                 SAME)


@pytest.mark.needs_model
def test_lean_loop_batched_equals_one_at_a_time(model, walk_takes, key_request):
    setups = _setups(model, _requests(walk_takes, key_request))
    together = rollout(model.session.run, setups)
    for s, t in zip(setups, together, strict=False):
        alone, = rollout(model.session.run, [s])
        _assert_same([t], [alone], BATCHED)


def test_lean_loop_feeds_the_network_what_the_reference_feeds_it(tiny, walk_takes, key_request):
    """Step by step, every input the network sees (float32) and the number of gaps per step are the same."""
    setups = _setups(tiny, _requests(walk_takes, key_request))
    seen = {}
    for name, loop in (("lean", rollout), ("reference", reference_rollout)):
        xs = seen[name] = []
        loop(lambda X, xs=xs: (xs.append(X.copy()), tiny.session.run(X))[1], setups)
    assert [x.shape for x in seen["lean"]] == [x.shape for x in seen["reference"]]
    for a, b in zip(seen["lean"], seen["reference"], strict=False):
        np.testing.assert_allclose(a, b, atol=1e-5, rtol=0)


def test_rollout_does_not_change_its_setups(tiny, walk_takes, key_request):
    setups = _setups(tiny, _requests(walk_takes, key_request))
    before = [dataclasses.asdict(s) for s in setups]          # deep copies
    rollout(tiny.session.run, setups)
    for s, b in zip(setups, before, strict=False):
        for k, v in dataclasses.asdict(s).items():
            np.testing.assert_array_equal(v, b[k], err_msg=k)
