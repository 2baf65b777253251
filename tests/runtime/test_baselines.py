"""Interpolation baselines: timing, shapes, known curves (numpy only; Blender parity is in tests/blender)."""
from __future__ import annotations

import numpy as np
import pytest

from evaluation import baselines
from model_runtime import quat
from model_runtime.skeleton import SKELETON

J = SKELETON.n_joints


def random_keys(rng):
    q0 = quat.normalize(rng.normal(size=(J, 4)))
    q1 = quat.normalize(rng.normal(size=(J, 4)))
    q1 = np.where(np.sum(q0 * q1, -1, keepdims=True) < 0, -q1, q1)
    return q0, rng.normal(size=3), q1, rng.normal(size=3)


def test_gap_times():
    np.testing.assert_allclose(baselines.gap_times(4), [0.2, 0.4, 0.6, 0.8])
    assert baselines.gap_times(0).shape == (0,)
    for bad in (-1, 2.5):
        with pytest.raises(ValueError, match="n_frames"):
            baselines.gap_times(bad)


def test_linear_slerp_rotates_at_constant_speed():
    n = 9
    axes = quat.normalize(np.random.default_rng(0).normal(size=(J, 3)))
    theta = np.linspace(10.0, 170.0, J)
    q0 = quat.identity((J,))
    q1 = quat.from_axis_angle(axes, np.radians(theta))
    p0, p1 = np.array([0.0, 0.9, 0.0]), np.array([1.0, 0.9, -2.0])
    rot, hips = baselines.interpolate_linear_slerp(q0, p0, -q1, p1, n)  # sign of the key does not matter
    assert rot.shape == (n, J, 4) and hips.shape == (n, 3)
    t = np.arange(1, n + 1) / (n + 1)
    np.testing.assert_allclose(rot, quat.from_axis_angle(axes, np.radians(theta * t[:, None])), atol=1e-12)
    np.testing.assert_allclose(hips, p0 + (p1 - p0) * t[:, None], atol=1e-12)
    empty_rot, empty_hips = baselines.interpolate_linear_slerp(q0, p0, q1, p1, 0)
    assert empty_rot.shape == (0, J, 4) and empty_hips.shape == (0, 3)


def test_bezier_ease_default_is_smoothstep():
    t = np.linspace(0.0, 1.0, 101)
    np.testing.assert_allclose(baselines.bezier_ease(t), 3 * t ** 2 - 2 * t ** 3, atol=1e-12)


@pytest.mark.parametrize("handle", [baselines.BLENDER_HANDLE_CONT_ACCEL, baselines.BLENDER_HANDLE_NO_SMOOTHING, 0.1])
def test_bezier_ease_lies_on_the_flat_handle_bezier(handle):
    u = np.linspace(0.0, 1.0, 57)
    x = 3 * handle * u * (1 - u) ** 2 + 3 * (1 - handle) * u ** 2 * (1 - u) + u ** 3  # parametric curve, forwards
    y = 3 * (1 - u) * u ** 2 + u ** 3
    np.testing.assert_allclose(baselines.bezier_ease(x, handle), y, atol=1e-12)
    t = np.linspace(0.0, 1.0, 41)
    s = baselines.bezier_ease(t, handle)
    np.testing.assert_allclose(s + baselines.bezier_ease(1 - t, handle), 1.0, atol=1e-12)
    assert np.all(np.diff(s) > 0)


def test_bezier_ease_rejects_overlapping_handles():
    with pytest.raises(ValueError, match="handle"):
        baselines.bezier_ease(0.5, handle=0.7)


def test_bezier_interpolation_eases_every_channel_then_normalises():
    rng = np.random.default_rng(1)
    q0, p0, q1, p1 = random_keys(rng)
    n = 12
    rot, hips = baselines.interpolate_bezier_ease(q0, p0, q1, p1, n)
    s = 3 * baselines.gap_times(n) ** 2 - 2 * baselines.gap_times(n) ** 3
    np.testing.assert_allclose(hips, p0 + (p1 - p0) * s[:, None], atol=1e-12)
    raw = q0 + (q1 - q0) * s[:, None, None]
    np.testing.assert_allclose(rot, raw / np.linalg.norm(raw, axis=-1, keepdims=True), atol=1e-12)
    np.testing.assert_allclose(baselines.bezier_ease_channels(q0, q1, n), raw, atol=1e-12)
    # per-channel (nlerp), not a slerp on the eased clock: they differ for large key rotations
    eased_slerp = quat.slerp(q0[None], q1[None], s[:, None])
    assert np.max(np.abs(rot - eased_slerp)) > 1e-3


def test_bezier_interpolation_hemisphere_option():
    rng = np.random.default_rng(2)
    q0, p0, q1, p1 = random_keys(rng)
    same, _ = baselines.interpolate_bezier_ease(q0, p0, q1, p1, 5)
    flipped, _ = baselines.interpolate_bezier_ease(q0, p0, -q1, p1, 5)
    np.testing.assert_allclose(flipped, same, atol=1e-12)
    literal, _ = baselines.interpolate_bezier_ease(q0, p0, -q1, p1, 5, match_hemisphere=False)
    assert np.max(np.abs(literal - same)) > 0.1
    with pytest.raises(ValueError, match="match_hemisphere"):
        baselines.interpolate_bezier_ease(q0, p0, -q0, p1, 3, match_hemisphere=False)  # passes through 0 at t = 1/2


def test_bezier_interpolation_commutes_with_fixed_linear_maps():
    """Why the canonical-space result equals Blender's in bone space: q -> a q b and p -> M p + c."""
    rng = np.random.default_rng(3)
    q0, p0, q1, p1 = random_keys(rng)
    a, b = quat.normalize(rng.normal(size=(J, 4))), quat.normalize(rng.normal(size=(J, 4)))
    m, c = quat.to_matrix(quat.normalize(rng.normal(size=4))), rng.normal(size=3)
    rot, hips = baselines.interpolate_bezier_ease(q0, p0, q1, p1, 7)
    rot2, hips2 = baselines.interpolate_bezier_ease(quat.mul(quat.mul(a, q0), b), m @ p0 + c,
                                                    quat.mul(quat.mul(a, q1), b), m @ p1 + c, 7)
    np.testing.assert_allclose(rot2, quat.mul(quat.mul(a, rot), b), atol=1e-12)
    np.testing.assert_allclose(hips2, hips @ m.T + c, atol=1e-12)


@pytest.mark.parametrize("fn", [baselines.interpolate_linear_slerp, baselines.interpolate_bezier_ease])
def test_baselines_reject_bad_keys(fn):
    q0, p0, q1, p1 = random_keys(np.random.default_rng(4))
    with pytest.raises(ValueError, match="start_local_rot"):
        fn(q0[:5], p0, q1, p1, 4)
    bad = q1.copy()
    bad[3, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        fn(q0, p0, bad, p1, 4)
    with pytest.raises(ValueError, match="zero quaternion"):
        fn(np.zeros_like(q0), p0, q1, p1, 4)
    with pytest.raises(ValueError, match="target_hips"):
        fn(q0, p0, q1, p1[:2], 4)
