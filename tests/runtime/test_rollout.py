"""The batched loop: one network run per 30 Hz step for any number of gaps, batched == one at a time,
cold-start buffers, FK-consistent feedback, the time feature and the lambda = 0 switch."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from model_runtime import features, quat
from model_runtime.features import INPUT, OUTPUT
from model_runtime.gapsetup import build_setup, validate
from model_runtime.rollout import rollout
from model_runtime.skeleton import SKELETON
from model_runtime.types import FillOptions
from tests.runtime.reference_rollout import rollout as reference_rollout

BONE_LENGTHS = np.linalg.norm(SKELETON.offsets[1:], axis=-1)


def _mixed_requests(walk_takes, key_request):
    a, b, c = walk_takes[0], walk_takes[1], walk_takes[2]
    qh = a["std_local_rot"][20:40].astype(float)
    ph = a["std_world_pos"][20:40, 0].astype(float)
    path = b["std_root_pos"][30:91].astype(float)
    return [
        key_request(a, 40, 30),
        key_request(b, 30, 60, path=path, tau=0.5, style="elderly"),
        key_request(c, 10, 11, foot_ik=False),
        key_request(a, 40, 45, history_local_rot=qh, history_hips_pos=ph, style="normal"),
        key_request(c, 50, 2),
    ]


def _same_sign(q, ref):
    return np.where(np.sum(q * ref, -1, keepdims=True) < 0, -q, q)


def test_batched_equals_one_at_a_time(tiny, walk_takes, key_request):
    reqs = _mixed_requests(walk_takes, key_request)
    together = tiny.fill(reqs, 30.0)
    for r, t in zip(reqs, together, strict=False):
        alone, = tiny.fill([r], 30.0)
        assert alone.local_rot.shape == t.local_rot.shape
        np.testing.assert_allclose(_same_sign(t.local_rot, alone.local_rot), alone.local_rot, atol=1e-5, rtol=0)
        np.testing.assert_allclose(t.hips_pos, alone.hips_pos, atol=1e-5, rtol=0)
        np.testing.assert_allclose(t.contacts, alone.contacts, atol=1e-5, rtol=0)


def test_one_network_run_per_step_for_all_gaps(tiny, walk_takes, key_request, monkeypatch):
    reqs = _mixed_requests(walk_takes, key_request)
    batches, progress = [], []
    real = tiny.session.run

    def counting(X):
        batches.append(X.shape[0])
        return real(X)

    monkeypatch.setattr(tiny.session, "run", counting)
    one_scale = FillOptions(time_scales=(1.0,))
    res = tiny.fill(reqs, 30.0, progress=lambda done, total: progress.append((done, total)), options=one_scale)
    longest = max(len(r.times_s) for r in res) + 1 - 1          # 30 fps: steps = frames inside the gap
    assert len(batches) == longest == 59
    assert batches[0] == len(reqs), "every gap is in the first run"
    assert all(x >= y for x, y in zip(batches, batches[1:], strict=False)), "finished gaps leave the batch"
    assert sum(batches) == sum(len(r.times_s) for r in res)
    assert progress[-1] == (longest, longest) and len(progress) == longest
    # timing candidates (1.0x and 1.3x the gap) of the gaps of 1.5 s and more run in the same batch; the longest
    # candidate sets the step count
    batches.clear()
    opts = FillOptions(time_scales=(1.0, 1.3))
    long_gaps = sum(r.duration_s >= opts.timing_min_s for r in reqs)
    assert 0 < long_gaps < len(reqs)
    tiny.fill(reqs, 30.0, options=opts)
    assert batches[0] == len(reqs) + long_gaps and len(batches) == int(np.ceil(60 * 1.3 - 1e-6)) - 1


def test_times_and_frame_counts_at_other_frame_rates(tiny, walk_takes, key_request):
    r = key_request(walk_takes[0], 40, 30)                      # 1 s
    for fps, n in ((24.0, 23), (25.0, 24), (60.0, 59), (12.0, 11)):
        res, = tiny.fill([r], fps)
        assert res.local_rot.shape == (n, SKELETON.n_joints, 4)
        np.testing.assert_allclose(res.times_s, np.arange(1, n + 1) / fps)
    odd = dataclasses.replace(r, duration_s=0.51)               # not a whole number of frames
    res, = tiny.fill([odd], 24.0)
    assert len(res.times_s) == round(0.51 * 24) - 1 and res.times_s[-1] < 0.51


class Recorder:
    """Wraps a network: records every X and Y; an optional edit(Y) changes what the loop sees."""

    def __init__(self, run, edit=None):
        self.run, self.edit, self.X, self.Y = run, edit, [], []

    def __call__(self, X):
        Y = self.run(X)
        if self.edit is not None:
            Y = self.edit(Y.copy())
        self.X.append(X.copy())
        self.Y.append(Y)
        return Y


def _setup(tiny, req):
    return build_setup(validate(req, 0, 30.0, tiny.styles, tiny.max_gap_s), tiny.styles)


def test_cold_start_buffers(tiny, walk_takes, key_request):
    take = walk_takes[0]
    req = key_request(take, 40, 30)
    rec = Recorder(tiny.session.run)
    rollout(rec, [_setup(tiny, req)])
    X0 = rec.X[0]
    assert np.all(INPUT.get(X0, "state.vel") == 0), "held start pose: zero velocities"
    assert np.all(INPUT.get(X0, "phase") == 0), "phases start at zero"
    pos = INPUT.get(X0, "traj.pos")[0]
    np.testing.assert_allclose(pos[:6], np.broadcast_to(pos[0], (6, 2)), atol=1e-6)   # past root held still
    assert np.all(INPUT.get(X0, "traj.vel")[0, :6] == 0)
    wp = quat.fk(quat.normalize(req.start_local_rot), req.start_hips_pos, SKELETON.offsets, SKELETON.parents)[0]
    feet = wp[list(SKELETON.contact_joints), 1] < 0.15
    assert np.all(INPUT.get(X0, "contacts")[0] == feet.astype(np.float32)), "past contacts from the start pose"
    # future keys: the straight line to the target root over the gap (the last keys sit at the target)
    goal = INPUT.get(X0, "traj.pos")[0, -1]
    np.testing.assert_allclose(goal, 0.0, atol=1e-5)
    times = INPUT.get(X0, "traj.time")[0, :, 0]
    np.testing.assert_allclose(times, 1.0 - features.KEY_TIMES, atol=1e-6)


def test_history_fills_the_past(tiny, walk_takes, key_request):
    take = walk_takes[0]
    q = take["std_local_rot"].astype(float)
    p = take["std_world_pos"][:, 0].astype(float)
    req = key_request(take, 60, 30, history_local_rot=q[20:60], history_hips_pos=p[20:60])
    rec = Recorder(tiny.session.run)
    rollout(rec, [_setup(tiny, req)])
    X0 = rec.X[0]
    speed = np.linalg.norm(INPUT.get(X0, "state.vel")[0], axis=-1)
    assert speed.max() > 0.3, "the start pose has the velocity of the motion before it"
    vel = INPUT.get(X0, "traj.vel")[0, :6]
    assert np.linalg.norm(vel, axis=-1).min() > 0.3, "the past trajectory moves like the history (a walk)"


def test_fed_back_state_is_fk_consistent_and_time_is_measured_from_the_fed_pose(tiny, walk_takes, key_request):
    req = key_request(walk_takes[1], 30, 40)
    rec = Recorder(tiny.session.run)
    rollout(rec, [_setup(tiny, req)])
    assert len(rec.X) == 39
    for n in (1, 10, 38):
        pos = INPUT.get(rec.X[n], "state.pos")[0].astype(np.float64)
        lengths = np.linalg.norm(pos[1:] - pos[list(SKELETON.parents[1:])], axis=-1)
        np.testing.assert_allclose(lengths, BONE_LENGTHS, atol=1e-5)
        assert INPUT.get(rec.X[n], "traj.time")[0, features.TRAJ_KEYS // 2, 0] == pytest.approx(
            40 / 30 - n / 30, abs=1e-6)


def _goal_slots():
    return [s.name for s in OUTPUT.slots if ".goal" in s.name]


def test_lambda_zero_switch_ignores_the_goal_predictions(tiny, walk_takes, key_request):
    req = key_request(walk_takes[2], 20, 40)
    rng = np.random.default_rng(3)

    def scramble(Y):
        for name in _goal_slots():
            OUTPUT.get(Y, name)[:] = rng.normal(size=OUTPUT.get(Y, name).shape)
        return Y

    off = FillOptions(bidirectional=False)
    plain = rollout(tiny.session.run, [_setup(tiny, req)], off)[0]
    scrambled = rollout(Recorder(tiny.session.run, scramble), [_setup(tiny, req)], off)[0]
    np.testing.assert_allclose(scrambled.R, plain.R, atol=1e-9)
    np.testing.assert_allclose(scrambled.hips, plain.hips, atol=1e-9)
    on = rollout(Recorder(tiny.session.run, scramble), [_setup(tiny, req)], FillOptions())[0]
    assert np.abs(on.hips - plain.hips).max() > 1e-3, "with lambda the goal predictions matter"


@pytest.mark.parametrize("schedule", ["quadratic", "smoothstep"])
def test_root_is_blended_toward_the_goal_prediction_with_lambda(tiny, walk_takes, key_request, schedule):
    """A network whose ego root stands still and whose goal root is the target root: each step the root moves
    the fraction lambda((n+1)/30 / T) of the way to the target root (lerp) and turns toward its facing (slerp)."""
    req = key_request(walk_takes[0], 40, 30)

    def edit(Y):
        OUTPUT.get(Y, "root.ego")[:] = [0, 0, 0, 1, 0, 0]
        OUTPUT.get(Y, "root.goal")[:] = [0, 0, 0, 1, 0, 0]
        return Y

    s = _setup(tiny, req)
    r = rollout(Recorder(tiny.session.run, edit), [s], FillOptions(lambda_schedule=schedule))[0]
    from model_runtime.blend import bidirectional_lambda
    from model_runtime.kinematics import slerp_dir
    pos, fwd = s.root_pos.copy(), s.root_fwd.copy()
    for n in range(s.steps):
        lam = bidirectional_lambda((n + 1) / 30, s.duration, schedule)
        pos = pos + (s.goal_pos - pos) * lam
        fwd = slerp_dir(fwd, s.goal_fwd, lam)
        np.testing.assert_allclose(r.root_pos[n], pos, atol=1e-9)
        np.testing.assert_allclose(r.root_fwd[n], fwd, atol=1e-9)


def test_phase_samples_between_future_keys_never_reach_the_network(tiny, walk_takes, key_request):
    """Why the loop skips refilling them (docs/features.md §Buffer interpolation): the reference loop, which
    can refill them, feeds the network the same inputs and gives the same outputs with and without."""
    req = key_request(walk_takes[0], 40, 45)
    runs = []
    for flag in (False, True):
        rec = Recorder(tiny.session.run)
        runs.append((reference_rollout(rec, [_setup(tiny, req)], interpolate_phase=flag)[0], rec))
    (a, ra), (b, rb) = runs
    for xa, xb in zip(ra.X, rb.X, strict=False):
        np.testing.assert_array_equal(xa, xb)
    np.testing.assert_array_equal(a.R, b.R)
