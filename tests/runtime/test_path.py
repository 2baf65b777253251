"""Root paths: arc-length resampling and fitting a drawn curve between two keyed roots."""
from __future__ import annotations

import numpy as np
import pytest

from model_runtime.errors import InputError
from model_runtime.path import fit_path, path_length, path_tangents, resample_path


def spacing(p):
    return np.linalg.norm(np.diff(p, axis=0), axis=-1)


def quarter_circle(k=7, r=2.0):
    t = np.linspace(0, np.pi / 2, k) ** 1.7 / (np.pi / 2) ** 0.7   # uneven spacing on purpose
    return np.stack([r * np.cos(t), np.zeros_like(t), r * np.sin(t)], -1)


def test_resample_is_even_by_arc_length_and_keeps_the_ends():
    p = np.array([[0, 0, 0], [1, 0, 0], [1, 0, 3], [1, 0, 3], [2, 0, 3.0]])   # includes a repeated point
    out = resample_path(p, 11)
    assert out.shape == (11, 3)
    assert np.allclose(spacing(out), 0.5)
    assert np.allclose(out[0], p[0]) and np.allclose(out[-1], p[-1])
    assert path_length(out) == pytest.approx(path_length(p))
    # every resampled point lies on the polyline (here: on one of its axis-aligned legs)
    on = [(abs(q[2]) < 1e-12) or (abs(q[0] - 1) < 1e-12) or (abs(q[2] - 3) < 1e-12) for q in out]
    assert all(on)


def test_resample_dense_circle_is_even():
    t = np.sort(np.random.default_rng(0).uniform(0, 2 * np.pi, 2000))
    circle = np.stack([np.cos(t), np.zeros_like(t), np.sin(t)], -1)
    out = resample_path(circle, 50)
    s = spacing(out)
    assert s.std() / s.mean() < 0.01


def test_zero_length_path_repeats_the_point():
    out = resample_path(np.array([[1.0, 2, 3], [1, 2, 3]]), 4)
    assert np.allclose(out, [1, 2, 3])


def test_fit_path_runs_from_start_root_to_target_root():
    a, b = np.array([0.0, 0, 0]), np.array([2.0, 0, 2.0])
    out = fit_path(quarter_circle() + [-2.0, 0.5, 0.0], a + [0, 0, 0], b, 25)   # off the ground, shifted
    assert np.allclose(out[0], a) and np.allclose(out[-1], b)
    assert np.allclose(out[:, 1], 0.0)                       # flattened onto the ground
    s = spacing(out)
    assert s.std() / s.mean() < 0.02


def test_fit_path_keeps_a_curve_that_already_matches():
    c = quarter_circle(k=400)
    out = fit_path(c, c[0], c[-1], 30)
    ref = resample_path(c, 30)
    assert np.abs(out - ref).max() < 1e-9


def test_fit_path_stretches_a_short_curve_and_squeezes_a_long_one_along_itself():
    a, b = np.array([0.0, 0, 0]), np.array([4.0, 0, 0])
    for end in (2.0, 8.0):                                   # drawn half / twice the key distance
        line = np.stack([np.linspace(0, end, 9), np.zeros(9), np.zeros(9)], -1)
        out = fit_path(line, a, b, 17)
        assert np.allclose(out, np.stack([np.linspace(0, 4, 17), np.zeros(17), np.zeros(17)], -1))


def test_fit_path_shifts_a_parallel_curve_and_keeps_its_bend():
    a, b = np.array([0.0, 0, 0]), np.array([0.0, 0, 4.0])
    z = np.linspace(0, 4, 401)
    bend = np.stack([np.sin(np.pi * z / 4) + 3.0, np.zeros_like(z), z], -1)   # an arc 3 m to the side
    out = fit_path(bend, a, b, 41)
    zz = np.linspace(0, 4, 41)
    assert np.abs(out[:, 0] - np.sin(np.pi * out[:, 2] / 4)).max() < 1e-3  # same bend, shifted onto the keys
    assert np.abs(out[:, 2] - zz).max() < 0.1


def test_fit_path_accepts_a_curve_drawn_backwards():
    c = quarter_circle(k=200)
    fwd = fit_path(c, c[0], c[-1], 20)
    back = fit_path(c[::-1], c[0], c[-1], 20)
    assert np.abs(fwd - back).max() < 1e-9


def test_fit_path_closed_loop_between_equal_roots_stays_a_loop():
    t = np.linspace(0, 2 * np.pi, 361)
    loop = np.stack([np.sin(t), np.zeros_like(t), 1 - np.cos(t)], -1)   # starts and ends at the origin
    out = fit_path(loop, np.zeros(3), np.zeros(3), 37)
    assert np.allclose(out[0], 0) and np.allclose(out[-1], 0)
    assert path_length(out) == pytest.approx(2 * np.pi, rel=0.01)
    assert np.abs(np.linalg.norm(out - [0, 0, 1], axis=-1) - 1).max() < 1e-3


def test_zero_length_curve_gives_the_straight_line():
    out = fit_path(np.array([[5.0, 0, 5], [5.0, 0, 5]]), np.zeros(3), np.array([1.0, 0, 0]), 5)
    assert np.allclose(out[:, 0], np.linspace(0, 1, 5))


def test_tangents_point_along_the_path():
    c = resample_path(quarter_circle(k=500), 40)
    tan = path_tangents(c)
    assert np.allclose(np.linalg.norm(tan, axis=-1), 1)
    radial = c / np.linalg.norm(c, axis=-1, keepdims=True)
    assert np.abs(np.sum(tan[1:-1] * radial[1:-1], -1)).max() < 0.01


@pytest.mark.parametrize("bad", [np.zeros((1, 3)), np.zeros((4, 2)), np.array([[0, 0, 0], [np.nan, 0, 0]])])
def test_bad_paths_raise_input_errors(bad):
    with pytest.raises(InputError):
        resample_path(bad, 5)
    with pytest.raises(InputError):
        fit_path(bad, np.zeros(3), np.ones(3), 5)


def test_bad_sample_count():
    with pytest.raises(InputError, match="n >= 2"):
        resample_path(np.eye(3), 1)
