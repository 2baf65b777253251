"""The floor pass (model_runtime.floor_clamp): on real validation walks under a raised floor, no ankle, ball
or toe tip stays below it, feet above it are untouched, nothing snaps, and lifted knees are hinges; a floor
height the user sets (GapRequest.floor_height) is the one the generated feet stand on."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from model_runtime import floor, quat
from model_runtime.floor_clamp import KNEES, TOES, keep_above_floor
from model_runtime.skeleton import FOOT_JOINTS, SKELETON

FRAMES = slice(0, 150)
RAISE = 0.03     # m: the floor put this far above the lowest foot of the take, so that most steps go through it
TOLERANCE = 2e-3  # m


def _motion(take):
    q = quat.normalize(take["std_local_rot"][FRAMES].astype(np.float64))
    hips = take["std_world_pos"][FRAMES, 0].astype(np.float64)
    fwd = np.broadcast_to([0.0, 0.0, 1.0], hips.shape)
    return q, hips, fwd


def _feet(q, hips):
    """Clearance (K, 2) of ankle or ball above the canonical floor, toe-tip heights (K, 2), ankles (K, 2, 3)."""
    wp, wr = quat.fk(q, hips, SKELETON.offsets, SKELETON.parents)
    tips = floor.toe_tip_heights(wp[:, TOES, 1], quat.to_matrix(wr)[:, TOES])
    return floor.foot_clearance(wp[:, FOOT_JOINTS, 1], wp[:, TOES, 1]), tips, wp[:, FOOT_JOINTS]


def test_no_foot_part_stays_below_a_raised_floor(walk_takes):
    for take in walk_takes[:3]:
        q, hips, fwd = _motion(take)
        clear, _, ankles = _feet(q, hips)
        ground = float(clear.min()) + RAISE
        out = keep_above_floor(q, hips, fwd, ground)
        clear2, tips2, ankles2 = _feet(out, hips)
        assert (clear < ground).mean() > 0.2, "the raised floor must cut through the steps"
        assert clear2.min() >= ground - TOLERANCE, take["name"]
        assert tips2.min() >= ground + floor.STANCE_TOE_HEIGHT - TOLERANCE, take["name"]
        # feet already above the floor: their legs are exactly as they were
        above = (clear > ground + 1e-6).all(axis=1)
        np.testing.assert_array_equal(out[above], q[above])
        np.testing.assert_array_equal(out[:, 0], q[:, 0])          # the Hips are never turned
        # no snap: an ankle moves per frame at most as much as before plus the change of its depth
        step = np.linalg.norm(np.diff(ankles, axis=0), axis=-1)
        step2 = np.linalg.norm(np.diff(ankles2, axis=0), axis=-1)
        depth_change = np.abs(np.diff(np.maximum(ground - clear, 0.0), axis=0))
        assert np.all(step2 <= step + depth_change + TOLERANCE), take["name"]
        # legs lifted by more than 1 cm bend their knees as hinges about local Y, as the capture's do
        deep = (ground - clear) > 0.0105
        knees = out[:, KNEES][deep]
        assert deep.any() and np.abs(knees[:, [1, 3]]).max() < 1e-9
        assert np.allclose(np.linalg.norm(out, axis=-1), 1.0)


def test_a_floor_below_the_feet_changes_nothing(walk_takes):
    q, hips, fwd = _motion(walk_takes[0])
    clear, tips, _ = _feet(q, hips)
    ground = min(float(clear.min()), float(tips.min()) - floor.STANCE_TOE_HEIGHT) - 1e-3
    np.testing.assert_array_equal(keep_above_floor(q, hips, fwd, ground), q)


def test_the_capture_knees_are_hinges_about_local_y(walk_takes):
    """What the floor pass relies on when it makes a lifted knee a pure hinge."""
    for take in walk_takes[:3]:
        q = quat.normalize(take["std_local_rot"][:, list(KNEES)].astype(np.float64))
        q = q * np.sign(q[..., :1])
        bent = 2.0 * np.arccos(np.clip(q[..., 0], -1.0, 1.0)) > np.radians(15.0)
        axis = q[..., 1:][bent] / np.linalg.norm(q[..., 1:][bent], axis=-1, keepdims=True)
        assert np.median(np.abs(axis[:, 1])) > 0.99, take["name"]


def test_an_empty_motion_stays_empty():
    q = np.zeros((0, SKELETON.n_joints, 4))
    assert keep_above_floor(q, np.zeros((0, 3)), np.zeros((0, 3)), 0.0).shape == q.shape


def _lowest_parts(res):
    """Per generated frame (K,): the lowest of both feet's ankle/ball clearance and toe tips above the canonical
    floor (toe tips measured like the ball, less its planted height)."""
    wp, wr = quat.fk(res.local_rot, res.hips_pos, SKELETON.offsets, SKELETON.parents)
    tips = floor.toe_tip_heights(wp[:, TOES, 1], quat.to_matrix(wr)[:, TOES]) - floor.STANCE_TOE_HEIGHT
    return np.minimum(floor.foot_clearance(wp[:, FOOT_JOINTS, 1], wp[:, TOES, 1]), tips).min(axis=1)


def _keys_floor_of(req):
    keys = [quat.fk(q, p, SKELETON.offsets, SKELETON.parents)[0]
            for q, p in ((req.start_local_rot, req.start_hips_pos), (req.target_local_rot, req.target_hips_pos))]
    return floor.keys_floor(np.stack(keys))


@pytest.mark.needs_model
def test_a_floor_height_the_user_sets_is_the_one_the_feet_stand_on(model, walk_takes, key_request):
    """GapRequest.floor_height replaces the keys' floor: raised 3 cm, no foot part of any generated frame stays
    below it, and the planted feet stand on it (where the keys' floor leaves them 3 cm lower)."""
    raise_m = 0.03
    for take in walk_takes[:2]:
        req = key_request(take, 20, 60)
        ground = _keys_floor_of(req)
        assert ground is not None
        own = model.fill([req], 30.0)[0]
        asked = dataclasses.replace(req, floor_height=ground + raise_m)
        same = dataclasses.replace(req, floor_height=ground)
        user = model.fill([asked], 30.0)[0]
        np.testing.assert_allclose(model.fill([same], 30.0)[0].local_rot, own.local_rot, atol=1e-5)   # as before
        low_own, low_user = _lowest_parts(own) - ground, _lowest_parts(user) - ground
        print(f"\n[{take['name']}] lowest foot part over the gap: keys' floor {low_own.min() * 100:+.2f} cm "
              f"(median {np.median(low_own) * 100:+.2f}), floor 3 cm up {low_user.min() * 100:+.2f} cm "
              f"(median {np.median(low_user) * 100:+.2f})")
        assert (low_own < raise_m - 0.01).mean() > 0.5, "the keys' floor must leave most frames below the raised one"
        assert low_user.min() >= raise_m - 0.01, "a foot goes more than 1 cm below the user's floor"
        assert abs(np.median(low_user) - raise_m) < 0.01, "the planted feet do not stand on the user's floor"
