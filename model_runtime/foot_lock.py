"""Where each planted foot is held (docs/features.md §Foot IK): heel locks, toe locks and the heel pivot.

A foot has two points that touch the floor, the heel (held by its ankle, the Foot joint) and the ball (the
Toes joint). The network predicts the ankle's contact only, so the ball's lock is derived from it:

- **heel lock** (the ankle's smoothed contact above the threshold, the ball still up: a heel strike): the
  ankle stays where it planted (with a floor, at the height that puts the foot's lowest part on it). A lock
  is planted where the network's ankle settles: on the contact's first frame if the ankle is slow there
  (``begin_step``), else where it first is within :data:`LOOK_AHEAD` frames, and held from the contact's
  first frame on;
- **toe lock** (the ball down: at most ``toe_lift`` above a flat foot's height relative to the ankle): the
  ball stays where it is; the foot lies flat while the network's heel is down and follows the network's
  pitch as its heel lifts (:data:`HEEL_LIFT`); a heel lock that becomes a toe lock brings the ball down
  about the held ankle. It outlasts the contact while the network's ball stays within ``toe_lift`` of its
  height at the plant, so a rolling step lifts the heel first and the ball leaves last;
- **pivot**: while either lock holds, an ankle the leg cannot reach (farther from the hip than
  max(``knee`` * leg length, the network's own hip-ankle distance)) is swung up about the ball instead of
  being slid, the heel lifting as the hips move ahead of a planted foot, up to ``max_pitch``; a held foot still
  out of reach then lets go (released, as below, until its contact ends), a lock out of reach on the frame it
  would begin tries again on the next;
- **release**: a lock the network moved more than ``max_offset`` away is dropped until its contact ends;
- **swings**: between two locks the foot's offset from the network's goes from the one to the other while
  the foot is in the air (:func:`_ease_swings`), and to zero by the frames next to a key that the IK leaves
  to the landing (``guard``); so a foot planted again is planted where the network puts it, not where a
  decaying offset of the last lock would;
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
"""The shift of a last lock onto the end key's foot grows with a smooth step over at least shift / RELEASE_SPEED
frames of the swing before it, where the swing is that long (the foot then moves by at most 1.5 * RELEASE_SPEED m
per frame more than the network's)."""
BEGIN_STEP = CONTACT_SPEED / 30.0
"""A lock begins only on a frame where the network's ankle moves at most this far (m, at 30 fps): the contact
speed of the training labels (``motion.CONTACT_SPEED``), so a foot still swinging is not stopped dead."""
KEY_RUN = 3
"""A lock is carried on from a key's planted foot (or moved onto it) only if it holds for at least this many
frames next to the key (the two frames the landing's fade leaves alone, and one more)."""
MAX_PITCH = float(np.radians(60.0))
"""The most (radians) the heel pivot raises a held heel about the ball."""
LOOK_AHEAD = 6
"""Frames a contact may begin before the network's ankle slows down (``begin_step``) and still be locked
from its first frame, at the point where the ankle then settles (the swing before it eases onto that point)."""
REACH_SLACK = 0.015
"""How much further (m) than the network's own ankle a lock may hold the foot from the hip before the heel
pivots, up to :data:`REACH_LIMIT` of the leg (a lock planted where the foot settles is a little ahead of a leg
the network has straight at heel strike)."""
REACH_LIMIT = 0.97
HEEL_LIFT = 0.02
SWING_LEAD = 0.8
"""How a swing's correction is spread over it (:func:`_ease_swings`): in proportion to the network's ankle height
above its lowest in the swing, times SWING_LEAD per frame, so it is made in the air and early, and the leg gets
back to the network's pose soon (1.0: by height alone, 1-1.5 % more L2Q against 10-25 % less foot skate)."""
CATCH_UP = 0.02
"""The fastest average pace (m per frame) at which a swing next to a key takes a lock's offset to zero: a lock
whose swing to the key is shorter than that lets go (or begins) as much earlier (later) as it needs, instead
of snapping the foot to the key's."""
"""How far (m) the network's heel rises above a flat foot's height, relative to the ball, before a toe-locked
foot follows the network's pitch entirely (below it, the foot is held flat: :func:`_flattened`)."""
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
               begin_step=BEGIN_STEP, ball_y=None, start=None, end=None, guard=0) -> FootLocks:
    """hip, ankle, ball (K, 2, 3): the network's hip, ankle (Foot) and ball (Toes) joint world positions;
    contact (K, 2) the ankles' smoothed contacts (a lock begins where one is above ``threshold`` and the
    ankle moves at most ``begin_step`` m that frame); lengths (2,) thigh + shin; planted_y (K, 2) the ankle height
    that puts each foot on the floor, or None (no floor: planted where it touched); ball_y: the height of a
    ball on that floor, where a toe lock holds it (None: where it touched).
    start: None, or (ankle (2, 3), ball (2, 3), planted (2,) bool) of the pose before the first frame (a key):
    a planted foot there is held from it, as if its lock had begun before the gap. end: the same of the pose
    after the last frame: a foot planted there whose last lock reaches the end is held where that pose has
    it, the shift spread over the swing before it with a smooth step (:func:`_onto_end_key`).
    Between locks the swings ease from lock to lock (:func:`_ease_swings`), to a zero offset on the ``guard``
    frames next to each key; ``release``: the shortest approach (1 / release frames) of a last lock moved onto
    the end key's foot. -> :class:`FootLocks`."""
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
    settle = _settle_frames(contact_on, fast)
    own = np.linalg.norm(ankle - hip, axis=-1)                         # the network's hip-ankle distances
    legs = np.asarray(lengths, np.float64)
    reach = np.maximum(np.maximum(knee * legs, own), np.minimum(own + REACH_SLACK, REACH_LIMIT * legs))
    for leg in range(2):
        first = None
        if start is not None and K and bool(np.asarray(start[2])[leg]):
            s_ankle, s_ball = np.asarray(start[0], np.float64)[leg], np.asarray(start[1], np.float64)[leg]
            first = (s_ankle, s_ball, s_ball[1] - s_ankle[1] <= FLAT_DROP + toe_lift)
        _plan_leg(ankle[:, leg], ball[:, leg], hip[:, leg], contact_on[:, leg], flat[:, leg], settle[:, leg],
                  reach[:, leg], None if planted_y is None else np.broadcast_to(planted_y, (K, 2))[:, leg],
                  ball_y, first, max_offset, toe_lift, max_pitch,
                  (out_ankle[:, leg], out_axis[:, leg], out_angle[:, leg], out_mode[:, leg], out_full[:, leg]))
        _ease_swings(ankle[:, leg], out_ankle[:, leg], out_angle[:, leg], out_mode[:, leg], out_full[:, leg], guard)
    short = ~np.all(out_mode[:KEY_RUN] != FREE, axis=0)      # carried on from the key for too few frames to hold
    out_full[:, short] = False                                                  # the key: the fade applies
    locks = FootLocks(out_ankle, unit(out_axis), out_angle, out_yaw, out_mode, out_full, np.zeros((K, 2), bool))
    return locks if end is None else _onto_end_key(locks, ankle, ball, end, release)


def _settle_frames(contact_on, fast, look_ahead=None):
    """(K, 2) int: for each frame and leg, the frame where a lock beginning there is planted: the frame itself
    where the contact is on and the network's ankle slow, else the first such frame at most ``look_ahead``
    (default :data:`LOOK_AHEAD`) frames later in the same contact; -1 where none (no lock begins).
    contact_on, fast: (K, 2) bool."""
    look_ahead = LOOK_AHEAD if look_ahead is None else look_ahead
    K = len(contact_on)
    out = np.full((K, 2), -1, int)
    for leg in range(2):
        nxt = -1
        for t in range(K - 1, -1, -1):
            if not contact_on[t, leg]:
                nxt = -1
            elif not fast[t, leg]:
                nxt = t
            if nxt >= 0 and nxt - t <= look_ahead:
                out[t, leg] = nxt
    return out


def _plan_leg(ankle, ball, hip, contact_on, flat, settle, reach, planted_y, ball_y, first, max_offset,
              toe_lift, max_pitch, out):
    """One leg of :func:`plan_locks`, frame by frame in plain Python floats (the locks are sequential, and
    numpy's per-call cost dominates on 3-vectors). ankle, ball, hip (K, 3); contact_on, flat (K,) bool;
    settle (K,) int (:func:`_settle_frames`); reach (K,); planted_y (K,) or None; ball_y float or None; first:
    (ankle, ball, flat) of a planted start pose or None; out: (ankle (K, 3), axis (K, 3), pitch (K,), mode (K,),
    full (K,)) written in place. A lock is planted where the network's foot settles (its point at the settle
    frame), and the swing before it eases onto it (:func:`_ease_swings`)."""
    o_ankle, o_axis, o_angle, o_mode, o_full = out
    A, B, H = ankle.tolist(), ball.tolist(), hip.tolist()
    mode, blocked, toe_ref = FREE, False, 0.0
    heel, toe, offset, axis, angle = [0.0] * 3, [0.0] * 3, [0.0] * 3, [1.0, 0.0, 0.0], 0.0
    anchored = False
    flat_foot = None
    if first is not None:
        mode = TOE if first[2] else HEEL
        flat_foot = _flat(_sub(list(map(float, first[1])), list(map(float, first[0]))))
        heel, toe = list(map(float, first[0])), list(map(float, first[1]))
        toe_ref = min(float(first[1][1]), B[0][1]) if len(B) else float(first[1][1])
        anchored = True
    prev_final = None
    for t in range(len(A)):
        a, b, h = A[t], B[t], H[t]
        foot = _sub(b, a)
        prev = mode
        too_far = ((prev == HEEL and _dist(heel, a) > max_offset) or (prev == TOE and _dist(toe, b) > max_offset))
        on = bool(contact_on[t])
        blocked = (blocked or too_far) and on             # released until this contact ends
        rolling = prev != FREE and not too_far and b[1] <= toe_ref + toe_lift      # the ball not lifted yet
        new = FREE
        if on and not blocked and (prev != FREE or settle[t] >= 0):
            new = TOE if (flat[t] or prev == TOE) else HEEL
        if not on and rolling and (prev == TOE or flat[t]):
            new = TOE
        if new == TOE and prev != TOE:
            toe_ref = b[1]
        s = int(settle[t]) if prev == FREE and settle[t] >= 0 else t     # where a new lock is planted
        # the held points
        if new == HEEL:
            if prev == FREE:
                heel = list(A[s])                         # where the network's foot settles
            elif prev != HEEL:
                heel = _add(a, offset)                    # a toe lock's ankle as it is shown now
            if planted_y is not None:
                heel = [heel[0], float(planted_y[t]), heel[2]]
        if new == TOE and prev != TOE:
            flat_foot = _flat(foot)
            if prev == FREE:
                toe = list(B[s])
            else:                                         # from a heel lock: the foot comes down about the
                toe = _add(heel if prev_final is None else prev_final, _flattened(foot, flat_foot)[0])
            if ball_y is not None:
                toe[1] = float(ball_y)
        # unpivoted target and the pivot
        pitch, p_axis = angle, axis
        if new == FREE:
            final = a
        else:
            held_foot, q_flat = foot, None
            if new == TOE:                                # the foot flat while the network's heel is down
                held_foot, q_flat = _flattened(foot, flat_foot)
            target = heel if new == HEEL else _sub(toe, held_foot)
            pivot_ball = toe if new == TOE else _add(target, foot)
            back = _sub(target, pivot_ball)
            room = max(max_pitch - _heel_angle(held_foot), 0.0)    # the heel's total rise stays within max_pitch
            pitch, p_axis = heel_pivot(h, pivot_ball, back, float(reach[t]), room)
            final = _add(pivot_ball, _rot(p_axis, pitch, back))
            if q_flat is not None:                        # the foot's turn: flattened, then pivoted
                pitch, p_axis = _compose(p_axis, pitch, q_flat)
            if _dist(final, h) > reach[t] + 1e-6:         # out of reach even pivoted: the hips have left the
                new = FREE                                # foot, it lets go (a lock not begun yet tries again
                blocked = blocked or (on and prev != FREE)    # on the next frame)
        if new != FREE:
            angle, axis, offset = pitch, p_axis, _sub(final, a)
        else:                                             # a swing: eased from lock to lock by _ease_swings
            angle, offset, final, anchored = 0.0, [0.0] * 3, a, False
        o_ankle[t], o_axis[t], o_angle[t], o_mode[t], o_full[t] = final, axis, angle, new, anchored
        prev_final, mode = final, new


def _ease_swings(ankle, o_ankle, o_angle, o_mode, o_full, guard=0):
    """Each free run (a swing) rewritten in place: its offset from the network's ankle goes from the lock before
    it to the lock after it (zero on the ``guard`` frames next to a key) with a smooth step whose progress grows
    with the network's ankle height over the run, leaning early (:data:`SWING_LEAD`), so the correction is made
    while the foot is in the air and a foot near the floor does not slide; the heel pivot's pitch goes to zero
    the same way. A swing after a lock
    carried on from the start key keeps that key's full weight (``o_full``). ankle, o_ankle (K, 3); o_angle,
    o_mode, o_full (K,).

    Without it, a lock let go decays on its own, and a foot planted again before the decay is over is planted
    where the stale offset puts it (up to 17 cm from the network's foot, measured on a 2 m walk)."""
    K = len(o_mode)
    free = np.r_[o_mode == FREE, False]
    t = 0
    while t < K:
        if not free[t]:
            t += 1
            continue
        r0 = t
        while free[t]:
            t += 1
        r1 = t                                            # free frames r0 .. r1 - 1
        if r0 == 0 and r1 == K:
            break                                         # never locked
        if r1 == K and r0 > 0:                            # the last swing, to the target key: let the lock go
            r0 = _catch_up(ankle, o_ankle, o_mode, r0 - 1, -1, max(K - guard, 0) - r0) + 1   # early if it must
        if r0 == 0 and r1 < K:                            # the first, from the start key: plant it late
            r1 = t = _catch_up(ankle, o_ankle, o_mode, r1, 1, r1 - guard)
        o0 = o_ankle[r0 - 1] - ankle[r0 - 1] if r0 > 0 else np.zeros(3)
        o1 = o_ankle[r1] - ankle[r1] if r1 < K else np.zeros(3)
        a0 = o_angle[r0 - 1] if r0 > 0 else 0.0
        s0 = r0 if r0 > 0 else min(guard, r1)             # the eased frames s0 .. s1 - 1; the guard frames
        s1 = r1 if r1 < K else max(K - guard, s0)         # next to a key keep the network's foot
        o_ankle[r0:s0], o_angle[r0:s0] = ankle[r0:s0], 0.0
        o_ankle[s1:r1], o_angle[s1:r1] = ankle[s1:r1], 0.0
        if s1 > s0:
            y = ankle[s0:s1, 1]
            weight = (y - y.min() + 1e-4) * SWING_LEAD ** np.arange(s1 - s0)    # (s1 - s0,): high and early
            c = np.cumsum(np.r_[weight, weight[-1]])
            u = c[:-1] / c[-1]
            e = u * u * (3.0 - 2.0 * u)
            o_ankle[s0:s1] = ankle[s0:s1] + o0 + e[:, None] * (o1 - o0)
            o_angle[s0:s1] = a0 * (1.0 - e)
        if r0 > 0 and o_full[r0 - 1]:
            o_full[r0:r1] = True


def _catch_up(ankle, o_ankle, o_mode, edge, step, frames):
    """A lock next to a swing that must reach a zero offset at a key's guard frames in ``frames`` frames: if its
    offset at ``edge`` (the lock's frame next to the swing) needs more than that at :data:`CATCH_UP` m per
    frame, its frames from ``edge`` on, going away from the swing (``step`` -1: back; +1: on), become part of the
    swing (FREE in ``o_mode``, in place) until it has enough. -> the lock's new frame next to the swing."""
    K = len(o_mode)
    while True:
        need = int(math.ceil(_length((o_ankle[edge] - ankle[edge]).tolist()) / CATCH_UP))
        nxt = edge + step
        if need <= frames or not 0 <= nxt < K or o_mode[nxt] == FREE:
            return edge
        o_mode[edge] = FREE
        edge, frames = nxt, frames + 1


def _heel_angle(foot) -> float:
    """How far (radians) the ankle -> ball 3-list ``foot`` is pitched heel-up from a flat foot (negative: toes up)."""
    f = max(_length(foot), 1e-9)
    return math.asin(min(max(-foot[1] / f, -1.0), 1.0)) - math.asin(min(max(-FLAT_DROP / f, -1.0), 1.0))


def _flat(foot):
    """The ankle -> ball 3-list ``foot`` laid flat: its heading and length, the ball FLAT_DROP below the ankle."""
    f = _length(foot)
    drop = max(min(FLAT_DROP, f), -f)
    hx, hz = foot[0], foot[2]
    n = math.hypot(hx, hz)
    hx, hz = (hx / n, hz / n) if n > 1e-9 else (0.0, 1.0)
    r = math.sqrt(max(f * f - drop * drop, 0.0))
    return [hx * r, drop, hz * r]


def _flattened(foot, flat_foot):
    """A toe-locked foot (ankle -> ball 3-lists): the flat foot it was planted with while the network's heel
    is down, turning into the network's own ``foot`` as its heel lifts (by a smooth step over
    :data:`HEEL_LIFT`), so a planted flat foot stays put and a rolling one follows the network's pitch.
    -> (the held foot 3-list, its turn from ``foot`` as a (w, x, y, z) quaternion)."""
    lift = FLAT_DROP - foot[1]                            # > 0: the network's heel is above its flat height
    x = min(max(lift / HEEL_LIFT, 0.0), 1.0)
    w = x * x * (3.0 - 2.0 * x)
    v = [flat_foot[i] + w * (foot[i] - flat_foot[i]) for i in range(3)]
    n, f = _length(v), _length(foot)
    v = [c * f / n for c in v] if n > 1e-9 else list(foot)
    return v, _turn_between(foot, v)


def _turn_between(u, v):
    """The shortest rotation (w, x, y, z) taking the direction of 3-list u to that of v."""
    nu, nv = _length(u), _length(v)
    if nu < 1e-12 or nv < 1e-12:
        return (1.0, 0.0, 0.0, 0.0)
    c = _crs(u, v)
    w = nu * nv + _dot(u, v)
    n = math.sqrt(w * w + _dot(c, c))
    if n < 1e-12:                                         # opposite: never for a foot within HEEL_LIFT
        return (1.0, 0.0, 0.0, 0.0)
    return (w / n, c[0] / n, c[1] / n, c[2] / n)


def _compose(axis, angle, q):
    """The rotation ``q`` (w, x, y, z) followed by ``angle`` radians about the unit 3-list ``axis``, as
    (angle >= 0, unit axis 3-list)."""
    s, c = math.sin(angle / 2.0), math.cos(angle / 2.0)
    p = (c, axis[0] * s, axis[1] * s, axis[2] * s)
    w = p[0] * q[0] - p[1] * q[1] - p[2] * q[2] - p[3] * q[3]
    x = p[0] * q[1] + p[1] * q[0] + p[2] * q[3] - p[3] * q[2]
    y = p[0] * q[2] - p[1] * q[3] + p[2] * q[0] + p[3] * q[1]
    z = p[0] * q[3] + p[1] * q[2] - p[2] * q[1] + p[3] * q[0]
    if w < 0.0:
        w, x, y, z = -w, -x, -y, -z
    n = math.sqrt(x * x + y * y + z * z)
    if n < 1e-12:
        return 0.0, list(axis)
    return 2.0 * math.atan2(n, w), [x / n, y / n, z / n]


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
        key_foot, own_foot = e_ball[leg] - e_ankle[leg], shown[-1] - locks.ankle[-1, leg]
        spin = _wrap(_heading(key_foot) - _heading(own_foot)) * _heading_weight(key_foot, own_foot)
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


def unfaded(mode, from_start, onto_end, guard=0) -> np.ndarray:
    """(K, 2) bool: the frames whose locks and eased swings need no fade next to the keys (the swings already
    ease from and to a zero offset on the ``guard`` frames next to each key, :func:`_ease_swings`): every frame
    except the locks that reach into those guard frames without being carried on from or onto that key, and the
    free frames next to those. mode, from_start, onto_end: (K, 2) as in :class:`FootLocks`."""
    K = len(mode)
    out = np.ones((K, 2), bool)
    for leg in range(2):
        m = np.asarray(mode)[:, leg] != FREE
        edges = np.flatnonzero(np.diff(np.concatenate([[-1], m.astype(int), [-1]])) != 0)
        runs = list(zip(edges[:-1], edges[1:], strict=True))          # every run of equal lock state
        for i, (a, b) in enumerate(runs):
            if not m[a]:
                continue
            at_start = a < max(guard, 1) and not from_start[0, leg]
            at_end = b > K - max(guard, 1) and not onto_end[-1, leg]
            if at_start or at_end:
                lo = runs[i - 1][0] if i > 0 else a
                hi = runs[i + 1][1] if i + 1 < len(runs) else b
                out[lo:hi, leg] = False
    return out


def _heading_weight(*feet) -> float:
    """How much the headings of ankle -> ball vectors (3,) can be trusted: 1 while each one's horizontal part is
    at least half the foot's length, down to 0 (smoothly) at a fifth of it: a foot pointing down (on tiptoe,
    kneeling) has no heading to turn to, and turning to its noise spun feet by up to 180 degrees."""
    h = min(float(np.hypot(f[0], f[2])) for f in feet) / FOOT_LENGTH
    x = min(max((h - 0.2) / 0.3, 0.0), 1.0)
    return x * x * (3.0 - 2.0 * x)


def _foot_turns(axis, pitch, yaw):
    """(..., 3, 3) world rotations of the feet: ``yaw`` about the vertical, then ``pitch`` about ``axis``."""
    return axis_angle_matrix(axis, pitch) @ axis_angle_matrix(np.broadcast_to(UP, axis.shape), yaw)


def _wrap(a):
    """Angles (...) wrapped to [-pi, pi)."""
    return np.mod(a + np.pi, 2.0 * np.pi) - np.pi
