"""Round trip: a network that answers with the ground-truth outputs (features.encode_output of the
real take) makes the runtime reproduce the real motion, for any lambda schedule: the runtime's decoding,
blending, smoothing and FK feedback agree with the training targets' definition."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from model_runtime import features, quat
from model_runtime.gapsetup import build_setup, validate
from model_runtime.rollout import rollout
from model_runtime.types import FillOptions

Z = np.array([0.0, 0.0, 1.0])


def oracle(take, start, setup):
    """run(X) -> Y of the real take for the frame being fed (start + number of calls so far)."""
    f = lambda k: take[f"std_{k}"].astype(np.float64)  # noqa: E731
    root_pos, root_rot, root_vel = f("root_pos"), quat.normalize(f("root_rot")), f("root_vel")
    wp, wr, wv, contacts = f("world_pos"), quat.normalize(f("world_rot")), f("world_vel"), f("contacts")
    last = len(root_pos) - 1
    calls = [0]

    def run(X):
        i = start + calls[0]
        if calls[0] == 0:
            e_pos, e_rot = setup.root_pos, quat.yaw_from_forward(setup.root_fwd)
        else:
            e_pos, e_rot = root_pos[i], root_rot[i]
        fut = np.minimum(i + 1 + features.KEY_STEP * np.arange(1, features.FUTURE_KEYS + 1), last)
        Y = features.encode_output(
            root_pos=e_pos[None], root_rot=e_rot[None], goal_pos=setup.goal_pos[None],
            goal_rot=quat.yaw_from_forward(setup.goal_fwd)[None],
            next_root_pos=root_pos[i + 1][None], next_root_rot=root_rot[i + 1][None],
            next_root_vel=root_vel[i + 1][None],
            future_pos=root_pos[fut][None], future_fwd=quat.rotate(root_rot[fut], Z)[None],
            future_vel=root_vel[fut][None], next_pos=wp[i + 1][None], next_rot=wr[i + 1][None],
            next_vel=wv[i + 1][None], target_pos=setup.target_pos[None], next_contacts=contacts[i + 1][None],
            phase_out=np.zeros((1, features.PAST_KEYS, features.PHASE_CHANNELS, 4)))
        calls[0] += 1
        return np.repeat(Y, X.shape[0], axis=0)

    return run


@pytest.mark.parametrize("schedule, bidirectional", [("quadratic", True), ("smoothstep", True), ("quadratic", False)])
def test_ground_truth_outputs_reproduce_the_take(tiny, walk_takes, key_request, schedule, bidirectional):
    take = walk_takes[0]
    s, L = 30, 45
    req = key_request(take, s, L)
    setup = build_setup(validate(req, 0, 30.0, tiny.styles, tiny.max_gap_s), tiny.styles)
    opts = FillOptions(lambda_schedule=schedule, bidirectional=bidirectional)
    r = rollout(oracle(take, s, setup), [setup], opts)[0]
    frames = slice(s + 1, s + L)
    R_gt = quat.to_matrix(quat.normalize(take["std_world_rot"][frames].astype(np.float64)))
    np.testing.assert_allclose(r.R, R_gt, atol=2e-5)
    np.testing.assert_allclose(r.hips, take["std_world_pos"][frames, 0], atol=1e-4)
    np.testing.assert_allclose(r.root_pos, take["std_root_pos"][frames], atol=1e-4)
    np.testing.assert_allclose(r.contacts, take["std_contacts"][frames])


def test_ground_truth_outputs_reproduce_the_take_through_fill(tiny, walk_takes, key_request, monkeypatch):
    """The whole fill path (no landing, no IK) returns the real local rotations and Hips positions."""
    take = walk_takes[1]
    s, L = 20, 40
    req = key_request(take, s, L, foot_ik=False)
    setup = build_setup(validate(req, 0, 30.0, tiny.styles, tiny.max_gap_s), tiny.styles)
    monkeypatch.setattr(tiny.session, "run", oracle(take, s, setup))
    res, = tiny.fill([req], 30.0, options=dataclasses.replace(tiny.options, landing=False))
    gt = quat.normalize(take["std_local_rot"][s + 1:s + L].astype(np.float64))
    np.testing.assert_allclose(np.abs(np.sum(res.local_rot * gt, -1)), 1.0, atol=1e-6)
    np.testing.assert_allclose(res.hips_pos, take["std_world_pos"][s + 1:s + L, 0], atol=1e-4)
