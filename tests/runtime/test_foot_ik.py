"""Foot IK: analytic two-bone leg IK, foot locking from the predicted contacts, keys still met."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from model_runtime import ik, quat
from evaluation.metrics import foot_skate
from model_runtime.skeleton import LEG_CHAINS, SKELETON, TOE_JOINTS


def _legs(take, frames):
    q = quat.normalize(take["std_local_rot"][frames].astype(float))
    wp, wr = quat.fk(q, take["std_world_pos"][frames, 0].astype(float), SKELETON.offsets, SKELETON.parents)
    ch = np.array(LEG_CHAINS)
    R = quat.to_matrix(wr)
    return wp[:, ch[:, 0]], wp[:, ch[:, 1]], wp[:, ch[:, 2]], R[:, ch[:, 0]], R[:, ch[:, 1]]


def _chain(a, Ra, Rb):
    ch = np.array(LEG_CHAINS)
    b = a + np.einsum("fkij,kj->fki", Ra, SKELETON.offsets[ch[:, 1]])
    return b, b + np.einsum("fkij,kj->fki", Rb, SKELETON.offsets[ch[:, 2]])


def test_two_bone_ik_reaches_keeps_lengths_and_knee_plane(walk_takes):
    a, b, c, Ra, Rb = _legs(walk_takes[0], slice(0, 120))
    hint = np.broadcast_to([0, 0, 1.0], a.shape)
    Ra0, Rb0 = ik.two_bone_ik(a, b, c, c, Ra, Rb, hint)
    np.testing.assert_allclose(Ra0, Ra, atol=1e-6)
    np.testing.assert_allclose(Rb0, Rb, atol=1e-6)
    # a target moved inside the knee plane, a little closer to the hip: reached, knee stays in the plane
    n = np.cross(c - a, b - a)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    inplane = np.cross(n, c - a)
    target = a + 0.93 * (c - a) + 0.04 * inplane / np.linalg.norm(inplane, axis=-1, keepdims=True)
    Ra2, Rb2 = ik.two_bone_ik(a, b, c, target, Ra, Rb, hint)
    b2, c2 = _chain(a, Ra2, Rb2)
    np.testing.assert_allclose(c2, target, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(b2 - a, axis=-1), np.linalg.norm(b - a, axis=-1), atol=1e-9)
    np.testing.assert_allclose(np.sum((b2 - a) * n, -1), 0.0, atol=1e-6)
    for R in (Ra2, Rb2):
        np.testing.assert_allclose(np.swapaxes(R, -1, -2) @ R, np.broadcast_to(np.eye(3), R.shape), atol=1e-9)


def test_two_bone_ik_saturates_smoothly_out_of_reach(walk_takes):
    a, b, c, Ra, Rb = _legs(walk_takes[0], slice(30, 31))
    d = (c - a) / np.linalg.norm(c - a, axis=-1, keepdims=True)
    hint = np.broadcast_to([0, 0, 1.0], a.shape)
    reach = np.linalg.norm(b - a, axis=-1) + np.linalg.norm(c - b, axis=-1)
    prev = None
    for s in np.linspace(0.85, 1.3, 46):
        Ra2, Rb2 = ik.two_bone_ik(a, b, c, a + d * (s * reach)[..., None], Ra, Rb, hint)
        _, c2 = _chain(a, Ra2, Rb2)
        dist = np.linalg.norm(c2 - a, axis=-1)
        assert np.all(dist <= 0.985 * reach + 1e-9)
        if prev is not None:
            assert np.all(np.linalg.norm(c2 - prev, axis=-1) < 0.02), "no snap near full extension"
        prev = c2


def test_the_capture_knees_only_bend_forward(walk_takes, turn_takes):
    """What ``ik.knee_flexion`` relies on: the training skeleton's knees bend one way about local Y."""
    for take in walk_takes[:3] + turn_takes[:2]:
        q = quat.normalize(take["std_local_rot"][:, [c[1] for c in LEG_CHAINS]].astype(np.float64))
        f = np.degrees(ik.knee_flexion(q))
        assert f.min() > -1.0 and np.median(f) > 5.0, take["name"]


def test_a_hyperextended_knee_is_solved_onto_its_forward_side(walk_takes):
    """A leg whose knee is bent 5 degrees backwards, asked for an ankle closer to the hip: the knee bends forward
    (positive flexion), the ankle reaches the target and the bones keep their lengths; without the check the
    knee would bend further backwards."""
    take = walk_takes[0]
    q = quat.normalize(take["std_local_rot"][:40].astype(np.float64))
    knees = [c[1] for c in LEG_CHAINS]
    q[:, knees] = quat.from_axis_angle(np.array([0.0, 1.0, 0.0]), np.radians(-5.0))
    hips = take["std_world_pos"][:40, 0].astype(np.float64)
    wp, wr = quat.fk(q, hips, SKELETON.offsets, SKELETON.parents)
    ch = np.array(LEG_CHAINS)
    a, c = wp[:, ch[:, 0]], wp[:, ch[:, 2]]
    target = a + 0.9 * (c - a)                        # needs about 50 degrees of knee flexion
    fwd = np.broadcast_to([0.0, 0.0, 1.0], hips.shape)
    out = ik.leg_ik(q, wp, wr, target, np.ones((40, 2), bool), fwd)
    wp2 = quat.fk(out, hips, SKELETON.offsets, SKELETON.parents)[0]
    flex = np.degrees(ik.knee_flexion(out[:, knees]))
    print(f"\nknee flexion after the IK: {flex.min():.1f}..{flex.max():.1f} deg (was -5.0)")
    assert flex.min() > 20.0, "the knee bends backwards"
    np.testing.assert_allclose(wp2[:, ch[:, 2]], target, atol=1e-6)
    np.testing.assert_allclose(np.linalg.norm(wp2[:, ch[:, 1]] - wp2[:, ch[:, 0]], axis=-1),
                               np.linalg.norm(wp[:, ch[:, 1]] - a, axis=-1), atol=1e-9)
    bad = ik.two_bone_ik(a, wp[:, ch[:, 1]], c, target, quat.to_matrix(wr)[:, ch[:, 0]],
                         quat.to_matrix(wr)[:, ch[:, 1]], np.broadcast_to(fwd[:, None], a.shape))
    L_knee = np.swapaxes(bad[0], -1, -2) @ bad[1]
    assert np.degrees(ik.knee_flexion(quat.from_matrix(L_knee))).max() < -20.0   # what the check prevents


def test_fade_is_zero_next_to_the_keys():
    t = np.arange(1, 60) / 30
    w = np.prod(ik.fade_sides(t, 2.0, 0.2), axis=0)
    assert np.all(w[:2] == 0) and np.all(w[-2:] == 0) and np.all(w[10:-10] == 1.0)
    assert np.all((w >= 0) & (w <= 1))


def test_ik_keeps_keys_and_hips_and_changes_only_the_legs(tiny, walk_takes, key_request, key_residuals):
    reqs = [key_request(t, 20, 45) for t in walk_takes[:3]]
    on = tiny.fill(reqs, 30.0)
    off = tiny.fill([dataclasses.replace(r, foot_ik=False) for r in reqs], 30.0)
    legs = sorted({j for c in LEG_CHAINS for j in c} | set(TOE_JOINTS))   # the floor pass may flex the toes
    others = [j for j in range(SKELETON.n_joints) if j not in legs]
    for r, a, b in zip(reqs, on, off, strict=False):
        np.testing.assert_allclose(a.hips_pos, b.hips_pos)
        np.testing.assert_allclose(np.abs(np.sum(a.local_rot[:, others] * b.local_rot[:, others], -1)), 1.0,
                                   atol=1e-12)
        rot_end, pos_end, rot_start, pos_start = key_residuals(a, r)
        assert max(rot_end, rot_start) < 1e-6 and max(pos_end, pos_start) < 1e-9


def _skate(results, grounds):
    """Foot skate (cm/frame) of each result, judged against the floor of its real take (its lowest toe)."""
    out = []
    for res, g in zip(results, grounds, strict=False):
        wp = quat.fk(res.local_rot, res.hips_pos, SKELETON.offsets, SKELETON.parents)[0]
        out.append(foot_skate(wp, ground=g))
    return np.array(out)


def _capture_skate(gaps, grounds, length):
    """Foot skate (cm/frame) of the capture over the generated frames of each gap (start + 1 .. start + length - 1)."""
    out = []
    for (t, s), g in zip(gaps, grounds, strict=True):
        q = quat.normalize(t["std_local_rot"][s + 1:s + length].astype(float))
        wp = quat.fk(q, t["std_world_pos"][s + 1:s + length, 0].astype(float), SKELETON.offsets, SKELETON.parents)[0]
        out.append(foot_skate(wp, ground=g))
    return np.array(out)


@pytest.mark.needs_model
def test_ik_brings_foot_skate_within_one_and_a_half_times_the_captures_on_validation_walks(model, walk_takes,
                                                                                          key_request):
    gaps = [(t, s) for t in walk_takes for s in (10, 70) if s + 60 < len(t["std_local_rot"])]
    reqs = [key_request(t, s, 60) for t, s in gaps]
    grounds = [float(t["std_world_pos"][:, list(TOE_JOINTS), 1].min()) for t, _ in gaps]
    with_ik = _skate(model.fill(reqs, 30.0), grounds)
    without = _skate(model.fill([dataclasses.replace(r, foot_ik=False) for r in reqs], 30.0), grounds)
    capture = _capture_skate(gaps, grounds, 60)
    print(f"foot skate with IK {with_ik.mean():.3f}, without {without.mean():.3f}, capture {capture.mean():.3f} "
          "cm/frame")
    assert with_ik.mean() < without.mean(), (f"skate with IK {with_ik.mean():.3f} vs without "
                                             f"{without.mean():.3f} cm/frame; per gap {with_ik} vs {without}")
    assert with_ik.mean() <= 1.5 * capture.mean(), (f"skate with IK {with_ik.mean():.3f} vs the capture's "
                                                    f"{capture.mean():.3f} cm/frame")
