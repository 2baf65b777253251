"""Resampling from the 30 Hz motion (with the keys at both ends) to any fps: slerp rotations, lerp the rest."""
from __future__ import annotations

import numpy as np

from model_runtime import quat
from model_runtime.resample import resample


def test_resample_slerps_lerps_and_hits_source_samples_exactly():
    axis = np.array([0.0, 1.0, 0.0])
    ts = np.array([0.0, 1 / 30, 2 / 30, 0.09])              # last interval shorter (a non-integer gap)
    ang = np.array([0.0, 0.3, 0.6, 0.8])
    rot = quat.from_axis_angle(axis, ang)[:, None]          # (4, 1, 4)
    rot[2] *= -1                                            # a sign flip must not matter
    pos = np.stack([ts, ts * 2, np.zeros(4)], -1)
    extra = np.array([[0.0], [1.0], [1.0], [0.0]])
    td = np.array([1 / 30, 0.05, 2 / 30 + 0.5 * (0.09 - 2 / 30)])
    r, p, e = resample(ts, rot, pos, extra, td)
    np.testing.assert_allclose(np.abs(r[0, 0]), np.abs(quat.from_axis_angle(axis, 0.3)), atol=1e-12)
    _, a = quat.to_axis_angle(r[1:, 0])
    np.testing.assert_allclose(a, [0.45, 0.7], atol=1e-9)
    np.testing.assert_allclose(p[:, 0], td, atol=1e-12)
    np.testing.assert_allclose(e[:, 0], [1.0, 1.0, 0.5], atol=1e-12)
    assert np.all(np.sum(r[1:] * r[:-1], -1) > 0), "output signs are continuous"
