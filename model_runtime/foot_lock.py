"""Where each planted foot is held (docs/features.md §Foot IK): heel locks, toe locks and the heel pivot.

A foot has two points that touch the floor, the heel (held by its ankle, the Foot joint) and the ball (the
Toes joint). The network predicts the ankle's contact only, so the ball's lock is derived from it:

- **heel lock** (the ankle's smoothed contact above the threshold, the ball still up: a heel strike): the
  ankle stays where it planted (with a floor, at the height that puts the foot's lowest part on it); a lock
  begins only where the network's ankle is slow (``begin_step``);
- **toe lock** (the ball down: at most ``toe_lift`` above a flat foot's height relative to the ankle): the
  ball stays where it is, and the ankle hangs from it with the network's foot pitch; it outlasts the contact
  while the network's ball stays within ``toe_lift`` of its height at the plant, so a rolling step lifts the
  heel first and the ball leaves last;
- **pivot**: while either lock holds, an ankle the leg cannot reach (farther from the hip than
  max(``knee`` * leg length, the network's own hip-ankle distance)) is swung up about the ball instead of
  being slid, the heel lifting as the hips move ahead of a planted foot, up to ``max_pitch``; a foot still out
  of reach then lets go (released, as below, until its contact ends);
- **release**: a lock the network moved more than ``max_offset`` away is dropped until its contact ends;
  after a lock ends, its offset and its pivot go to zero with a smooth step (:data:`RELEASE_SPEED`);
- **keys**: a foot planted at the pose before the first frame is held from there (``start``), and the last
  lock of a foot planted at the pose after the last frame is moved onto it (``end``).

    plan_locks(hip, ankle, ball, contact, lengths, ...) -> FootLocks(ankle (K, 2, 3), axis (K, 2, 3),
                                                               pitch (K, 2), yaw (K, 2), mode (K, 2))

Canonical world frame: Y up, metres; K generated frames, legs (L, R).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from .kinematics import axis_angle_matrix, unit
from .motion import CONTACT_SPEED
from .floor import STANCE_ANKLE_HEIGHT, STANCE_TOE_HEIGHT
from .quat import cross
from .skeleton import SKELETON, TOE_JOINTS

UP = np.array([0.0, 1.0, 0.0])
FREE, HEEL, TOE = 0, 1, 2
FOOT_LENGTH = float(np.linalg.norm(SKELETON.offsets[TOE_JOINTS[0]]))
"""Ankle to ball (m) of the canonical skeleton."""
RELEASE_SPEED = 0.01
"""A released lock's offset goes to zero with a smooth step over at least offset / RELEASE_SPEED frames (its
correction then moves the foot by at most 1.5 * RELEASE_SPEED m per frame)."""
BEGIN_STEP = CONTACT_SPEED / 30.0
"""A lock begins only on a frame where the network's ankle moves at most this far (m, at 30 fps): the contact
speed of the training labels (``motion.CONTACT_SPEED``), so a foot still swinging is not stopped dead."""
KEY_RUN = 3
"""A lock is carried on from a key's planted foot (or moved onto it) only if it holds for at least this many
frames next to the key (the two frames the landing's fade leaves alone, and one more)."""
MAX_PITCH = float(np.radians(60.0))
"""The most (radians) the heel pivot raises a held heel about the ball."""
FLAT_DROP = STANCE_TOE_HEIGHT - STANCE_ANKLE_HEIGHT
"""Height (m) of the ball relative to the ankle when the foot stands flat (negative: below)."""


@dataclasses.dataclass(frozen=True)
class FootLocks:
    """Per frame and leg (K, 2): the ankle target (K, 2, 3); the world rotation applied to the network's foot,
    first ``yaw`` (K, 2) radians about the vertical (turning a foot held onto the end pose to its heading),
    then ``pitch`` (K, 2) radians about ``axis`` (K, 2, 3) (the heel pivot)
    (zeros: the network's foot orientation); and the lock mode (FREE, HEEL or TOE; FREE frames may still
    carry a decaying offset and turn)."""

    ankle: np.ndarray
    axis: np.ndarray
    pitch: np.ndarray
    yaw: np.ndarray
    mode: np.ndarray
    from_start: np.ndarray  # (K, 2) bool: frames held from the start pose's planted foot, and their release
    onto_end: np.ndarray    # (K, 2) bool: frames held onto the end pose's planted foot, and their approach

    def foot_turn(self, weight) -> np.ndarray:
        """(K, 2, 3, 3) world rotations applied to the feet, scaled by ``weight`` (K,) (the IK's fade)."""
        w = np.asarray(weight, np.float64)
        w = w[:, None] if w.ndim == 1 else w
        return _foot_turns(self.axis, self.pitch * w, self.yaw * w)


def heel_pivot(hip, ball, heel_vec, reach, max_pitch):
    """Pitch (...) in radians, 0..max_pitch, that brings the ankle ``ball + heel_vec`` (rotated up about the
    ball, about ``axis``) to within ``reach`` of the hip; the axis (..., 3) is horizontal, across the foot.

    hip, ball, heel_vec (..., 3) (heel_vec: ball -> ankle); reach (...). Solved in closed form: the rotated
    ankle is ball + heel_vec cos t + (axis x heel_vec) sin t, and its squared distance to the hip is
    |d|^2 + f^2 + a cos t + b sin t with d = ball - hip, f = |heel_vec|."""
    axis = cross(heel_vec * np.array([1.0, 0.0, 1.0]), np.broadcast_to(UP, heel_vec.shape))
    n = np.linalg.norm(axis, axis=-1, keepdims=True)
    axis = np.where(n > 1e-9, axis / np.maximum(n, 1e-12), [1.0, 0.0, 0.0])
    w = cross(axis, heel_vec)
    d = ball - hip
    f2 = np.sum(heel_vec * heel_vec, -1)
    a = 2.0 * np.sum(d * heel_vec, -1)
    b = 2.0 * np.sum(d * w, -1)
    c = reach ** 2 - np.sum(d * d, -1) - f2
    far = a > c                                           # at pitch 0 the ankle is out of reach
    r = np.maximum(np.hypot(a, b), 1e-12)
    phi = np.arctan2(b, a)
    s = np.arccos(np.clip(c / r, -1.0, 1.0))
    t = np.mod(phi + s, 2.0 * np.pi)                      # the first crossing going up from 0
    t = np.where(c / r < -1.0, phi + np.pi, t)            # never reachable: as close as pitching allows
    return np.where(far, np.clip(t, 0.0, max_pitch), 0.0), axis


def _heading(v):
    """Heading (...) in radians of the horizontal part of v (..., 3): atan2(x, z)."""
    return np.arctan2(v[..., 0], v[..., 2])


def _rotate(axis, angle, v):
    """v (..., 3) rotated about unit ``axis`` (..., 3) by ``angle`` (...) (Rodrigues)."""
    c, s = np.cos(angle)[..., None], np.sin(angle)[..., None]
    return v * c + cross(axis, v) * s + axis * np.sum(axis * v, -1, keepdims=True) * (1.0 - c)


def plan_locks(hip, ankle, ball, contact, lengths, planted_y=None, threshold=0.5, release=0.5, max_offset=0.2,
               toe_lift=0.02, knee=0.9, max_pitch=MAX_PITCH,
               begin_step=BEGIN_STEP, ball_y=None, start=None, end=None) -> FootLocks:
    """hip, ankle, ball (K, 2, 3): the network's hip, ankle (Foot) and ball (Toes) joint world positions;
    contact (K, 2) the ankles' smoothed contacts (a lock begins where one is above ``threshold`` and the
    ankle moves at most ``begin_step`` m that frame); lengths (2,) thigh + shin; planted_y (K, 2) the ankle height
    that puts each foot on the floor, or None (no floor: planted where it touched); ball_y: the height of a
    ball on that floor, where a toe lock holds it (None: where it touched).
    start: None, or (ankle (2, 3), ball (2, 3), planted (2,) bool) of the pose before the first frame (a key):
    a planted foot there is held from it, as if its lock had begun before the gap. end: the same of the pose
    after the last frame: a foot planted there whose last lock reaches the end is held where that pose has
    it, the shift spread over the swing before it with a smooth step (:func:`_onto_end_key`).
    After a lock ends, its offset and foot turn go to zero with a smooth step over max(1 / ``release``,
    offset / :data:`RELEASE_SPEED`) frames. -> :class:`FootLocks`."""
    K = len(ankle)
    out_ankle = np.array(ankle, dtype=np.float64, copy=True)
    out_axis = np.zeros((K, 2, 3))
    out_axis[..., 0] = 1.0
    out_angle = np.zeros((K, 2))
    out_yaw = np.zeros((K, 2))
    out_mode = np.zeros((K, 2), int)
    mode = np.zeros(2, int)
    blocked = np.zeros(2, bool)
    heel = np.zeros((2, 3))        # the held ankle (heel lock)
    toe = np.zeros((2, 3))         # the held ball (toe lock)
    toe_ref = np.zeros(2)          # the network's ball height when the toe lock began
    offset = np.zeros((2, 3))      # target - network ankle, decaying while free
    axis = out_axis[0].copy()
    angle = np.zeros(2)
    anchored = np.zeros(2, bool)
    out_full = np.zeros((K, 2), bool)
    rel = (np.zeros((2, 3)), np.zeros(2))                 # offset and pitch when the last lock ended
    rel_n = np.zeros(2)                                   # frames since then
    rel_len = np.ones(2)                                  # frames the release takes
    if start is not None and K:
        s_ankle, s_ball, planted = (np.asarray(x) for x in start)
        flat = (s_ball[:, 1] - s_ankle[:, 1]) <= FLAT_DROP + toe_lift
        mode = np.where(planted, np.where(flat, TOE, HEEL), FREE)
        heel, toe = np.array(s_ankle, np.float64), np.array(s_ball, np.float64)
        toe_ref = np.minimum(s_ball[:, 1], ball[0, :, 1])
        anchored = np.asarray(planted, bool).copy()
    for t in range(K):
        a_t, b_t = ankle[t], ball[t]
        foot = b_t - a_t                                   # the network's ankle -> ball (2, 3)
        contact_on = contact[t] > threshold
        # which lock holds this frame
        prev = mode.copy()
        if t:
            shown = out_ankle[t - 1] + _rotate(axis, angle, ball[t - 1] - ankle[t - 1])   # the ball last frame
        else:
            shown = b_t
        held_toe = np.where((prev == TOE)[:, None], toe, shown)
        too_far = (((prev == HEEL) & (np.linalg.norm(heel - a_t, axis=-1) > max_offset))
                   | ((prev == TOE) & (np.linalg.norm(toe - b_t, axis=-1) > max_offset)))
        blocked = (blocked | too_far) & contact_on        # released until this contact ends
        flat = (b_t[:, 1] - a_t[:, 1]) <= FLAT_DROP + toe_lift      # the ball is down: hold it, not the heel
        rolling = (prev != FREE) & ~too_far & (b_t[:, 1] <= toe_ref + toe_lift)   # the ball not lifted yet
        fast = np.linalg.norm(a_t - ankle[t - 1], axis=-1) > begin_step if t else np.zeros(2, bool)
        new = np.where(contact_on & ~blocked & ((prev != FREE) | ~fast), np.where(flat | (prev == TOE), TOE, HEEL),
                       FREE)
        new = np.where(~contact_on & rolling & ((prev == TOE) | flat), TOE, new)
        toe_ref = np.where((new == TOE) & (prev != TOE), b_t[:, 1], toe_ref)
        # the held points
        start_heel = (new == HEEL) & (prev != HEEL)
        heel[start_heel] = (a_t + offset)[start_heel]      # plant where the foot is shown now
        if planted_y is not None:
            heel[new == HEEL, 1] = planted_y[t][new == HEEL]
        start_toe = (new == TOE) & (prev != TOE)
        toe[start_toe] = held_toe[start_toe]
        if ball_y is not None:
            toe[start_toe, 1] = ball_y
        # unpivoted targets and the pivot
        target = np.where((new == HEEL)[:, None], heel, np.where((new == TOE)[:, None], toe - foot, a_t + offset))
        pivot_ball = np.where((new == TOE)[:, None], toe, target + foot)
        reach = np.maximum(knee * lengths, np.linalg.norm(a_t - hip[t], axis=-1))
        pitch, p_axis = heel_pivot(hip[t], pivot_ball, target - pivot_ball, reach, max_pitch)
        final = pivot_ball + _rotate(p_axis, pitch, target - pivot_ball)
        lost = (new != FREE) & (np.linalg.norm(final - hip[t], axis=-1) > reach + 1e-6)   # out of reach even
        new = np.where(lost, FREE, new)                       # pivoted: the hips have left the foot, it lets go
        blocked |= lost & contact_on
        # the release
        locked = new != FREE
        ends = ~locked & (prev != FREE)
        if np.any(ends):
            rel = tuple(np.where(ends.reshape((2,) + (1,) * (x.ndim - 1)), v, x)
                        for x, v in zip(rel, (offset, angle), strict=True))
            size = np.maximum(np.linalg.norm(offset, axis=-1), FOOT_LENGTH * np.abs(angle))
            rel_len = np.where(ends, np.maximum(1.0 / release, size / RELEASE_SPEED), rel_len)
            rel_n = np.where(ends, 0.0, rel_n)
        rel_n = rel_n + ~locked
        x = np.clip(rel_n / rel_len, 0.0, 1.0)
        left = 1.0 - x * x * (3.0 - 2.0 * x)                  # share of the released lock still applied
        angle = np.where(locked, pitch, rel[1] * left)
        axis = np.where(locked[:, None], p_axis, axis)
        offset = np.where(locked[:, None], final - a_t, rel[0] * left[:, None])
        final = np.where(locked[:, None], final, a_t + offset)   # free: what is left of the released lock
        releasing = anchored & ~locked & (left > 0.0)          # a carried-on lock's release stays at full weight
        anchored &= locked | releasing
        out_ankle[t], out_axis[t], out_angle[t], out_mode[t] = final, axis, angle, new
        out_full[t] = anchored
        mode = new
    short = ~np.all(out_mode[:KEY_RUN] != FREE, axis=0)      # carried on from the key for too few frames to hold
    out_full[:, short] = False                                                  # the key: the fade applies
    locks = FootLocks(out_ankle, unit(out_axis), out_angle, out_yaw, out_mode, out_full, np.zeros((K, 2), bool))
    return locks if end is None else _onto_end_key(locks, ankle, ball, end, release)


def _onto_end_key(locks: FootLocks, ankle, ball, end, release) -> FootLocks:
    """The last lock of each leg planted at the end pose moved onto that pose's foot: shifted so its held point
    (the ball in a toe lock, the ankle in a heel lock) is where the end pose has it, and turned to its heading
    about that point. The shift grows with a smooth step
    over the free frames before that lock (at least 1 / release, or shift / RELEASE_SPEED frames, as many as the
    swing has; over the whole lock instead when it reaches back to the first frame)."""
    e_ankle, e_ball, planted = (np.asarray(x) for x in end)
    K = len(ankle)
    out = {f: np.array(getattr(locks, f), copy=True) for f in ("ankle", "axis", "pitch", "yaw", "onto_end")}
    last_run = np.all(locks.mode[-KEY_RUN:] != FREE, axis=0)        # the last lock covers the last KEY_RUN frames
    for leg in np.flatnonzero(np.asarray(planted, bool) & last_run):
        free = np.flatnonzero(locks.mode[:, leg] == FREE)
        r0 = int(free[-1]) + 1 if len(free) else 0             # the last lock's first frame
        turn = _foot_turns(locks.axis[:, leg], locks.pitch[:, leg], locks.yaw[:, leg])
        shown = locks.ankle[:, leg] + np.einsum("kij,kj->ki", turn, ball[:, leg] - ankle[:, leg])   # balls (K, 3)
        heel = locks.mode[-1, leg] == HEEL                     # held at the heel: match the ankle, else the ball
        held, key_held = (locks.ankle[:, leg], e_ankle[leg]) if heel else (shown, e_ball[leg])
        shift = key_held - held[-1]
        spin = _wrap(_heading(e_ball[leg] - e_ankle[leg]) - _heading(shown[-1] - locks.ankle[-1, leg]))
        t = np.arange(K)
        if r0 == 0:
            x = (t + 1.0) / (K + 1.0)
        else:
            before = np.flatnonzero(locks.mode[:r0, leg] != FREE)
            swing = r0 - (int(before[-1]) + 1 if len(before) else 0)   # the free frames before it: the swing
            span = min(max(1.0 / release, np.linalg.norm(shift) / RELEASE_SPEED), float(swing))
            x = np.clip((t - (r0 - 1 - span)) / (span + 1.0), 0.0, 1.0)
            x[r0:] = 1.0
        e = x * x * (3.0 - 2.0 * x)                          # (K,)
        moved = e > 0.0
        up = np.broadcast_to(UP, (K, 3))
        if heel:                                               # turned about the ankle
            out["ankle"][:, leg] = locks.ankle[:, leg] + e[:, None] * shift
        else:                                                  # turned about the ball
            out["ankle"][:, leg] = shown + e[:, None] * shift - _rotate(up, e * spin, shown - locks.ankle[:, leg])
        out["axis"][:, leg] = _rotate(up, e * spin, locks.axis[:, leg])
        out["yaw"][:, leg] = locks.yaw[:, leg] + e * spin
        out["onto_end"][:, leg] = moved
    return FootLocks(out["ankle"], out["axis"], out["pitch"], out["yaw"], locks.mode, locks.from_start,
                     out["onto_end"])


def _foot_turns(axis, pitch, yaw):
    """(..., 3, 3) world rotations of the feet: ``yaw`` about the vertical, then ``pitch`` about ``axis``."""
    return axis_angle_matrix(axis, pitch) @ axis_angle_matrix(np.broadcast_to(UP, axis.shape), yaw)


def _wrap(a):
    """Angles (...) wrapped to [-pi, pi)."""
    return np.mod(a + np.pi, 2.0 * np.pi) - np.pi
