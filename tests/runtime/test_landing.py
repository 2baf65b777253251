"""Landing: the first generated frame continues from the start key and the motion meets the target key."""
from __future__ import annotations

import numpy as np
import pytest

from model_runtime import landing, quat
from model_runtime.skeleton import SKELETON

GAPS = ((10, 15), (40, 30), (20, 45), (60, 60))


def _synthetic(K, rng):
    t = np.arange(1, K + 1) / 30
    w = rng.normal(size=(SKELETON.n_joints, 3))
    ang = np.linalg.norm(w, axis=-1)
    rot = quat.from_axis_angle(w / ang[:, None], ang[None] * t[:, None])
    pos = np.stack([t, 0.9 + 0.05 * np.sin(6 * t), 0.3 * t], -1)
    return t, rot, pos


@pytest.mark.parametrize("K", [4, 9, 30, 119])
def test_land_removes_both_residuals_and_leaves_the_middle(K):
    rng = np.random.default_rng(K)
    t, rot, pos = _synthetic(K, rng)
    T = (K + 1) / 30
    q0 = quat.normalize(quat.identity((SKELETON.n_joints,)) + 0.3 * rng.normal(size=(SKELETON.n_joints, 4)))
    q1 = quat.normalize(rot[-1] + 0.3 * rng.normal(size=rot[-1].shape))
    p0, p1 = np.array([-0.2, 0.8, 0.1]), pos[-1] + [0.3, -0.1, 0.2]
    r2, p2 = landing.land(rot, pos, t, q0, p0, q1, p1, T, window_s=0.4)
    d_end, r_end, d_start, r_start = landing.residuals(r2, p2, t, q0, p0, q1, p1, T)
    assert np.max(np.abs(d_end[..., 1:])) < 1e-9 and np.max(np.abs(d_start[..., 1:])) < 1e-9
    assert np.max(np.abs(r_end)) < 1e-12 and np.max(np.abs(r_start)) < 1e-12
    if K >= 2 * 12 + 2:
        mid = slice(13, K - 13)
        np.testing.assert_allclose(np.abs(np.sum(r2[mid] * rot[mid], -1)), 1.0, atol=1e-12)
        np.testing.assert_allclose(p2[mid], pos[mid])


def test_land_handles_a_non_integer_last_interval():
    rng = np.random.default_rng(1)
    t, rot, pos = _synthetic(20, rng)
    T = t[-1] + 0.4 / 30                    # the target key 0.4 frames after the last generated frame
    q1 = quat.normalize(rot[-1] + 0.2)
    r2, p2 = landing.land(rot, pos, t, rot[0], pos[0] - [0.03, 0, 0], q1, pos[-1] + 0.1, T)
    d_end, r_end, _, _ = landing.residuals(r2, p2, t, rot[0], pos[0] - [0.03, 0, 0], q1, pos[-1] + 0.1, T)
    assert np.max(np.abs(d_end[..., 1:])) < 1e-9 and np.max(np.abs(r_end)) < 1e-12


def test_ease_weights_are_c1_and_linear_on_the_last_interval():
    x = np.linspace(0, 1, 1001)
    w = landing.ease_weights(x, 0.2, 0.9, 1.0)
    assert w[0] == 0 and w[-1] == pytest.approx(1.0) and np.all(np.diff(w) >= 0)
    slope = np.diff(w) / np.diff(x)
    assert np.max(np.abs(np.diff(slope))) < 0.02, "no kink"
    lin = x >= 0.9
    assert np.allclose(np.diff(slope[lin[:-1]][:-1]), 0.0, atol=1e-9)


def _gaps(takes, key_request, **kw):
    return [key_request(t, s, L, **kw) for t in takes for s, L in GAPS if s + L < len(t["std_local_rot"])]


@pytest.mark.parametrize("foot_ik", [False, True])
def test_validation_gaps_meet_both_keys_exactly(tiny, walk_takes, key_request, key_residuals, foot_ik):
    reqs = _gaps(walk_takes[:3], key_request, foot_ik=foot_ik)
    for req, res in zip(reqs, tiny.fill(reqs, 30.0), strict=False):
        rot_end, pos_end, rot_start, pos_start = key_residuals(res, req)
        assert max(rot_end, rot_start) < 1e-6 and max(pos_end, pos_start) < 1e-9


def _steps(seq_q, seq_p):
    """Per-frame change: mean joint angle (rad) and Hips distance (m) of consecutive frames (F-1,)."""
    seq_q = quat.unroll(seq_q, axis=0)
    return quat.angle_between(seq_q[1:], seq_q[:-1]).mean(-1), np.linalg.norm(seq_p[1:] - seq_p[:-1], axis=-1)


def _gt_steps(take, s, L):
    q = quat.normalize(take["std_local_rot"][s:s + L + 1].astype(float))
    return _steps(q, take["std_world_pos"][s:s + L + 1, 0].astype(float))


def _atypical_key_steps(ang, dist):
    """Which of the two key steps (start, target) exceed the 90th percentile of the gap's interior steps."""
    pa, pd = np.percentile(ang[1:-1], 90), np.percentile(dist[1:-1], 90)
    return [bool(ang[i] > pa or dist[i] > pd + 1e-4) for i in (0, -1)]


def _key_gaps(model, varied_takes, walk_takes, key_request):
    takes = walk_takes[:3] + varied_takes
    gaps = [(t, s, L) for t in takes for s, L in GAPS if s + L < len(t["std_local_rot"])]
    reqs = [key_request(t, s, L) for t, s, L in gaps]
    for req, res, (take, s, L) in zip(reqs, model.fill(reqs, 30.0), gaps, strict=False):
        q = np.concatenate([quat.normalize(req.start_local_rot)[None], res.local_rot,
                            quat.normalize(req.target_local_rot)[None]])
        p = np.concatenate([req.start_hips_pos[None], res.hips_pos, req.target_hips_pos[None]])
        yield f"{take['name']} frames {s}+{L}", _steps(q, p), _gt_steps(take, s, L)


@pytest.mark.needs_model
def test_no_pop_at_either_key_on_validation_takes(model, varied_takes, walk_takes, key_request):
    """The steps start key -> first frame and last frame -> target key are typical of the generated motion: over
    the validation gaps, the share of key steps above the 90th percentile of their gap's own per-frame changes
    (mean joint rotation, Hips distance) is at most 10 points above the real motion's share on the same gaps.
    (That the motion itself is not wild, which would make any step look typical, is the next test; the Hips'
    steadiness is the one after.)"""
    above, real_above, n = [], 0, 0
    for name, (ang, dist), (g_ang, g_dist) in _key_gaps(model, varied_takes, walk_takes, key_request):
        n += 2
        real_above += sum(_atypical_key_steps(g_ang, g_dist))
        for which, bad in zip(("start", "target"), _atypical_key_steps(ang, dist), strict=False):
            if bad:
                i = 0 if which == "start" else -1
                above.append(f"{name} at the {which} key: {np.degrees(ang[i]):.2f} deg {100 * dist[i]:.1f} cm")
    print(f"\nkey steps above their gap's p90: {len(above)} of {n} (real motion {real_above})")
    assert len(above) / n <= real_above / n + 0.1, (f"{len(above)} of {n} key steps above p90 (real motion: "
                                                      f"{real_above}):\n" + "\n".join(above))


@pytest.mark.needs_model
def test_joint_motion_is_not_wild_on_validation_takes(model, varied_takes, walk_takes, key_request):
    """The joint rotations' mean per-frame change is at most twice the real motion's between the same keys."""
    wild = [f"{name}: mean step {np.degrees(ang.mean()):.2f} deg, real {np.degrees(g_ang.mean()):.2f} deg"
            for name, (ang, _), (g_ang, _) in _key_gaps(model, varied_takes, walk_takes, key_request)
            if ang.mean() > 2 * g_ang.mean()]
    assert not wild, "\n".join(wild)


@pytest.mark.needs_model
def test_hips_are_as_steady_as_the_real_motion_on_validation_takes(model, varied_takes, walk_takes, key_request):
    """The Hips' mean per-frame change is at most twice the real motion's between the same keys (+1 mm)."""
    wild = [f"{name}: Hips mean step {100 * dist.mean():.2f} cm, real {100 * g_dist.mean():.2f} cm"
            for name, (_, dist), (_, g_dist) in _key_gaps(model, varied_takes, walk_takes, key_request)
            if dist.mean() > 2 * g_dist.mean() + 1e-3]
    assert not wild, "\n".join(wild)


@pytest.mark.parametrize("K", [1, 2, 3])
def test_short_gaps_land_on_the_interpolation_of_the_keys_when_the_motion_is_linear(K):
    """With one to three frames there is no room to ease: a motion that is the keys' interpolation plus a
    constant offset lands exactly on the interpolation; any motion ends up finite and unit."""
    t = np.arange(1, K + 1) / 30
    T = (K + 1) / 30
    rng = np.random.default_rng(K)
    q0 = quat.normalize(rng.normal(size=(SKELETON.n_joints, 4)))
    q1 = quat.normalize(q0 + 0.2 * rng.normal(size=q0.shape))
    p0, p1 = np.zeros(3), np.array([0.1, 0.0, 0.2])
    interp_p = p0 + (p1 - p0) * (t / T)[:, None]
    interp_q = quat.slerp(q0[None], q1[None], (t / T)[:, None])
    r2, p2 = landing.land(interp_q, interp_p + [0.05, -0.02, 0.3], t, q0, p0, q1, p1, T)
    np.testing.assert_allclose(p2, interp_p, atol=1e-12)
    assert np.all(np.isfinite(r2)) and np.allclose(np.linalg.norm(r2, axis=-1), 1.0)
    np.testing.assert_allclose(np.abs(np.sum(r2 * interp_q, -1)), 1.0, atol=1e-9)
