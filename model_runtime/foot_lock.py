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
  being slid, the heel lifting as the hips move ahead of a planted foot, up to ``max_pitch``; a held foot still
  out of reach then lets go (released, as below, until its contact ends), a lock out of reach on the frame it
  would begin tries again on the next;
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
import math

import numpy as np

from .floor import STANCE_ANKLE_HEIGHT, STANCE_TOE_HEIGHT
from .kinematics import axis_angle_matrix, unit
from .motion import CONTACT_SPEED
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


def _heading(v):
    """Heading (...) in radians of the horizontal part of v (..., 3): atan2(x, z)."""
    return np.arctan2(v[..., 0], v[..., 2])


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
    ankle, ball, hip = (np.asarray(x, np.float64) for x in (ankle, ball, hip))
    out_ankle = np.array(ankle, copy=True)
    out_axis = np.zeros((K, 2, 3))
    out_axis[..., 0] = 1.0
    out_angle = np.zeros((K, 2))
    out_yaw = np.zeros((K, 2))
    out_mode = np.zeros((K, 2), int)
    out_full = np.zeros((K, 2), bool)
    # what does not depend on the locks, for every frame at once
    contact_on = np.asarray(contact) > threshold
    flat = (ball[..., 1] - ankle[..., 1]) <= FLAT_DROP + toe_lift       # the ball is down: hold it, not the heel
    fast = np.zeros((K, 2), bool)
    fast[1:] = np.linalg.norm(np.diff(ankle, axis=0), axis=-1) > begin_step
    reach = np.maximum(knee * np.asarray(lengths, np.float64), np.linalg.norm(ankle - hip, axis=-1))
    for leg in range(2):
        first = None
        if start is not None and K and bool(np.asarray(start[2])[leg]):
            s_ankle, s_ball = np.asarray(start[0], np.float64)[leg], np.asarray(start[1], np.float64)[leg]
            first = (s_ankle, s_ball, s_ball[1] - s_ankle[1] <= FLAT_DROP + toe_lift)
        _plan_leg(ankle[:, leg], ball[:, leg], hip[:, leg], contact_on[:, leg], flat[:, leg], fast[:, leg],
                  reach[:, leg], None if planted_y is None else np.broadcast_to(planted_y, (K, 2))[:, leg],
                  ball_y, first, release, max_offset, toe_lift, max_pitch,
                  (out_ankle[:, leg], out_axis[:, leg], out_angle[:, leg], out_mode[:, leg], out_full[:, leg]))
    short = ~np.all(out_mode[:KEY_RUN] != FREE, axis=0)      # carried on from the key for too few frames to hold
    out_full[:, short] = False                                                  # the key: the fade applies
    locks = FootLocks(out_ankle, unit(out_axis), out_angle, out_yaw, out_mode, out_full, np.zeros((K, 2), bool))
    return locks if end is None else _onto_end_key(locks, ankle, ball, end, release)


def _plan_leg(ankle, ball, hip, contact_on, flat, fast, reach, planted_y, ball_y, first, release, max_offset,
              toe_lift, max_pitch, out):
    """One leg of :func:`plan_locks`, frame by frame in plain Python floats (the locks are sequential, and
    numpy's per-call cost dominates on 3-vectors). ankle, ball, hip (K, 3); contact_on, flat, fast (K,) bool;
    reach (K,); planted_y (K,) or None; ball_y float or None; first: (ankle, ball, flat) of a planted start
    pose or None; out: (ankle (K, 3), axis (K, 3), pitch (K,), mode (K,), full (K,)) written in place."""
    o_ankle, o_axis, o_angle, o_mode, o_full = out
    A, B, H = ankle.tolist(), ball.tolist(), hip.tolist()
    mode, blocked, toe_ref = FREE, False, 0.0
    heel, toe, offset, axis, angle = [0.0] * 3, [0.0] * 3, [0.0] * 3, [1.0, 0.0, 0.0], 0.0
    rel_off, rel_ang, rel_n, rel_len = [0.0] * 3, 0.0, 0.0, 1.0
    anchored = False
    if first is not None:
        mode = TOE if first[2] else HEEL
        heel, toe = list(map(float, first[0])), list(map(float, first[1]))
        toe_ref = min(float(first[1][1]), B[0][1]) if len(B) else float(first[1][1])
        anchored = True
    prev_final = None
    for t in range(len(A)):
        a, b, h = A[t], B[t], H[t]
        foot = _sub(b, a)
        prev = mode
        shown = _add(prev_final, _rot(axis, angle, _sub(B[t - 1], A[t - 1]))) if t else b   # the ball last frame
        held_toe = toe if prev == TOE else shown
        too_far = ((prev == HEEL and _dist(heel, a) > max_offset) or (prev == TOE and _dist(toe, b) > max_offset))
        on = bool(contact_on[t])
        blocked = (blocked or too_far) and on             # released until this contact ends
        rolling = prev != FREE and not too_far and b[1] <= toe_ref + toe_lift      # the ball not lifted yet
        new = FREE
        if on and not blocked and (prev != FREE or not fast[t]):
            new = TOE if (flat[t] or prev == TOE) else HEEL
        if not on and rolling and (prev == TOE or flat[t]):
            new = TOE
        if new == TOE and prev != TOE:
            toe_ref = b[1]
        # the held points
        if new == HEEL:
            if prev != HEEL:
                heel = _add(a, offset)                    # plant where the foot is shown now
            if planted_y is not None:
                heel = [heel[0], float(planted_y[t]), heel[2]]
        if new == TOE and prev != TOE:
            toe = list(held_toe)
            if ball_y is not None:
                toe[1] = float(ball_y)
        # unpivoted target and the pivot
        pitch, p_axis = angle, axis
        if new == FREE:
            final = _add(a, offset)
        else:
            target = heel if new == HEEL else _sub(toe, foot)
            pivot_ball = toe if new == TOE else _add(target, foot)
            back = _sub(target, pivot_ball)
            pitch, p_axis = heel_pivot(h, pivot_ball, back, float(reach[t]), max_pitch)
            final = _add(pivot_ball, _rot(p_axis, pitch, back))
            if _dist(final, h) > reach[t] + 1e-6:         # out of reach even pivoted: the hips have left the
                new = FREE                                # foot, it lets go (a lock not begun yet tries again
                blocked = blocked or (on and prev != FREE)    # on the next frame)
        # the release
        locked = new != FREE
        if not locked and prev != FREE:
            rel_off, rel_ang = offset, angle
            size = max(_length(offset), FOOT_LENGTH * abs(angle))
            rel_len, rel_n = max(1.0 / release, size / RELEASE_SPEED), 0.0
        if locked:
            angle, axis, offset = pitch, p_axis, _sub(final, a)
        else:
            rel_n += 1.0
            x = min(max(rel_n / rel_len, 0.0), 1.0)
            left = 1.0 - x * x * (3.0 - 2.0 * x)          # share of the released lock still applied
            angle, offset = rel_ang * left, [v * left for v in rel_off]
            final = _add(a, offset)
            anchored = anchored and left > 0.0            # a carried-on lock's release stays at full weight
        o_ankle[t], o_axis[t], o_angle[t], o_mode[t], o_full[t] = final, axis, angle, new, anchored
        prev_final, mode = final, new


def _sub(u, v):
    return [u[0] - v[0], u[1] - v[1], u[2] - v[2]]


def _add(u, v):
    return [u[0] + v[0], u[1] + v[1], u[2] + v[2]]


def _dot(u, v):
    return u[0] * v[0] + u[1] * v[1] + u[2] * v[2]


def _crs(u, v):
    return [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]


def _length(u):
    return math.sqrt(_dot(u, u))


def _dist(u, v):
    return _length(_sub(u, v))


def _rot(axis, angle, v):
    """v rotated about the unit axis by angle (Rodrigues), 3-lists."""
    c, s = math.cos(angle), math.sin(angle)
    k = _dot(axis, v) * (1.0 - c)
    w = _crs(axis, v)
    return [v[i] * c + w[i] * s + axis[i] * k for i in range(3)]


def heel_pivot(hip, ball, heel_vec, reach, max_pitch):
    """Pitch in radians, 0..max_pitch, that brings the ankle ``ball + heel_vec`` (rotated up about the ball,
    about ``axis``) to within ``reach`` of the hip; the axis is horizontal, across the foot. -> (pitch, axis).

    hip, ball, heel_vec: 3-sequences (heel_vec: ball -> ankle); reach: float. Solved in closed form: the
    rotated ankle is ball + heel_vec cos t + (axis x heel_vec) sin t, and its squared distance to the hip
    is |d|^2 + f^2 + a cos t + b sin t with d = ball - hip, f = |heel_vec|."""
    axis = _crs([heel_vec[0], 0.0, heel_vec[2]], [0.0, 1.0, 0.0])
    n = _length(axis)
    axis = [axis[0] / n, axis[1] / n, axis[2] / n] if n > 1e-9 else [1.0, 0.0, 0.0]
    w = _crs(axis, heel_vec)
    d = _sub(ball, hip)
    a = 2.0 * _dot(d, heel_vec)
    b = 2.0 * _dot(d, w)
    c = reach * reach - _dot(d, d) - _dot(heel_vec, heel_vec)
    if a <= c:                                            # in reach at pitch 0
        return 0.0, axis
    r = max(math.hypot(a, b), 1e-12)
    phi = math.atan2(b, a)
    if c / r < -1.0:                                      # never reachable: as close as pitching allows
        t = phi + math.pi
    else:
        t = (phi + math.acos(min(c / r, 1.0))) % (2.0 * math.pi)
    return min(max(t, 0.0), max_pitch), axis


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
        spun = axis_angle_matrix(np.broadcast_to(UP, (K, 3)), e * spin)          # (K, 3, 3)
        if heel:                                               # turned about the ankle
            out["ankle"][:, leg] = locks.ankle[:, leg] + e[:, None] * shift
        else:                                                  # turned about the ball
            heel_side = np.einsum("kij,kj->ki", spun, shown - locks.ankle[:, leg])
            out["ankle"][:, leg] = shown + e[:, None] * shift - heel_side
        out["axis"][:, leg] = np.einsum("kij,kj->ki", spun, locks.axis[:, leg])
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
