"""The per-step rules of the runtime loop on hand-made inputs.

Rules: docs/features.md §Contacts, §Bi-directional blend lambda, §Phase update, §Buffer interpolation.
"""
from __future__ import annotations

import numpy as np
import pytest

from model_runtime import blend, phase
from model_runtime import trajectory as tr
from model_runtime.types import FillOptions
from tests.runtime import reference_rollout


# ---------------------------------------- bi-directional lambda (docs/features.md §Bi-directional blend lambda)
def test_lambda_quadratic_is_the_squared_clamped_progress():
    e = np.array([-0.1, 0.0, 0.25, 0.5, 1.0, 1.5])
    np.testing.assert_allclose(blend.bidirectional_lambda(e, 1.0), [0.0, 0.0, 0.0625, 0.25, 1.0, 1.0])
    np.testing.assert_allclose(blend.bidirectional_lambda(0.5, 2.0), 0.0625)


def test_lambda_smoothstep_option():
    x = np.array([0.0, 0.25, 0.5, 0.75, 1.0])
    np.testing.assert_allclose(blend.bidirectional_lambda(x, 1.0, "smoothstep"), [0.0, 0.125, 0.5, 0.875, 1.0])
    a, b = blend.bidirectional_lambda(np.array([0.5 - 1e-9, 0.5 + 1e-9]), 1.0, "smoothstep")
    assert abs(a - b) < 1e-8, "smooth step must be continuous at 1/2"


def test_lambda_switch_off_gives_zero():
    assert np.all(blend.bidirectional_lambda(np.linspace(0, 2, 9), 1.0, enabled=False) == 0.0)


def test_lambda_unknown_schedule_is_refused():
    with pytest.raises(ValueError):
        blend.bidirectional_lambda(0.5, 1.0, "cubic")
    with pytest.raises(ValueError):
        FillOptions(lambda_schedule="cubic")


# ---------------------------------------------------------------- contacts (docs/features.md §Contacts)
def test_contact_smoothing_clamps_then_skewed_smoothstep_power_3():
    raw = np.array([-0.3, 0.0, 0.25, 0.5, 0.75, 1.0, 1.4])
    want = [0.0, 0.0, 0.5 * 0.5 ** 3, 0.5, 1 - 0.5 * 0.5 ** 3, 1.0, 1.0]
    np.testing.assert_allclose(blend.smooth_contacts(raw), want)
    x = np.linspace(0, 1, 101)
    y = blend.smooth_contacts(x)
    assert np.all(np.diff(y) >= 0), "monotone"
    np.testing.assert_allclose(y + y[::-1], 1.0, atol=1e-12)   # point-symmetric about (1/2, 1/2)


def test_contact_power_is_a_parameter():
    np.testing.assert_allclose(blend.smooth_contacts(0.25, power=2.0), 0.5 * 0.5 ** 2)


# ------------------------------------------------ position smoothing (docs/features.md §Pose decoding and smoothing)
def test_position_smoothing_is_half_way_between_integrated_and_predicted():
    prev, v, pred = np.array([1.0, 0.0, 0.0]), np.array([3.0, 0.0, 0.0]), np.array([2.0, 1.0, 0.0])
    np.testing.assert_allclose(blend.smooth_position(prev, v, pred, 0.5, 1 / 30), [1.55, 0.5, 0.0])
    np.testing.assert_allclose(blend.smooth_position(prev, v, pred, 1.0, 1 / 30), pred)


def test_root_blend_lerps_positions_and_slerps_facing():
    ego = (np.array([[0.0, 0, 0]]), np.array([[0.0, 0, 1]]), np.array([[1.0, 0, 0]]))
    goal = (np.array([[2.0, 0, 0]]), np.array([[1.0, 0, 0]]), np.array([[0.0, 0, 1]]))
    p, f, v = reference_rollout.blend_root(ego, goal, np.array([0.5]))
    np.testing.assert_allclose(p, [[1.0, 0, 0]])
    np.testing.assert_allclose(f, [[np.sqrt(0.5), 0, np.sqrt(0.5)]], atol=1e-12)
    np.testing.assert_allclose(v, [[0.5, 0, 0.5]])


# ---------------------------------------------------------------- phase update (docs/features.md §Phase update)
def circular_error(phi, want):
    """Distance in cycles on the unit circle."""
    d = np.mod(np.asarray(phi) - np.asarray(want), 1.0)
    return np.minimum(d, 1.0 - d)


def test_phase_grows_by_f_dt_when_prediction_agrees():
    f, phi0 = 1.7, 0.3
    u = phase.phase_vector(phi0)
    for n in range(1, 40):
        pred_phi = phi0 + f * n / 30
        pred = np.concatenate([0.8 * phase.phase_vector(pred_phi), [0.8, f]])
        u, A, F = phase.update(u, pred, 1 / 30, 0.5)
        assert A == pytest.approx(0.8) and F == pytest.approx(f)
    assert circular_error(phase.phase_value(u), phi0 + f * 39 / 30) < 1e-9


def test_phase_moves_halfway_to_the_prediction_with_wrap():
    # phi_adv = 0.9 (no frequency), prediction 0.1: wrap(0.1 - 0.9) = 0.2 -> 0.9 + 0.1 = 0.0
    u, A, F = phase.update(phase.phase_vector(0.9), np.concatenate([phase.phase_vector(0.1), [0.5, 0.0]]))
    assert circular_error(phase.phase_value(u), 0.0) < 1e-9
    # advance first: phi = 0.2, f = 3 Hz -> phi_adv = 0.3; prediction 0.5 -> 0.4
    u, A, F = phase.update(phase.phase_vector(0.2), np.array([*phase.phase_vector(0.5), -0.7, -3.0]), 1 / 30, 0.5)
    assert phase.phase_value(u) == pytest.approx(0.4, abs=1e-9)
    assert A == pytest.approx(0.7) and F == pytest.approx(3.0), "amplitude and frequency are absolute values"


def test_phase_stability_weight_and_missing_prediction():
    u, _, _ = phase.update(phase.phase_vector(0.0), np.array([*phase.phase_vector(0.2), 1.0, 0.0]), stability=0.25)
    assert phase.phase_value(u) == pytest.approx(0.05, abs=1e-9)
    u, _, _ = phase.update(phase.phase_vector(0.1), np.array([0.0, 0.0, 0.0, 6.0]), 1 / 30)
    assert phase.phase_value(u) == pytest.approx(0.3, abs=1e-9), "zero (x, y) only advances"


def test_phase_update_is_batched():
    u = phase.phase_vector(np.array([[0.1, 0.6], [0.3, 0.95]]))
    pred = np.concatenate([phase.phase_vector(np.array([[0.2, 0.7], [0.4, 0.05]])),
                           np.ones((2, 2, 1)), np.zeros((2, 2, 1))], -1)
    un, A, F = phase.update(u, pred)
    assert np.all(circular_error(phase.phase_value(un), [[0.15, 0.65], [0.35, 0.0]]) < 1e-9)


# ------------------------------------------------ buffer interpolation (docs/features.md §Buffer interpolation)
def test_phase_interpolation_rotates_forward_and_lerps_amplitude():
    u, A, F = phase.interpolate(phase.phase_vector(0.9), phase.phase_vector(0.1), 1.0, 2.0, 0.5, 1.5, 0.4)
    assert phase.phase_value(u) == pytest.approx(0.98, abs=1e-9)      # delta = 0.2 forward, not -0.8
    assert A == pytest.approx(1.4) and F == pytest.approx(0.9)
    u, *_ = phase.interpolate(phase.phase_vector(0.1), phase.phase_vector(0.05), 0, 0, 0, 0, 0.5)
    assert phase.phase_value(u) == pytest.approx(0.575, abs=1e-9)     # wrap to [0, 1): delta = 0.95


def _buffer_with_keys():
    buf = np.full((1, tr.SAMPLES, 9), np.nan)
    for k, s in enumerate(range(tr.PIVOT, tr.SAMPLES, tr.KEY_STEP)):
        ang = 0.3 * k
        buf[0, s] = [k, 0, 2 * k, np.sin(ang), 0, np.cos(ang), k * k, 0, -k]
    buf[0, :tr.PIVOT] = 7.0
    return buf


def test_root_buffer_interpolation_between_keys():
    buf = _buffer_with_keys()
    keys_before = buf[0, tr.PIVOT::tr.KEY_STEP].copy()
    tr.interpolate_between_keys(buf)
    np.testing.assert_array_equal(buf[0, tr.PIVOT::tr.KEY_STEP], keys_before)
    assert np.all(buf[0, :tr.PIVOT] == 7.0), "the past is not touched"
    s = tr.PIVOT + 5 + 2                  # between keys 1 and 2, w = 0.4
    np.testing.assert_allclose(buf[0, s, tr.POS], [1.4, 0, 2.8])
    np.testing.assert_allclose(buf[0, s, tr.VEL], [1 + 0.4 * 3, 0, -1.4])
    f = 0.6 * np.array([np.sin(0.3), 0, np.cos(0.3)]) + 0.4 * np.array([np.sin(0.6), 0, np.cos(0.6)])
    np.testing.assert_allclose(buf[0, s, tr.FWD], f / np.linalg.norm(f))
    assert not np.any(np.isnan(buf))


def test_shift_moves_every_sample_one_frame_back():
    buf = np.arange(tr.SAMPLES, dtype=float)[None, :, None].repeat(9, -1)
    tr.shift(buf)
    np.testing.assert_array_equal(buf[0, :-1, 0], np.arange(1, tr.SAMPLES))
    assert buf[0, -1, 0] == tr.SAMPLES - 1


def test_trajectory_control_tau_blends_from_the_pivot_on():
    buf = np.zeros((2, tr.SAMPLES, 9))
    buf[..., tr.FWD] = [0, 0, 1.0]
    want = np.zeros((2, tr.SAMPLES - tr.PIVOT, 9))
    want[..., tr.POS] = [1.0, 0, 0]
    want[..., tr.FWD] = [1.0, 0, 0]
    want[..., tr.VEL] = [0, 0, 2.0]
    tr.blend_toward(buf, want, np.array([0.0, 0.5]))
    assert np.all(buf[0, :, tr.POS] == 0) and np.all(buf[0, :, tr.FWD] == [0, 0, 1.0]), "tau = 0 leaves it"
    assert np.all(buf[1, :tr.PIVOT, tr.POS] == 0), "the past is not touched"
    np.testing.assert_allclose(buf[1, tr.PIVOT:, tr.POS], [[0.5, 0, 0]] * 31)
    np.testing.assert_allclose(buf[1, tr.PIVOT:, tr.FWD], [[np.sqrt(.5), 0, np.sqrt(.5)]] * 31, atol=1e-12)
    np.testing.assert_allclose(buf[1, tr.PIVOT:, tr.VEL], [[0, 0, 1.0]] * 31)


def test_trajectory_correction_of_future_keys():
    buf = np.zeros((1, tr.SAMPLES, 9))
    buf[..., tr.FWD] = [0, 0, 1.0]
    keys = (np.ones((1, 6, 3)), np.broadcast_to([1.0, 0, 0], (1, 6, 3)), np.full((1, 6, 3), 2.0))
    tr.correct_keys(buf, keys, 0.5)
    np.testing.assert_allclose(buf[0, tr.FUTURE_KEY_SAMPLES, tr.POS], 0.5)
    np.testing.assert_allclose(buf[0, tr.FUTURE_KEY_SAMPLES, tr.VEL], 1.0)
    np.testing.assert_allclose(buf[0, tr.FUTURE_KEY_SAMPLES, tr.FWD], [[np.sqrt(.5), 0, np.sqrt(.5)]] * 6,
                               atol=1e-12)
    assert np.all(buf[0, tr.PIVOT + 1, tr.POS] == 0), "only the keys"
    tr.correct_keys(buf, keys, 1.0)
    np.testing.assert_allclose(buf[0, tr.FUTURE_KEY_SAMPLES, tr.POS], 1.0)


# ---------------------------------------------------------------- desired root motion
def test_straight_line_reaches_the_target_at_the_duration_and_holds():
    t = np.array([0.0, 0.5, 1.0, 1.5])
    d = tr.straight_line(t, np.zeros(3), np.array([0, 0, 1.0]), np.array([2.0, 0, 0]), np.array([1.0, 0, 0]), 1.0)
    np.testing.assert_allclose(d[:, tr.POS], [[0, 0, 0], [1, 0, 0], [2, 0, 0], [2, 0, 0]])
    np.testing.assert_allclose(d[:, tr.VEL], [[2, 0, 0], [2, 0, 0], [0, 0, 0], [0, 0, 0]])
    np.testing.assert_allclose(d[1, tr.FWD], [np.sqrt(.5), 0, np.sqrt(.5)], atol=1e-12)


def test_path_is_followed_at_constant_speed_and_bent_onto_the_keys():
    path = np.array([[0.0, 0.3, 0.0], [1.0, 0.3, 0.0], [1.0, 0.3, 1.0]])    # an L, 2 m long, above the floor
    t = np.linspace(0, 2, 5)
    d = tr.along_path(t, path, np.zeros(3), np.array([1.0, 0, 0]), np.array([1.0, 0, 1.0]), np.array([0, 0, 1.0]),
                      2.0)
    np.testing.assert_allclose(d[:, tr.POS], [[0, 0, 0], [0.5, 0, 0], [1, 0, 0], [1, 0, 0.5], [1, 0, 1]],
                               atol=1e-12)
    np.testing.assert_allclose(d[0, tr.FWD], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(d[-1, tr.FWD], [0, 0, 1], atol=1e-12)
    np.testing.assert_allclose(np.linalg.norm(d[:-1, tr.VEL], axis=-1), 1.0)
    shifted = tr.along_path(t, path + [0.2, 0, 0.1], np.zeros(3), np.array([1.0, 0, 0]), np.array([1.0, 0, 1.0]),
                            np.array([0, 0, 1.0]), 2.0)
    np.testing.assert_allclose(shifted[[0, -1]][:, tr.POS], [[0, 0, 0], [1, 0, 1]], atol=1e-12)
