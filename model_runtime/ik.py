"""Foot IK from the predicted contacts (docs/features.md §Foot IK): analytic two-bone leg IK + foot locking.

Post-pass over a generated 30 Hz motion. Where each planted foot is held (heel and toe locks, the heel
pivot, the held heading) is planned by :mod:`.foot_lock`; this module turns the legs to put the feet
there. The IK is faded out near both keys (zero on the two frames next to each key) so the landing
conditions still hold.
"""
from __future__ import annotations

import numpy as np

from . import floor as floor_heights
from . import quat
from .foot_lock import plan_locks, unfaded
from .kinematics import axis_angle_matrix, unit
from .quat import cross
from .skeleton import LEG_CHAINS, SKELETON

FOOT_CONTACTS = tuple(SKELETON.contact_joints.index(c[2]) for c in LEG_CHAINS)
"""Index into the 5 contacts of each leg chain's ankle (Foot_L, Foot_R)."""
BALLS = tuple(SKELETON.children(c[2])[0] for c in LEG_CHAINS)
"""The Toes joint (the ball of the foot) of each leg chain (L, R)."""
LEG_LENGTHS = np.array([np.linalg.norm(SKELETON.offsets[c[1]]) + np.linalg.norm(SKELETON.offsets[c[2]])
                        for c in LEG_CHAINS])
"""Thigh + shin (m) of each leg chain (L, R)."""


def _acos(x):
    return np.arccos(np.clip(x, -1.0, 1.0))


def soft_reach(d, reach, current, knee=0.9, limit=0.985):
    """Hip-to-target distances d (...) softly limited below ``limit * reach`` (reach = leg length): unchanged
    up to max(knee * reach, current) (current = the pose's own hip-to-ankle distance, so a target at the
    ankle never moves it), then a C1 tanh saturation, so targets at the edge never snap the knee straight."""
    k = np.maximum(knee * reach, current)
    span = np.maximum(limit * reach - k, 1e-6)
    return np.where(d <= k, d, k + span * np.tanh((d - k) / span))


def two_bone_ik(a, b, c, target, Ra, Rb, bend_hint, eps=1e-4, backward=None):
    """Analytic two-bone IK keeping the knee plane, the knee bent forward.

    a, b, c: hip, knee, ankle world positions (..., 3); target (..., 3); Ra, Rb: world rotations of the
    hip and knee joints (..., 3, 3); bend_hint (..., 3): direction the knee bends toward when the leg is
    straight (the character's forward); backward (...) bool or None: knees bent the wrong way now
    (hyperextended, :func:`knee_flexion` < 0), which are solved through straight onto the forward side of
    their plane instead of being bent further back. Returns new (Ra, Rb); the ankle lands on the target when
    it is within 90 % of the leg's length, beyond that the reach saturates smoothly (:func:`soft_reach`).
    """
    lab = np.linalg.norm(b - a, axis=-1)
    lcb = np.linalg.norm(b - c, axis=-1)
    cur = np.linalg.norm(c - a, axis=-1)
    lat = np.clip(soft_reach(np.linalg.norm(target - a, axis=-1), lab + lcb, cur),
                  np.minimum(np.abs(lab - lcb) + eps, cur), np.maximum(lab + lcb - eps, cur))
    ac, ab, at = unit(c - a), unit(b - a), unit(target - a)
    ac_ab_0 = _acos(np.sum(ac * ab, -1))
    ba_bc_0 = _acos(np.sum(unit(a - b) * unit(c - b), -1))
    ac_at_0 = _acos(np.sum(ac * at, -1))
    ac_ab_1 = _acos((lcb ** 2 - lab ** 2 - lat ** 2) / (-2.0 * lab * lat))
    ba_bc_1 = _acos((lat ** 2 - lab ** 2 - lcb ** 2) / (-2.0 * lab * lcb))
    axis0 = cross(ac, ab)
    n0 = np.linalg.norm(axis0, axis=-1, keepdims=True)
    axis0 = np.where(n0 > 1e-6, axis0, cross(ac, bend_hint))
    axis0 = unit(axis0)
    axis1 = cross(ac, at)
    n1 = np.linalg.norm(axis1, axis=-1, keepdims=True)
    axis1 = np.where(n1 > 1e-9, axis1 / np.maximum(n1, 1e-12), axis0)
    if backward is not None:        # the knee on the wrong side: in its plane, from -angle now to +angle wanted
        back = np.asarray(backward, bool) & (n0[..., 0] > 1e-6)
        axis0 = np.where(back[..., None], -axis0, axis0)
        ac_ab_0 = np.where(back, -ac_ab_0, ac_ab_0)
        ba_bc_0 = np.where(back, 2.0 * np.pi - ba_bc_0, ba_bc_0)
    r0 = axis_angle_matrix(axis0, ac_ab_1 - ac_ab_0)
    r1 = axis_angle_matrix(axis0, ba_bc_1 - ba_bc_0)
    r2 = axis_angle_matrix(axis1, ac_at_0)
    r20 = r2 @ r0
    return r20 @ Ra, r20 @ r1 @ Rb


def knee_flexion(knee_local_rot):
    """Signed flexion (radians) of knees from their parent-local rotations (..., 4): the angle about the
    joint's local Y axis, positive when bent forward (the training skeleton's knees are hinges about local Y
    that only ever bend that way: tests/runtime/test_foot_ik.py), negative when hyperextended."""
    q = np.asarray(knee_local_rot, np.float64)
    return 2.0 * np.arctan2(q[..., 2] * np.sign(q[..., 0] + (q[..., 0] == 0)), np.abs(q[..., 0]))


def fade_sides(times, duration, fade_s, guard_frames=None, dt=1.0 / 30.0):
    """The IK's fade next to the keys, as two factors (K,), (K,) whose product is the weight: 0 on the
    ``guard_frames`` next to each key, smooth-step ramps of ``fade_s`` inside; the fade in after the start key
    and the fade out before the target key (a foot held from or onto a key replaces that key's factor)."""
    guard_frames = GUARD_FRAMES if guard_frames is None else guard_frames
    t = np.asarray(times, np.float64)
    t_in = (guard_frames + 0.5) * dt
    t_out = duration - (guard_frames + 0.5) * dt
    L = max(fade_s, dt)
    a = np.clip((t - t_in) / L, 0.0, 1.0)
    b = np.clip((t_out - t) / L, 0.0, 1.0)
    s = lambda x: np.where(x > 0.0, x * x * (3.0 - 2.0 * x), 0.0)  # noqa: E731
    return s(a), s(b)


GUARD_FRAMES = 2
"""Generated frames next to each key that the foot IK leaves to the landing (unless a foot is held from or onto
that key): the fade is zero there, and the eased swings reach a zero offset there."""
KEY_PLANTED = 0.02
"""A key's foot whose lowest part is within this (m) of the floor, with the network's contact on next to the
key, is planted there: its lock is carried on from the key's own foot (``plan_locks(start=...)``)."""
ANCHOR_MIN_FRAMES = 8
"""Generated frames a gap needs for the locks carried on from the keys: shorter gaps keep the fade for those
feet and stay close to the interpolation of the keys (docs/features.md §Short gaps), which holds a planted foot
well already (at 5 frames, carrying the keys' feet on made L2Q worse than interpolation's; from 10 frames on it
cuts the foot skate to a third)."""


def apply_foot_ik(local_rot, hips_pos, contacts, times, duration, root_fwd, fade_s=0.2, threshold=0.5,
                  release=0.5, max_offset=0.2, floor=None, keys=None):
    """Foot-locking leg IK over a motion: local_rot (K, J, 4), hips (K, 3), contacts (K, 5), times (K,),
    root_fwd (K, 3) facing (the knee's bend hint). Returns a new local_rot (K, J, 4); Hips untouched.
    floor: canonical floor height (``floor.keys_floor``) the locked feet stand on; None: no floor.
    keys: ((local_rot (J, 4), hips (3,)) of the start key, same of the target key) or None.

    Heel and toe locks, the heel pivot and the swings between them: :mod:`.foot_lock`. The :data:`GUARD_FRAMES`
    next to each key keep the network's foot, and the swings next to a key ease to it; only a lock that reaches
    into those frames fades (:func:`fade_sides`), except for a foot planted at that key (:data:`KEY_PLANTED`):
    it is held where the key has it, from the key until its lock ends, so it does not slide into or out of
    the key."""
    K = len(local_rot)
    if K == 0:
        return local_rot
    wp, wr = quat.fk(local_rot, hips_pos, SKELETON.offsets, SKELETON.parents)
    chains = np.array(LEG_CHAINS)                      # (2, 3) hip, knee, ankle
    hip, ankle, ball = wp[:, chains[:, 0]], wp[:, chains[:, 2]], wp[:, list(BALLS)]   # (K, 2, 3)
    foot_c = contacts[:, list(FOOT_CONTACTS)]
    planted_y = None
    if floor is not None:
        planted_y = floor_heights.planted_ankle_heights(ankle[..., 1], ball[..., 1], floor)
    start, end = _planted_keys(keys, floor, foot_c, threshold) if K >= ANCHOR_MIN_FRAMES else (None, None)
    ball_y = None if floor is None else floor + floor_heights.STANCE_TOE_HEIGHT
    locks = plan_locks(hip, ankle, ball, foot_c, LEG_LENGTHS, planted_y, threshold, release, max_offset,
                       ball_y=ball_y, start=start, end=end, guard=GUARD_FRAMES)
    w_in, w_out = fade_sides(times, duration, fade_s)
    w = np.where(locks.from_start, 1.0, w_in[:, None]) * np.where(locks.onto_end, 1.0, w_out[:, None])   # (K, 2)
    w = np.where(unfaded(locks.mode, locks.from_start, locks.onto_end, GUARD_FRAMES), 1.0, w)   # eased to the keys
    targets = ankle + (locks.ankle - ankle) * w[..., None]
    turn = locks.foot_turn(w)                                                           # (K, 2, 3, 3)
    move = (np.linalg.norm(targets - ankle, axis=-1) > 1e-7) | (np.abs(locks.pitch * w) > 1e-7) | \
        (np.abs(locks.yaw * w) > 1e-7)
    if not np.any(move):
        return local_rot
    return leg_ik(local_rot, wp, wr, targets, move, root_fwd, turn)


def _planted_keys(keys, floor, contact, threshold):
    """``plan_locks`` start states (ankle (2, 3), ball (2, 3), planted (2,)) of the start key and the target key,
    or None without keys or a floor. A foot is planted at a key when its lowest part is within
    :data:`KEY_PLANTED` of the floor and the network's contact next to that key is on."""
    if keys is None or floor is None or len(contact) == 0:
        return None, None
    out = []
    for (q, p), c in zip(keys, (contact[0], contact[-1]), strict=True):
        kp = quat.fk(np.asarray(q, np.float64)[None], np.asarray(p, np.float64)[None], SKELETON.offsets,
                     SKELETON.parents)[0][0]
        a, b = kp[[c_[2] for c_ in LEG_CHAINS]], kp[list(BALLS)]
        low = floor_heights.foot_clearance(a[:, 1], b[:, 1]) <= floor + KEY_PLANTED
        out.append((a, b, low & (c > threshold)))
    return out[0], out[1]


def leg_ik(local_rot, wp, wr, targets, move, root_fwd, foot_turn=None):
    """Both legs' hip and knee turned so each ankle reaches its target, the foot's world rotation kept
    (or turned by ``foot_turn`` (K, 2, 3, 3), world rotations applied to it; None: kept).

    local_rot (K, J, 4) with its FK world positions wp (K, J, 3) and rotations wr (K, J, 4); targets (K, 2, 3)
    ankle targets (L, R); move (K, 2) which legs to solve; root_fwd (K, 3) facing (the knee's bend hint).
    Returns a new local_rot (K, J, 4); legs not moved keep their rotations exactly."""
    chains = np.array(LEG_CHAINS)                      # (2, 3) hip, knee, ankle
    R = quat.to_matrix(wr)                              # (K, J, 3, 3)
    a, b, c = wp[:, chains[:, 0]], wp[:, chains[:, 1]], wp[:, chains[:, 2]]
    Ra, Rb, Rc = R[:, chains[:, 0]], R[:, chains[:, 1]], R[:, chains[:, 2]]
    hint = np.broadcast_to(root_fwd[:, None, :], a.shape)
    backward = knee_flexion(local_rot[:, chains[:, 1]]) < 0.0
    Ra2, Rb2 = two_bone_ik(a, b, c, targets, Ra, Rb, hint, backward=backward)
    Rp = R[:, [SKELETON.parents[h] for h in chains[:, 0]]]          # parents of the hip joints
    L_hip = np.swapaxes(Rp, -1, -2) @ Ra2
    L_knee = np.swapaxes(Ra2, -1, -2) @ Rb2
    if foot_turn is not None:
        Rc = foot_turn @ Rc
    L_foot = np.swapaxes(Rb2, -1, -2) @ Rc                          # the foot's world rotation (kept or turned)
    out = np.array(local_rot, copy=True)
    for col, L in zip(range(3), (L_hip, L_knee, L_foot), strict=False):
        q = quat.from_matrix(L)
        old = local_rot[:, chains[:, col]]
        q = quat.align(q, old)
        out[:, chains[:, col]] = np.where(move[..., None], q, old)
    return out
