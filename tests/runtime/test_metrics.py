"""Metrics on hand-made motions with known answers (numpy only)."""
from __future__ import annotations

import json
import pathlib

import numpy as np
import pytest

from evaluation import baselines, metrics
from model_runtime import motion, quat
from model_runtime.skeleton import HIPS, SKELETON, TOE_JOINTS
from training import bvh

J = SKELETON.n_joints
X, Y, Z = np.eye(3)
FIXTURES = pathlib.Path(__file__).resolve().parents[1] / "fixtures"


def rot(axis, deg):
    return quat.from_axis_angle(np.asarray(axis, dtype=np.float64), np.radians(deg))


def standing_pose() -> np.ndarray:
    """(J, 4) local rotations of an upright pose facing +Z (its left side towards +X).

    Hips: local +X up, +Z forward. Upper body: local +X up, +Z to the left.
    Legs: bones point down. Built from world rotations, converted with ik_local.
    """
    hips = rot(Z, 90)  # x->y, y->-x, z->z
    upper = quat.from_matrix(np.stack([Y, Z, X], axis=-1))  # x->y, y->z, z->x
    world = np.zeros((J, 4))
    for j, name in enumerate(SKELETON.names):
        if name in ("Hips", "Spine"):
            world[j] = hips
        elif name.endswith("_L") and ("Leg" in name or "Foot" in name or "Toes" in name):
            world[j] = rot(Z, -90)
        elif name.endswith("_R") and ("Leg" in name or "Foot" in name or "Toes" in name):
            world[j] = rot(Z, 90)
        else:
            world[j] = upper
    return quat.ik_local(world, SKELETON.parents)


def random_motion(rng, frames=60, wiggle_deg=15.0):
    """(F, J, 4), (F, 3): the standing pose with smooth random joint motion, walking and turning."""
    t = np.arange(frames) / 30.0
    base = standing_pose()
    axes = rng.normal(size=(J, 3))
    axes /= np.linalg.norm(axes, axis=-1, keepdims=True)
    freq = rng.uniform(0.5, 2.0, size=J)
    ang = wiggle_deg * np.sin(2 * np.pi * freq * t[:, None] + rng.uniform(0, 6, size=J))
    local = quat.mul(base, quat.from_axis_angle(axes, np.radians(ang)))
    yaw = rot(Y, rng.uniform(-180, 180) + 40 * t)
    local[:, 0] = quat.mul(yaw, local[:, 0])
    hips = np.stack([rng.uniform(-5, 5) + 1.2 * t, 0.93 + 0.02 * np.sin(6 * t), rng.uniform(-5, 5) + 0.4 * t], -1)
    return local, hips


def world(local, hips):
    return quat.fk(local, hips, SKELETON.offsets, SKELETON.parents)


# ---------------------------------------------------------------- facing and canonicalisation
@pytest.mark.parametrize("yaw", [0.0, 37.0, 90.0, -135.0, 180.0])
def test_facing_of_standing_pose_follows_the_yaw(yaw):
    local = standing_pose()
    local[0] = quat.mul(rot(Y, yaw), local[0])
    pos, _ = world(local, np.array([0.3, 0.9, -2.0]))
    a = np.radians(yaw)
    np.testing.assert_allclose(metrics.facing(pos), [np.sin(a), 0.0, np.cos(a)], atol=1e-9)
    np.testing.assert_allclose(quat.rotate(metrics.root_yaw(local), Z), [np.sin(a), 0.0, np.cos(a)], atol=1e-9)


def test_facing_matches_the_motion_module():
    local, hips = random_motion(np.random.default_rng(10))
    pos, _ = world(local, hips)
    np.testing.assert_allclose(metrics.facing(pos), motion.raw_facing(pos), atol=1e-12)


@pytest.mark.allow_skip(reason="runs once a walk BVH fixture is in tests/fixtures")
def test_facing_points_along_a_real_walk():
    walks = [p for p in sorted(FIXTURES.glob("*walk*.bvh")) if "back" not in p.name]  # forward walks
    if not walks:
        pytest.skip("no walk BVH fixture in tests/fixtures")
    for path in walks:
        take = motion.from_bvh(bvh.read_bvh(path))
        pos, hips = take.world_pos, take.world_pos[:, HIPS]
        step = 15
        d = (hips[step:] - hips[:-step]) * np.array([1.0, 0.0, 1.0])
        moving = np.linalg.norm(d, axis=-1) > 0.1
        d = d[moving] / np.linalg.norm(d[moving], axis=-1, keepdims=True)
        assert np.mean(np.sum(metrics.facing(pos)[:-step][moving] * d, axis=-1)) > 0.9, path.name


def test_canonical_window_is_centred_and_faces_plus_x():
    local, hips = random_motion(np.random.default_rng(0))
    can = metrics.canonicalize_window(local, hips, pivot=9)
    np.testing.assert_allclose(np.mean(can.hips_pos[:, [0, 2]], axis=0), 0.0, atol=1e-12)
    np.testing.assert_allclose(can.hips_pos[:, 1], hips[:, 1], atol=1e-12)
    np.testing.assert_allclose(metrics.facing(can.world_pos[9]), X, atol=1e-9)
    assert not np.allclose(metrics.facing(can.world_pos[30]), X, atol=1e-3)  # only the pivot is aligned


def test_canonical_window_ignores_world_yaw_translation_and_sign_flips():
    rng = np.random.default_rng(1)
    local, hips = random_motion(rng)
    ref = metrics.canonicalize_window(local, hips)
    moved = local.copy()
    moved[:, 0] = quat.mul(rot(Y, 123.0), local[:, 0])
    moved_hips = quat.rotate(rot(Y, 123.0), hips) + np.array([4.0, 0.0, -7.0])
    flips = rng.random(moved.shape[:2]) < 0.3
    flips[0] = False
    moved[flips] *= -1.0
    other = metrics.canonicalize_window(moved, moved_hips)
    np.testing.assert_allclose(other.world_pos, ref.world_pos, atol=1e-9)
    np.testing.assert_allclose(other.world_rot, ref.world_rot, atol=1e-9)
    assert np.all(np.sum(other.local_rot[1:] * other.local_rot[:-1], axis=-1) >= 0)


def test_canonical_window_batches_and_like_reuses_the_transform():
    rng = np.random.default_rng(2)
    a, b = random_motion(rng), random_motion(rng)
    batch = metrics.canonicalize_window(np.stack([a[0], b[0]]), np.stack([a[1], b[1]]))
    single = metrics.canonicalize_window(*b)
    np.testing.assert_allclose(batch.world_pos[1], single.world_pos, atol=1e-12)
    pred = b[0].copy()
    pred[20:40] = quat.mul(pred[20:40], rot(X, 20.0))
    again = metrics.canonicalize_window(pred, b[1], like=single)
    np.testing.assert_allclose(again.world_pos[:20], single.world_pos[:20], atol=1e-12)
    assert not np.allclose(again.world_pos[25], single.world_pos[25])


def test_canonicalize_rejects_wrong_shapes():
    with pytest.raises(ValueError, match="local_rot"):
        metrics.canonicalize_window(np.zeros((10, 3, 4)), np.zeros((10, 3)))
    with pytest.raises(ValueError, match="hips_pos"):
        metrics.canonicalize_window(np.tile(quat.identity((J,)), (10, 1, 1)), np.zeros((9, 3)))


# ---------------------------------------------------------------- normalisation statistics
def test_window_starts_follow_the_lafan_rule():
    assert metrics.window_starts(70) == [0]
    assert metrics.window_starts(71) == [0, 20]
    assert metrics.window_starts(50) == []
    assert metrics.window_starts(131) == [0, 20, 40, 60, 80]


def test_norm_stats_match_direct_computation_and_round_trip(tmp_path):
    rng = np.random.default_rng(3)
    takes = [random_motion(rng, frames=75), random_motion(rng, frames=131), random_motion(rng, frames=40)]
    stats = metrics.compute_norm_stats(takes)
    rows = []
    for local, hips in takes:
        for s in metrics.window_starts(len(local)):
            can = metrics.canonicalize_window(local[s:s + 50], hips[s:s + 50])
            rows.append(can.world_pos.reshape(50, -1))
    rows = np.concatenate(rows)
    assert stats.n_windows == 7 and stats.mean.shape == (3 * J,)
    np.testing.assert_allclose(stats.mean, rows.mean(axis=0), atol=1e-10)
    np.testing.assert_allclose(stats.std, rows.std(axis=0), atol=1e-10)
    path = tmp_path / "stats.json"
    stats.save(path)
    back = metrics.NormStats.load(path)
    np.testing.assert_array_equal(back.mean, stats.mean)
    np.testing.assert_array_equal(back.std, stats.std)
    assert (back.window, back.stride, back.pivot, back.n_windows) == (50, 20, 9, 7)
    data = json.loads(path.read_text())
    data["skeleton"] = "0000"
    path.write_text(json.dumps(data))
    with pytest.raises(ValueError, match="recompute"):
        metrics.NormStats.load(path)


def test_norm_stats_need_a_long_enough_take():
    with pytest.raises(ValueError, match="longer"):
        metrics.compute_norm_stats([random_motion(np.random.default_rng(4), frames=50)])


# ---------------------------------------------------------------- L2P, L2Q, NPSS
def _stats(rng):
    return metrics.NormStats(rng.normal(size=3 * J), rng.uniform(0.05, 0.5, size=3 * J))


def test_l2p_known_offsets():
    rng = np.random.default_rng(5)
    stats = _stats(rng)
    gt = rng.normal(size=(4, 30, J, 3))
    assert metrics.l2p(gt, gt, stats) == 0.0
    pred = gt.copy()
    pred[..., 7, 0] += 0.02
    assert metrics.l2p(pred, gt, stats) == pytest.approx(0.02 / stats.std[3 * 7])
    d = np.array([0.01, -0.03, 0.02])
    pred = gt + d
    expected = np.sqrt(np.sum((np.tile(d, J) / stats.std) ** 2))
    assert metrics.l2p(pred, gt, stats) == pytest.approx(expected)
    pred[:, 15:] = gt[:, 15:]  # mean over frames: half the frames are exact
    assert metrics.l2p(pred, gt, stats) == pytest.approx(expected / 2)


def test_l2q_known_rotations_and_no_sign_fix():
    rng = np.random.default_rng(6)
    gt = quat.normalize(rng.normal(size=(3, 20, J, 4)))
    assert metrics.l2q(gt, gt) == 0.0
    pred = gt.copy()
    pred[..., 4, :] = quat.mul(gt[..., 4, :], rot([0, 0.6, 0.8], 50.0))
    assert metrics.l2q(pred, gt) == pytest.approx(2 * np.sin(np.radians(50.0) / 4))
    flipped = gt.copy()
    flipped[:, :10, 2] *= -1.0  # same rotations, other hemisphere, half of the frames
    assert metrics.l2q(flipped, gt) == pytest.approx(1.0)


def _cos(n, k, amp=1.0, shift=0):
    t = np.arange(n) + shift
    return amp * np.cos(2 * np.pi * k * t / n)


def test_npss_of_sinusoids():
    n = 64
    gt = np.stack([_cos(n, 3), _cos(n, 5, 3.0)], axis=-1)[None]  # (1, N, 2)
    assert metrics.npss_features(gt, gt) == 0.0
    shifted = np.stack([_cos(n, 3, shift=5), _cos(n, 5, 3.0, shift=2)], axis=-1)[None]
    assert metrics.npss_features(shifted, gt) == pytest.approx(0.0, abs=1e-12)
    other = np.stack([_cos(n, 7), _cos(n, 5, 3.0)], axis=-1)[None]
    # EMD of the first feature is |7 - 3| = 4, the second is exact; weights are the GT powers 1 : 9
    assert metrics.npss_features(other, gt) == pytest.approx(4 * 1 / 10)
    assert metrics.npss_features(other[..., :1], gt[..., :1]) == pytest.approx(4.0)


def test_npss_on_quaternions_flattens_joints():
    rng = np.random.default_rng(7)
    gt = rng.normal(size=(2, 30, J, 4))
    pred = gt + 0.1 * rng.normal(size=gt.shape)
    want = metrics.npss_features(pred.reshape(2, 30, -1), gt.reshape(2, 30, -1))
    assert metrics.npss(pred, gt) == pytest.approx(want)
    assert metrics.npss(pred[0], gt[0]) == pytest.approx(metrics.npss(pred[:1], gt[:1]))
    assert metrics.npss(pred, gt) > 0.0
    with pytest.raises(ValueError, match="shape"):
        metrics.npss_features(pred[0], gt[0, :20])


def test_lafan_metrics_count_only_transition_frames_and_follow_context_signs():
    rng = np.random.default_rng(8)
    local, hips = random_motion(rng, frames=40)
    stats = _stats(rng)
    pred = local.copy()
    pred[:10] = quat.mul(pred[:10], rot(Y, 30.0))  # context and target differ, transition exact
    pred[30:] = quat.mul(pred[30:], rot(X, 30.0))
    pred[10:30] *= -1.0  # same rotations, other hemisphere: unrolled from the context
    m = metrics.lafan_metrics(pred, hips, local, hips, stats)
    assert m["l2p"] == pytest.approx(0.0, abs=1e-9) and m["l2q"] == pytest.approx(0.0, abs=1e-9)
    assert m["npss"] == pytest.approx(0.0, abs=1e-9)
    pred[15, 8] = quat.mul(pred[15, 8], rot(Z, 40.0))
    assert metrics.lafan_metrics(pred, hips, local, hips, stats)["l2q"] > 0.0


# ---------------------------------------------------------------- foot skate
def toes_track(frames, y_l, y_r, speed_cm):
    pos = np.zeros((frames, J, 3))
    x = 0.01 * speed_cm * np.arange(frames)
    pos[:, TOE_JOINTS[0]] = np.stack([x, np.broadcast_to(y_l, x.shape), np.zeros(frames)], -1)
    pos[:, TOE_JOINTS[1]] = np.stack([np.zeros(frames), np.broadcast_to(y_r, x.shape), x], -1)
    return pos


def test_foot_skate_of_sliding_toes():
    pos = toes_track(31, 0.005, 0.005, speed_cm=0.3)
    assert metrics.foot_skate(pos, ground="zero") == pytest.approx(0.3)
    assert metrics.foot_skate(pos, ground="min") == pytest.approx(0.3)
    lifted = toes_track(31, 0.005, 0.05, speed_cm=0.3)  # right toe 4.5 cm above the lowest toe
    assert metrics.foot_skate(lifted) == pytest.approx(0.15)
    assert metrics.foot_skate(lifted, height=0.05) == pytest.approx(0.3)
    high = toes_track(31, 0.045, 0.045, speed_cm=0.3)
    assert metrics.foot_skate(high, ground="zero") == 0.0
    assert metrics.foot_skate(high, ground="min") == pytest.approx(0.3)
    assert metrics.foot_skate(high, ground=0.04) == pytest.approx(0.3)
    with pytest.raises(ValueError, match="ground"):
        metrics.foot_skate(high, ground="floor")


def test_foot_skate_ignores_fast_vertical_motion():
    bob = np.where(np.arange(31) % 2 == 0, 0.0, 0.014)  # 1.4 cm per frame, always below 1.5 cm
    pos = toes_track(31, bob, bob, speed_cm=0.3)
    assert metrics.foot_skate(pos, fps=30) == pytest.approx(0.3)  # 0.42 m/s
    assert metrics.foot_skate(pos, fps=100) == 0.0  # 1.4 m/s
    assert metrics.foot_skate(pos, fps=100, vy_max=2.0) == pytest.approx(0.3)


def test_foot_skate_calibration_reports_ground_truth_rates():
    y = np.where(np.arange(41) < 21, 0.0, 0.1)  # on the floor for 20 steps, then 10 cm up
    pos = toes_track(41, y, y, speed_cm=0.5)
    rows = metrics.foot_skate_calibration([pos, pos], heights=(0.005, 0.015, 0.2))
    assert [r["height"] for r in rows] == [0.005, 0.015, 0.2]
    assert rows[1]["skate_cm"] == pytest.approx(0.25) and rows[1]["contact_fraction"] == pytest.approx(0.5)
    assert rows[2]["contact_fraction"] == pytest.approx(39 / 40)  # the 10 cm jump is 3 m/s


# ---------------------------------------------------------------- angular joint updates
def spinning(frames, head_deg_s=0.0, yaw_deg_s=0.0, fps=30):
    t = np.arange(frames) / fps
    local = np.tile(standing_pose(), (frames, 1, 1))
    head = SKELETON.index("Head")
    local[:, head] = quat.mul(local[:, head], rot([0.0, 0.6, 0.8], head_deg_s * t))
    local[:, HIPS] = quat.mul(rot(Y, yaw_deg_s * t), local[:, HIPS])
    return local


def test_angular_joint_updates_known_speeds():
    assert metrics.angular_joint_updates(spinning(20)) == pytest.approx(0.0, abs=1e-6)
    assert metrics.angular_joint_updates(spinning(20, head_deg_s=90.0)) == pytest.approx(90.0 / J)
    # turning the whole character moves its root frame too: the Hips stay still relative to it
    assert metrics.angular_joint_updates(spinning(20, head_deg_s=90.0, yaw_deg_s=45.0)) == pytest.approx(90.0 / J)
    fixed_root = np.tile(quat.identity(), (20, 1))
    assert metrics.angular_joint_updates(spinning(20, yaw_deg_s=45.0), root_rot=fixed_root) == pytest.approx(45.0 / J)
    assert metrics.angular_joint_updates(spinning(20, head_deg_s=90.0, fps=60), fps=60) == pytest.approx(90.0 / J)


def test_angular_joint_updates_ignore_quaternion_signs():
    local = spinning(20, head_deg_s=90.0)
    local[::3, 5] *= -1.0
    assert metrics.angular_joint_updates(local) == pytest.approx(90.0 / J)
    with pytest.raises(ValueError, match="two frames"):
        metrics.angular_joint_updates(local[:1])


# ---------------------------------------------------------------- end pose error
def test_end_pose_error_known_cases():
    rng = np.random.default_rng(9)
    local, hips = random_motion(rng, frames=5)
    assert metrics.end_pose_error(local, hips, local, hips) == pytest.approx((0.0, 0.0), abs=1e-9)
    head = SKELETON.index("Head")
    assert SKELETON.children(head) == []
    turned = local.copy()
    turned[:, head] = quat.mul(local[:, head], rot(X, 30.0))
    err = metrics.end_pose_error(turned, hips, local, hips)
    assert err.position_cm == pytest.approx(0.0, abs=1e-9) and err.rotation_deg == pytest.approx(30.0 / J)
    err = metrics.end_pose_error(local, hips + np.array([0.03, 0.0, 0.04]), local, hips)
    assert err.position_cm == pytest.approx(5.0) and err.rotation_deg == pytest.approx(0.0, abs=1e-6)
    yawed = local.copy()
    yawed[:, 0] = quat.mul(rot(Y, 40.0), local[:, 0])
    pos, _ = world(local, hips)
    radius = np.linalg.norm((pos - hips[:, None]) * np.array([1.0, 0.0, 1.0]), axis=-1)
    err = metrics.end_pose_error(yawed, hips, local, hips)
    assert err.rotation_deg == pytest.approx(40.0)
    assert err.position_cm == pytest.approx(100 * np.mean(2 * radius * np.sin(np.radians(20.0))))


# ---------------------------------------------------------------- real clips
def fixture_take(name):
    return motion.from_bvh(bvh.read_bvh(FIXTURES / f"{name}.bvh"))


def test_foot_skate_ground_options_on_real_clips():
    """The toe joints never come within 1.5 cm of y = 0, so only the per-clip floor finds contacts."""
    takes = {n: fixture_take(n) for n in ("walk", "run", "wave")}
    for name, take in takes.items():
        (zero,) = metrics.foot_skate_calibration([take.world_pos], heights=(0.015,), ground="zero")
        assert zero["contact_fraction"] == 0.0, name
    rows = {n: metrics.foot_skate_calibration([t.world_pos], heights=(0.015,))[0] for n, t in takes.items()}
    assert 0.2 < rows["walk"]["contact_fraction"] < 0.8 and 0.2 < rows["run"]["contact_fraction"] < 0.8
    assert rows["wave"]["contact_fraction"] > 0.9 and rows["wave"]["skate_cm"] < 0.05  # standing still
    aju = {n: metrics.angular_joint_updates(t.local_rot) for n, t in takes.items()}
    assert aju["wave"] < aju["walk"] < aju["run"]


def test_interpolation_error_grows_with_the_gap_on_a_real_walk():
    clips = [fixture_take(n) for n in ("walk", "run", "wave")]
    stats = metrics.compute_norm_stats([(c.local_rot, c.world_pos[:, HIPS]) for c in clips])
    take, hips = clips[0], clips[0].world_pos[:, HIPS]
    scores = []
    for n in (5, 15, 30):
        starts = metrics.window_starts(len(take.local_rot), n + 20, 10)
        idx = np.asarray(starts)[:, None] + np.arange(n + 20)
        can = metrics.canonicalize_window(take.local_rot[idx], hips[idx])
        pred_rot, pred_hips = can.local_rot.copy(), can.hips_pos.copy()
        for s in range(len(starts)):
            pred_rot[s, 10:10 + n], pred_hips[s, 10:10 + n] = baselines.interpolate_linear_slerp(
                can.local_rot[s, 9], can.hips_pos[s, 9], can.local_rot[s, 10 + n], can.hips_pos[s, 10 + n], n)
        scores.append(metrics.lafan_metrics(pred_rot, pred_hips, can.local_rot, can.hips_pos, stats))
    for key in ("l2p", "l2q", "npss"):
        assert 0.0 < scores[0][key] < scores[1][key] < scores[2][key], key
