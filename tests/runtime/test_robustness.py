"""Bad or extreme requests: either a sensible motion or a clear InputError; NaN never comes out."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from model_runtime import GapRequest, InferenceError, InputError, quat
from model_runtime.skeleton import SKELETON
from model_runtime.types import FillOptions

J = SKELETON.n_joints


def _random_pose(rng, spread=1.0):
    q = quat.normalize(quat.identity((J,)) + spread * rng.normal(size=(J, 4)))
    return q, np.array([rng.uniform(-3, 3), rng.uniform(0.3, 1.2), rng.uniform(-3, 3)])


def assert_sensible(res, req, key_residuals):
    """Finite, unit quaternions, contacts in [0, 1], and the target key met (continuation to it)."""
    for a in (res.local_rot, res.hips_pos, res.contacts, res.times_s):
        assert np.all(np.isfinite(a))
    np.testing.assert_allclose(np.linalg.norm(res.local_rot, axis=-1), 1.0, atol=1e-9)
    assert res.contacts.min() >= 0.0 and res.contacts.max() <= 1.0
    n = len(res.times_s)
    assert n == round(req.duration_s * 30) - 1
    if n >= 4:       # the legs the floor pass holds next to the key are left out (tests/runtime/conftest.py)
        rot_end, pos_end, _, _ = key_residuals(res, req)
        assert rot_end < 1e-6 and pos_end < 1e-6


@pytest.fixture
def walk_req(walk_takes, key_request):
    return key_request(walk_takes[0], 40, 30)


def _check_extremes(ib, walk_req, key_residuals):
    rng = np.random.default_rng(11)
    reqs = []
    for spread in (0.3, 1.0, 3.0):
        (q0, p0), (q1, p1) = _random_pose(rng, spread), _random_pose(rng, spread)
        reqs.append(GapRequest(q0, p0, q1, p1, 1.0, style=ib.styles[0]))
    far = dataclasses.replace(walk_req, target_hips_pos=np.asarray(walk_req.start_hips_pos) + [10.0, 0, 0],
                              duration_s=2.0)
    reqs += [far, dataclasses.replace(walk_req, duration_s=min(10.0, ib.max_gap_s))]
    reqs += [dataclasses.replace(walk_req, duration_s=2 / 30)]
    for r, res in zip(reqs, ib.fill(reqs, 30.0), strict=False):
        assert_sensible(res, r, key_residuals)


def test_random_poses_far_targets_long_and_short_gaps_tiny(tiny, walk_req, key_residuals):
    _check_extremes(tiny, walk_req, key_residuals)


@pytest.mark.needs_model
def test_random_poses_far_targets_long_and_short_gaps(model, walk_req, key_residuals):
    _check_extremes(model, walk_req, key_residuals)


@pytest.mark.parametrize("fps", [24.0, 30.0, 60.0, 120.0])
def test_two_frame_gap_at_any_fps(tiny, walk_req, fps):
    r = dataclasses.replace(walk_req, duration_s=2 / fps)
    res, = tiny.fill([r], fps)
    assert res.local_rot.shape == (1, J, 4) and np.all(np.isfinite(res.local_rot))
    np.testing.assert_allclose(res.times_s, [1 / fps])


@pytest.mark.parametrize("duration, fps", [(1 / 30, 30.0), (0.04, 24.0), (0.0, 30.0), (-1.0, 30.0)])
def test_too_short_gap_is_refused_with_the_limit(tiny, walk_req, duration, fps):
    with pytest.raises(InputError, match="at least 2 frames|positive"):
        tiny.fill([dataclasses.replace(walk_req, duration_s=duration)], fps)


def test_too_long_gap_is_refused_with_the_limit(tiny, walk_req):
    with pytest.raises(InputError) as e:
        tiny.fill([dataclasses.replace(walk_req, duration_s=tiny.max_gap_s + 1.0)], 30.0)
    assert f"at most {tiny.max_gap_s:g} s" in str(e.value) and "gap 0" in str(e.value)


FIELDS = ["start_local_rot", "start_hips_pos", "target_local_rot", "target_hips_pos"]


@pytest.mark.parametrize("field", FIELDS + ["history_local_rot", "history_hips_pos", "path"])
@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_nan_or_inf_anywhere_is_an_input_error(tiny, walk_req, walk_takes, field, bad):
    take = walk_takes[0]
    base = dataclasses.replace(walk_req, history_local_rot=take["std_local_rot"][20:40].astype(float),
                               history_hips_pos=take["std_world_pos"][20:40, 0].astype(float),
                               path=take["std_root_pos"][40:71].astype(float), tau=0.5)
    a = np.array(getattr(base, field), dtype=float, copy=True)
    a.reshape(-1)[len(a.reshape(-1)) // 2] = bad
    with pytest.raises(InputError, match=f"{field} contains NaN or infinite"):
        tiny.fill([walk_req, dataclasses.replace(base, **{field: a})], 30.0)


@pytest.mark.parametrize("field, value, pattern", [
    ("duration_s", float("nan"), "positive"),
    ("duration_s", float("inf"), "positive"),
    ("tau", float("nan"), r"tau must be in \[0, 1\]"),
    ("tau", 1.5, r"tau must be in \[0, 1\]"),
    ("style", "dancing", "unknown style 'dancing'; choose 'AUTO' or one of: normal"),
    ("style_strength", -0.1, r"style_strength must be in \[0, 1\]"),
    ("style_strength", 1.5, r"style_strength must be in \[0, 1\]"),
    ("style_strength", float("nan"), r"style_strength must be in \[0, 1\]"),
    ("style_strength", "strong", r"style_strength must be a number"),
    ("start_local_rot", np.zeros((J, 4)), "zero-length quaternion"),
    ("start_local_rot", np.ones((J - 1, 4)), r"shape \(20, 4\), expected \(21, 4\)"),
    ("target_hips_pos", np.ones(2), r"expected \(3\)"),
    ("path", np.zeros((1, 3)), "at least 2 points"),
    ("start_hips_pos", np.array([1e6, 0, 0]), "scene scale"),
    ("floor_height", float("nan"), "floor_height must be a finite height"),
    ("floor_height", "low", "floor_height must be a height in metres"),
    ("floor_height", 5.0, "at or above the hips of a key"),
])
def test_bad_fields_give_clear_input_errors(tiny, walk_req, field, value, pattern):
    with pytest.raises(InputError, match=pattern):
        tiny.fill([dataclasses.replace(walk_req, **{field: value})], 30.0)


def test_history_lengths_must_agree(tiny, walk_req):
    r = dataclasses.replace(walk_req, history_local_rot=np.tile(walk_req.start_local_rot, (5, 1, 1)),
                            history_hips_pos=np.zeros((4, 3)))
    with pytest.raises(InputError, match="5 frames but history_hips_pos 4"):
        tiny.fill([r], 30.0)


@pytest.mark.parametrize("fps", [0.0, -24.0, float("nan"), "fast"])
def test_bad_fps(tiny, walk_req, fps):
    with pytest.raises(InputError, match="fps must be a positive number"):
        tiny.fill([walk_req], fps)


def test_not_a_request(tiny):
    with pytest.raises(InputError, match="expected a GapRequest"):
        tiny.fill([{"duration_s": 1.0}], 30.0)


def test_empty_request_list(tiny):
    assert tiny.fill([], 30.0) == []


def test_auto_style_any_case_and_unnormalised_quaternions(tiny, walk_req):
    a, = tiny.fill([walk_req], 30.0)
    b, = tiny.fill([dataclasses.replace(walk_req, style="auto", start_local_rot=3.0 * walk_req.start_local_rot,
                                        target_local_rot=-0.5 * walk_req.target_local_rot)], 30.0)
    np.testing.assert_allclose(np.abs(np.sum(a.local_rot * b.local_rot, -1)), 1.0, atol=1e-9)
    np.testing.assert_allclose(a.hips_pos, b.hips_pos, atol=1e-9)


def test_model_nan_is_an_inference_error_and_never_returned(tiny, walk_req, monkeypatch):
    from model_runtime.features import OUTPUT
    real = tiny.session.run
    col = OUTPUT.offset("pose.ego.fwd") + 3 * SKELETON.index("Spine")

    def poisoned(X):
        Y = real(X)
        if X.shape[0] > 1:                 # rows are sorted longest first: row 1 is the 0.5 s gap
            Y[1, col] = np.nan
        return Y

    monkeypatch.setattr(tiny.session, "run", poisoned)
    with pytest.raises(InferenceError, match=r"gap\(s\) \[1\]"):
        tiny.fill([walk_req, dataclasses.replace(walk_req, duration_s=0.5)], 30.0,
                  options=FillOptions(time_scales=(1.0,)))
