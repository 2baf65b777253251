"""Where the planted feet are held: heel and toe locks, the held heading, the heel pivot, the release."""
from __future__ import annotations

import numpy as np
import pytest

from model_runtime.foot_lock import FLAT_DROP, FREE, HEEL, RELEASE_SPEED, SWING_LEAD, TOE, heel_pivot, plan_locks

LEG = np.array([0.8, 0.8])
FOOT = 0.1175                      # the training skeleton's ankle -> ball length


def _foot(K, pitch_deg=0.0, heading_deg=0.0):
    """(K, 2, 3) ankle -> ball vectors of a foot pitched down by FLAT_DROP (flat) plus ``pitch_deg`` toes up."""
    drop = np.arcsin(FLAT_DROP / FOOT) + np.radians(pitch_deg)
    h = np.radians(np.broadcast_to(heading_deg, (K,)))
    v = FOOT * np.stack([np.cos(drop) * np.sin(h), np.full(K, np.sin(drop)), np.cos(drop) * np.cos(h)], -1)
    return np.repeat(v[:, None], 2, axis=1)


def _ball(locks, ankle, ball):
    """The ball where the locks put it: the ankle target plus the turned network foot."""
    turn = locks.foot_turn(np.ones(len(ankle)))
    return locks.ankle + np.einsum("ksij,ksj->ksi", turn, ball - ankle)


def _walk(K, speed=0.01, hip_height=0.6):
    ankle = np.zeros((K, 2, 3))
    ankle[..., 1] = 0.117
    ankle[..., 0, 0], ankle[..., 1, 0] = 0.1, -0.1
    ankle[..., 2] = (np.arange(K) * speed)[:, None]       # the network slides the feet forward
    hip = ankle + np.array([0.0, hip_height, 0.0])
    hip[..., 1] = hip_height
    return hip, ankle


def test_heel_lock_holds_the_planted_ankle_and_the_swing_after_it_eases_off():
    K = 12
    hip, ankle = _walk(K)
    ball = ankle + _foot(K, pitch_deg=25.0)              # toes up: the heel has struck, the ball is not down
    contact = np.zeros((K, 2))
    contact[2:6] = 0.9
    locks = plan_locks(hip, ankle, ball, contact, LEG)
    assert np.all(locks.mode[2:6] == HEEL) and np.all(locks.mode[6:] == FREE)
    np.testing.assert_allclose(locks.ankle[:2], ankle[:2], atol=1e-12)   # planted where the network's foot is
    np.testing.assert_allclose(locks.ankle[2:6, :, 2], 0.02)     # planted where it touched down
    off = locks.ankle[6:, 0, 2] - ankle[6:, 0, 2]
    w = SWING_LEAD ** np.arange(K - 6)                   # the foot at one height: the ease leans early
    u = np.cumsum(w) / (w.sum() + w[-1])
    np.testing.assert_allclose(off, (0.02 - 0.05) * (1.0 - u * u * (3.0 - 2.0 * u)), atol=1e-12)   # a smooth step
    assert np.all(np.diff(np.abs(off)) < 0) and off[0] < 0.0
    assert np.max(np.abs(np.diff(np.r_[0.02 - 0.05, off]))) <= 1.5 * RELEASE_SPEED + 1e-12


def test_a_lock_begins_with_the_contact_where_the_foot_settles():
    """The contact comes on while the network's foot still slows down (6, 5, 4 cm per frame): the lock begins
    then, where the ankle comes to rest, and the swing before it eases onto that point moving forward only."""
    K = 16
    hip, ankle = _walk(K, speed=0.0)
    z = np.cumsum(np.r_[0.0, np.full(5, 0.07), 0.06, 0.05, 0.04, np.zeros(K - 9)])    # settles at frame 9
    ankle[..., 2] = z[:, None]
    ankle[:6, :, 1] += np.linspace(0.06, 0.0, 6)[:, None]          # coming down from the swing
    ball = ankle + _foot(K, pitch_deg=25.0)
    contact = np.zeros((K, 2))
    contact[6:] = 0.9
    locks = plan_locks(hip, ankle, ball, contact, LEG)
    assert np.all(locks.mode[6:] == HEEL)
    np.testing.assert_allclose(locks.ankle[6:, :, 2], z[9], atol=1e-12)     # held from the contact's first frame
    assert np.all(np.diff(locks.ankle[:7, :, 2], axis=0) > 0.0)


def test_a_swing_moves_the_foot_onto_its_next_lock_while_it_is_in_the_air():
    """Two locks the network plants 6 cm apart from where they are held: the shift is made while the network's
    foot is high, and the foot near the floor (within 1 cm of its lowest) moves less than a tenth of it."""
    K = 24
    hip, ankle = _walk(K, speed=0.0)
    ankle[..., 2] = np.r_[np.zeros(6), np.linspace(0.0, 0.3, 12), np.full(6, 0.3)][:, None]
    ankle[6:18, :, 1] += (0.12 * np.sin(np.linspace(0.0, np.pi, 12)))[:, None]     # the swing lifts the foot
    ball = ankle + _foot(K, pitch_deg=25.0)
    ankle_net = ankle.copy()
    ankle[:6, :, 2] += np.linspace(0.0, 0.06, 6)[:, None]  # the network's first planted foot slides 6 cm
    contact = np.zeros((K, 2))
    contact[:6] = contact[18:] = 0.9
    locks = plan_locks(hip, ankle, ball + (ankle - ankle_net), contact, LEG)
    off = locks.ankle[..., 2] - ankle[..., 2]
    assert np.all(locks.mode[:6] == HEEL) and np.all(locks.mode[18:] == HEEL)
    assert abs(off[5, 0] - off[18, 0]) > 0.05, "the test does not shift the foot"
    low = ankle[6:18, 0, 1] <= ankle[6:18, 0, 1].min() + 0.01
    change = np.abs(np.diff(off[5:19, 0]))                          # (13,) the shift per frame over the swing
    assert change[np.r_[low, False] | np.r_[False, low]].sum() < 0.1 * abs(off[5, 0] - off[18, 0])


def test_a_heel_strike_rolling_onto_a_flat_foot_keeps_the_ankle_where_it_struck():
    """Heel lock, then the network brings the ball down about the heel: as the ball takes over, the held ankle
    does not move, and the flat foot then stays put while the network's toes waver up to 3 degrees."""
    K = 14
    hip, ankle = _walk(K, speed=0.0)
    pitch = np.r_[20.0, 12.0, 6.0, 1.0, 3.0 * np.abs(np.sin(np.arange(K - 4)))]   # toes up, then flat, wavering
    ball = ankle + np.stack([_foot(1, p)[0] for p in pitch])
    locks = plan_locks(hip, ankle, ball, np.ones((K, 2)), LEG)
    assert locks.mode[0, 0] == HEEL and np.all(locks.mode[4:] == TOE)
    np.testing.assert_allclose(locks.ankle[:, :, [0, 2]], np.broadcast_to(ankle[:1, :, [0, 2]], (K, 2, 2)),
                               atol=1e-9)
    held = _ball(locks, ankle, ball)
    np.testing.assert_allclose(held[4:], np.broadcast_to(held[4:5], held[4:].shape), atol=1e-9)


def test_a_flat_foot_is_held_at_its_ball_and_its_heel_rolls_up():
    K = 16
    hip, ankle = _walk(K, speed=0.0)
    hip[..., 2] = (np.arange(K) * 0.005)[:, None]        # the body moves on over the planted feet
    pitch = np.r_[np.zeros(6), np.linspace(0.0, -30.0, K - 6)]    # the network rolls the heel up (toes down)
    foot = np.stack([_foot(1, p)[0] for p in pitch])
    ball = ankle[:1] + _foot(1)                          # the network's ball stays where it is
    ankle = ball - foot
    ball = np.repeat(ball, K, axis=0)
    ball[6:, :, 2] += np.linspace(0.0, 0.03, K - 6)[:, None]     # ... but slides it 3 cm while rolling
    ankle[6:, :, 2] += np.linspace(0.0, 0.03, K - 6)[:, None]
    contact = np.zeros((K, 2))
    contact[:8] = 0.9                                    # the heel's contact ends as it lifts
    locks = plan_locks(hip, ankle, ball, contact, LEG)
    held = _ball(locks, ankle, ball)
    assert np.all(locks.mode == TOE), "a flat foot is held at its ball, and stays held while the ball is down"
    np.testing.assert_allclose(held, np.broadcast_to(held[:1], held.shape), atol=1e-9)
    assert np.all(np.diff(locks.ankle[:, 0, 1])[6:] > 0), "the heel rises"


def test_a_planted_foot_the_hips_leave_behind_lifts_its_heel_instead_of_sliding():
    K = 30
    hip, ankle = _walk(K, speed=0.01, hip_height=0.817)   # the network slides its feet along under the hips
    ball = ankle + _foot(K)
    locks = plan_locks(hip, ankle, ball, np.ones((K, 2)), LEG, max_offset=0.5)
    held = _ball(locks, ankle, ball)
    np.testing.assert_allclose(held, np.broadcast_to(held[:1], held.shape), atol=1e-9)
    reach = np.maximum(0.9 * LEG, np.linalg.norm(ankle - hip, axis=-1))
    dist = np.linalg.norm(locks.ankle - hip, axis=-1)
    assert np.all(dist <= reach + 1e-9)
    assert locks.pitch[-1, 0] > np.radians(10) and np.all(np.diff(locks.pitch[:, 0]) >= -1e-12)


def test_a_lock_out_of_reach_where_it_would_begin_tries_again_on_the_next_frame():
    """A straight leg whose foot the network holds 8 cm above the floor: planted on the floor, the foot is out of
    reach at first, even with its heel up; as the hips come down it is in reach, and the lock begins then (a
    lock that had held and then lost its reach would stay released instead)."""
    K = 12
    hip, ankle = _walk(K, speed=0.0)
    ankle[..., 1] += 0.08
    hip[..., 1] = ankle[..., 1] + np.linspace(0.79, 0.65, K)[:, None]     # the leg straight, then bending
    ball = ankle + _foot(K)
    floor_ball = float(ball[0, 0, 1]) - 0.08
    locks = plan_locks(hip, ankle, ball, np.ones((K, 2)), LEG, planted_y=np.full((K, 2), 0.117), ball_y=floor_ball)
    assert locks.mode[0, 0] == FREE, "in reach from the first frame: the test does not test the retry"
    assert np.all(locks.mode[-3:] != FREE), "the foot is never planted once the leg reaches the floor"
    np.testing.assert_allclose(_ball(locks, ankle, ball)[-3:, :, 1], floor_ball, atol=1e-9)


def test_heel_pivot_meets_the_reach_in_closed_form():
    rng = np.random.default_rng(0)
    n = 2000
    hip = np.array([0.0, 0.9, 0.0]) + rng.normal(0.0, 0.05, (n, 3))
    ball = np.c_[rng.uniform(-0.4, 0.1, n), np.full(n, 0.04), rng.normal(0.0, 0.05, n)]
    heel = np.tile([-0.09, 0.075, 0.0], (n, 1))
    reach = np.full(n, 0.85)
    solved = [heel_pivot(h, b, v, r, np.radians(60.0)) for h, b, v, r in zip(hip, ball, heel, reach, strict=True)]
    pitch = np.array([p for p, _ in solved])
    axis = np.array([a for _, a in solved])
    c, s = np.cos(pitch)[:, None], np.sin(pitch)[:, None]
    ankle = ball + heel * c + np.cross(axis, heel) * s
    before = np.linalg.norm(ball + heel - hip, axis=-1)
    after = np.linalg.norm(ankle - hip, axis=-1)
    inside = before <= reach
    assert np.all(pitch[inside] == 0.0)
    tries = np.radians(np.linspace(0.0, 60.0, 601))[:, None, None]
    swung = ball + heel * np.cos(tries) + np.cross(axis, heel) * np.sin(tries)   # (601, n, 3)
    closest = np.linalg.norm(swung - hip, axis=-1).min(axis=0)
    solvable = ~inside & (closest < reach - 1e-4)
    assert solvable.sum() > 100
    np.testing.assert_allclose(after[solvable], reach[solvable], atol=1e-9)
    assert np.all(pitch[solvable] <= np.radians(60.0))
    assert np.all(after[~inside] <= np.maximum(closest[~inside], reach[~inside]) + 1e-6), "as close as it gets"
    assert np.all(ankle[~inside, 1] > ball[~inside, 1] + heel[~inside, 1] - 1e-12), "the heel goes up"


def test_lock_is_released_when_the_network_moves_the_foot_away():
    K = 40
    hip, ankle = _walk(K, speed=0.02)
    ball = ankle + _foot(K, pitch_deg=25.0)
    locks = plan_locks(hip, ankle, ball, np.ones((K, 2)), LEG, max_offset=0.2)
    assert np.max(np.linalg.norm(locks.ankle - ankle, axis=-1)) <= 0.2 + 0.02 + 1e-9
    np.testing.assert_allclose(locks.ankle[-1], ankle[-1], atol=1e-3), "released until the contact ends"


@pytest.mark.parametrize("planted", [0.09, 0.13])
def test_a_heel_lock_stands_at_the_planted_height(planted):
    K = 8
    hip, ankle = _walk(K)
    ball = ankle + _foot(K, pitch_deg=25.0)
    locks = plan_locks(hip, ankle, ball, np.ones((K, 2)), LEG, planted_y=np.full((K, 2), planted))
    np.testing.assert_allclose(locks.ankle[..., 1], planted)


def _key(ankle, ball, planted=(True, True)):
    return np.asarray(ankle, float), np.asarray(ball, float), np.asarray(planted, bool)


def test_a_foot_planted_at_the_start_key_is_held_where_the_key_has_it():
    K = 20
    hip, ankle = _walk(K, speed=0.004)                  # the network's planted feet creep forward
    ankle[:, :, 2] += 0.03                              # ... from 3 cm ahead of where the key has them
    ankle[12:, :, 1] += (np.arange(K - 12)[:, None] + 1) * 0.03   # then the network lifts the feet
    ball = ankle + _foot(K)
    key_ankle = ankle[0] - np.array([0.0, 0.0, 0.03])
    key_ball = key_ankle + _foot(1)[0]
    contact = np.ones((K, 2))
    contact[12:] = 0.0
    locks = plan_locks(hip, ankle, ball, contact, LEG, start=_key(key_ankle, key_ball), guard=1)
    held = _ball(locks, ankle, ball)
    np.testing.assert_allclose(held[:12], np.broadcast_to(key_ball, (12, 2, 3)), atol=1e-9)
    assert np.all(locks.from_start[:12]) and not np.any(locks.onto_end)
    free = np.linalg.norm(locks.ankle[12:] - ankle[12:], axis=-1)       # (8, 2) eased off toward the next key
    assert np.all(np.diff(free, axis=0) < 0) and np.all(free[-1] < 1e-12), "released by the guard frame"
    steps = np.linalg.norm(np.diff((held - ball)[11:], axis=0), axis=-1)          # the correction per frame
    lifted = np.linalg.norm(np.diff(ball[11:], axis=0), axis=-1)                   # the network's foot per frame
    assert np.all(steps <= lifted + 1e-9), "the release moves slower than the foot it rides on"


def test_the_last_lock_is_moved_onto_the_end_keys_foot_with_a_smooth_approach():
    K = 30
    hip, ankle = _walk(K, speed=0.0)
    ball = ankle + _foot(K)
    contact = np.zeros((K, 2))
    contact[18:] = 1.0                                   # the last step plants at frame 18
    key_ball = ball[-1] + np.array([0.0, 0.0, 0.05])     # the key has that foot 5 cm further on
    key_ankle = key_ball - _foot(1)[0]
    locks = plan_locks(hip, ankle, ball, contact, LEG, end=_key(key_ankle, key_ball))
    held = _ball(locks, ankle, ball)
    np.testing.assert_allclose(held[18:], np.broadcast_to(key_ball, (12, 2, 3)), atol=1e-9)
    assert np.all(locks.onto_end[18:]) and not np.any(locks.onto_end[:18 - 5])
    steps = np.linalg.norm(np.diff(held[:19], axis=0), axis=-1)
    assert steps.max() <= 1.5 * RELEASE_SPEED + 1e-9, "the shift is spread over the approach"
    assert steps.max() > 0.0


def test_a_foot_planted_through_the_whole_gap_moves_from_one_key_to_the_other_without_a_jump():
    K = 24
    hip, ankle = _walk(K, speed=0.0)
    ball = ankle + _foot(K)
    start = _key(ankle[0], ball[0])
    end = _key(ankle[0] + [0.0, 0.0, 0.04], ball[0] + [0.0, 0.0, 0.04])
    locks = plan_locks(hip, ankle, ball, np.ones((K, 2)), LEG, start=start, end=end)
    held = _ball(locks, ankle, ball)
    assert np.all(locks.from_start) and np.all(locks.onto_end)
    z = held[:, 0, 2] - ball[0, 0, 2]
    assert 0.0 < z[0] < 0.004 and 0.036 < z[-1] < 0.04 and np.all(np.diff(z) > 0), "a smooth step across the gap"


def test_a_foot_pointing_down_at_the_target_key_is_not_turned_to_its_heading():
    """The target key has the foot on tiptoe, pointing down (its ball 1 mm behind the ankle horizontally): that
    foot has no heading, and the last lock moved onto it is not spun round to one (it was, by up to 180 degrees)."""
    K = 20
    hip, ankle = _walk(K, speed=0.0)
    ball = ankle + _foot(K)
    key_ankle = ankle[-1] + np.array([0.0, 0.02, 0.0])
    key_ball = key_ankle + np.array([0.0, -FOOT + 1e-4, -0.001])          # straight down, a hair backwards
    locks = plan_locks(hip, ankle, ball, np.ones((K, 2)), LEG, end=_key(key_ankle, key_ball))
    assert np.all(locks.onto_end[-1]), "the test does not move a lock onto the key"
    assert np.abs(locks.yaw).max() < np.radians(1.0)


def test_the_heel_pivot_adds_no_more_than_what_the_network_left_of_max_pitch():
    """A toe-locked foot the hips move away from: pivoted well past 10 degrees when the network has it flat, by
    at most the 10 degrees left of the 60 when the network has already rolled it 50 degrees heel-up (it was
    bent over the toes instead)."""
    K = 16
    hip, ankle = _walk(K, speed=0.02, hip_height=0.87)   # the network slides its foot along under the hips
    ball = ankle + _foot(K)
    pitches = {}
    for heel_up in (0.0, 50.0):
        net_ankle = ball - _foot(K, pitch_deg=-heel_up)                 # heel up about the ball
        locks = plan_locks(hip, net_ankle, ball, np.ones((K, 2)), LEG, max_offset=0.5)
        assert locks.mode[0, 0] == TOE
        pitches[heel_up] = float(locks.pitch.max())
    assert pitches[0.0] > np.radians(10.0), "the test does not make the foot pivot"
    assert pitches[50.0] <= np.radians(10.0) + 1e-9
