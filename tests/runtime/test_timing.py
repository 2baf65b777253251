"""Timing: retiming a time-scale candidate, its cost, and the choice among candidates."""
from __future__ import annotations

import numpy as np
import pytest

from model_runtime import quat, timing
from model_runtime.skeleton import SKELETON

J = SKELETON.n_joints
DT = 1.0 / 30


def _line(times, start, end, T):
    return start + (end - start) * (times / T)[:, None]


@pytest.mark.parametrize("scale", [0.75, 1.25, 1.5])
def test_retime_maps_told_time_onto_the_real_gap(scale):
    T, K = 2.0, 59
    told = T * scale
    M = int(np.ceil(told * 30 - 1e-6)) - 1
    p0, p1 = np.array([0.0, 0.9, 0.0]), np.array([0.0, 0.9, 4.0])
    t_told = np.arange(1, M + 1) * DT
    hips = _line(t_told, p0, p1, told)                        # constant speed over the told time
    axis = np.array([0.0, 1.0, 0.0])
    ang = np.pi / 2 * t_told / told                           # a joint turning at constant rate
    rot = np.repeat(quat.from_axis_angle(axis, ang)[:, None], J, 1)
    q0 = quat.identity((J,))
    q1 = np.repeat(quat.from_axis_angle(axis, np.pi / 2)[None], J, 0)
    contacts = np.ones((M, 5)) * 0.5
    fwd = np.repeat([[0.0, 0.0, 1.0]], M, 0)
    q, p, c, f = timing.retime(scale, rot, hips, contacts, fwd, (q0, p0, q1, p1), T, K, DT)
    t = np.arange(1, K + 1) * DT
    assert q.shape == (K, J, 4) and p.shape == (K, 3) and c.shape == (K, 5) and f.shape == (K, 3)
    np.testing.assert_allclose(p, _line(t, p0, p1, T), atol=1e-9)     # arrives at the real end, on time
    want = quat.from_axis_angle(axis, np.pi / 2 * t / T)
    np.testing.assert_allclose(np.abs(np.sum(q[:, 0] * want, -1)), 1.0, atol=1e-9)
    np.testing.assert_allclose(np.linalg.norm(f, axis=1), 1.0)


def _progress_path(p, D=3.0):
    return np.stack([np.zeros_like(p), np.full_like(p, 0.9), D * p], -1)


def test_cost_is_zero_on_time_and_grows_with_overshoot_backtrack_and_shortfall():
    s, e = np.array([0.0, 0.9, 0.0]), np.array([0.0, 0.9, 3.0])
    u = np.arange(1, 60) / 60
    on_time = timing.timing_cost(_progress_path(u), s, e)
    early = timing.timing_cost(_progress_path(np.minimum(1.1, u * 1.5) - np.maximum(0, u - 0.8) * 0.5), s, e)
    short = timing.timing_cost(_progress_path(0.8 * u), s, e)
    assert on_time < 0.02
    assert early > on_time + 0.2          # 10 % overshoot and a walk back
    assert short > on_time + 0.15         # 20 % short at the end


def test_cost_ignores_gaps_without_travel():
    s, e = np.array([0.0, 0.9, 0.0]), np.array([0.0, 0.9, 0.2])
    wander = _progress_path(np.sin(np.arange(59)), D=0.2)
    assert timing.timing_cost(wander, s, e) == 0.0


def test_choice_prefers_scale_one_on_ties_and_the_cheapest_otherwise():
    scales = [0.8, 1.0, 1.25]
    assert timing.choose([0.1, 0.1, 0.1], scales, 0.05) == 1
    assert timing.choose([0.3, 0.4, 0.05], scales, 0.05) == 2
    assert timing.choose([0.3, 0.31, 0.4], scales, 0.05) == 1     # 0.01 better is not worth 0.32 octaves (0.016)


def _feet(ankle_xz, ball_xz):
    """(K, 2) ankle and ball tracks of one leg, the other leg standing still -> (K, 2, 2, 2)."""
    K = len(ankle_xz)
    f = np.zeros((K, 2, 2, 2))
    f[:, 0, 0], f[:, 0, 1] = ankle_xz, ball_xz
    f[:, 1, 0], f[:, 1, 1] = [0.3, 0.0], [0.3, 0.15]
    return f


def test_planted_slide_counts_standing_feet_that_move():
    K = 11
    still = np.zeros((K, 2))
    glide = np.zeros((K, 2))
    glide[:, 1] = -0.03 * np.arange(K)              # sliding back 3 cm per frame
    on = np.ones((K, 2))
    assert timing.planted_slide(_feet(still, still + [0, 0.15]), on) == 0.0
    assert timing.planted_slide(_feet(glide, glide + [0, 0.15]), on) == pytest.approx(0.3)
    off = on.copy()
    off[:, 0] = 0.0                                 # a swinging foot may move: no contact, no slide
    assert timing.planted_slide(_feet(glide, glide + [0, 0.15]), off) == 0.0
    half = on.copy()
    half[:, 0] = 0.5
    assert timing.planted_slide(_feet(glide, glide + [0, 0.15]), half) == pytest.approx(0.15)


def test_planted_slide_lets_a_rolling_foot_pivot_on_its_ball():
    K = 11
    ball = np.tile([0.0, 0.15], (K, 1))
    ankle = np.zeros((K, 2))
    ankle[:, 1] = 0.005 * np.arange(K)              # the heel rises and swings toward the held ball
    assert timing.planted_slide(_feet(ankle, ball), np.ones((K, 2))) == 0.0


def test_slide_cost_is_a_share_of_the_key_distance():
    s = np.array([0.0, 0.9, 0.0])
    assert timing.slide_cost(0.2, s, s + [0.0, 0.0, 2.0]) == pytest.approx(0.1)
    assert timing.slide_cost(0.2, s, s + [0.0, 0.3, 0.1]) == pytest.approx(0.2 / timing.MIN_DISTANCE_M)


@pytest.mark.parametrize("weight", [-0.5, float("nan"), float("inf"), "1"])
def test_slide_weight_must_be_a_finite_number_at_least_zero(weight):
    from model_runtime.types import FillOptions

    with pytest.raises(ValueError, match="timing_slide_weight must be a finite number >= 0"):
        FillOptions(timing_slide_weight=weight)
