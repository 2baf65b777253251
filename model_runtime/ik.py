"""Foot IK from the predicted contacts (docs/features.md §Foot IK): analytic two-bone leg IK + foot locking.

Post-pass over a generated 30 Hz motion. A foot whose smoothed contact is above the
threshold is locked where it planted (its ankle's world position; with a floor, at the
height that puts the foot's lowest part on it); when the contact ends, the lock's
offset decays smoothly. The IK is faded out near both keys (zero on
the two frames next to each key) so the landing conditions still hold.
"""
from __future__ import annotations

import numpy as np

from . import floor as floor_heights
from . import quat
from .kinematics import unit
from .quat import cross
from .skeleton import LEG_CHAINS, SKELETON

FOOT_CONTACTS = tuple(SKELETON.contact_joints.index(c[2]) for c in LEG_CHAINS)
"""Index into the 5 contacts of each leg chain's ankle (Foot_L, Foot_R)."""


def axis_angle_matrix(axis, angle):
    """Rodrigues rotation matrices (..., 3, 3) for unit axes (..., 3) and angles (...)."""
    x, y, z = axis[..., 0], axis[..., 1], axis[..., 2]
    c, s = np.cos(angle), np.sin(angle)
    C = 1.0 - c
    return np.stack([
        np.stack([c + x * x * C, x * y * C - z * s, x * z * C + y * s], -1),
        np.stack([y * x * C + z * s, c + y * y * C, y * z * C - x * s], -1),
        np.stack([z * x * C - y * s, z * y * C + x * s, c + z * z * C], -1),
    ], -2)


def _acos(x):
    return np.arccos(np.clip(x, -1.0, 1.0))


def soft_reach(d, reach, current, knee=0.9, limit=0.985):
    """Hip-to-target distances d (...) softly limited below ``limit * reach`` (reach = leg length): unchanged
    up to max(knee * reach, current) (current = the pose's own hip-to-ankle distance, so a target at the
    ankle never moves it), then a C1 tanh saturation, so targets at the edge never snap the knee straight."""
    k = np.maximum(knee * reach, current)
    span = np.maximum(limit * reach - k, 1e-6)
    return np.where(d <= k, d, k + span * np.tanh((d - k) / span))


def two_bone_ik(a, b, c, target, Ra, Rb, bend_hint, eps=1e-4):
    """Analytic two-bone IK keeping the knee plane.

    a, b, c: hip, knee, ankle world positions (..., 3); target (..., 3); Ra, Rb: world rotations of the
    hip and knee joints (..., 3, 3); bend_hint (..., 3): direction the knee bends toward when the leg is
    straight (the character's forward). Returns new (Ra, Rb); the ankle lands on the target when it is within
    90 % of the leg's length, beyond that the reach saturates smoothly (:func:`soft_reach`).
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
    r0 = axis_angle_matrix(axis0, ac_ab_1 - ac_ab_0)
    r1 = axis_angle_matrix(axis0, ba_bc_1 - ba_bc_0)
    r2 = axis_angle_matrix(axis1, ac_at_0)
    r20 = r2 @ r0
    return r20 @ Ra, r20 @ r1 @ Rb


def lock_targets(ankle, contact, threshold=0.5, release=0.5, max_offset=0.2, planted_y=None):
    """Ankle targets from contacts: locked while contact > threshold, offset decaying by ``release``/frame after.

    A lock further than ``max_offset`` metres from the foot (the model moves the foot: its contact was wrong)
    is released too. ankle (K, F, 3) ankle world positions, contact (K, F) smoothed contacts -> targets (K, F, 3).
    planted_y (K, F): height a locked ankle is held at (its foot on the floor); None: where it planted.
    """
    out = np.empty_like(np.asarray(ankle, dtype=np.float64))
    locked = np.zeros(ankle.shape[1], bool)
    blocked = np.zeros(ankle.shape[1], bool)
    lock = np.zeros(ankle.shape[1:])
    offset = np.zeros(ankle.shape[1:])
    for t in range(len(ankle)):
        contact_on = contact[t] > threshold
        too_far = locked & (np.linalg.norm(lock - ankle[t], axis=-1) > max_offset)
        blocked = (blocked | too_far) & contact_on        # released until this contact ends
        on = contact_on & ~blocked
        start = on & ~locked
        lock[start] = ankle[t][start] + offset[start]      # plant where the foot is shown now
        if planted_y is not None:
            lock[on, 1] = planted_y[t][on]
        offset = np.where(on[:, None], lock - ankle[t], offset * (1.0 - release))
        out[t] = ankle[t] + offset
        locked = on
    return out


def reachable_targets(hip, ankle, targets, lengths, knee=0.9):
    """Targets (..., 3) a leg reaches exactly (within max(knee * length, its current hip-ankle distance)):
    an unreachable target keeps its height and slides horizontally toward the ankle until reachable, so a
    lock left behind by the moving hips lets the foot slide on the floor instead of lifting it off.
    hip, ankle, targets (..., 3); lengths (...) thigh + shin."""
    k = np.maximum(knee * lengths, np.linalg.norm(ankle - hip, axis=-1))
    dy = targets[..., 1] - hip[..., 1]
    r2 = np.maximum(k ** 2 - dy ** 2, 0.0)
    u = (ankle - hip)[..., [0, 2]]
    v = (targets - ankle)[..., [0, 2]]
    a = np.sum(v * v, -1)
    b = 2.0 * np.sum(u * v, -1)
    c = np.sum(u * u, -1) - r2
    root = (-b + np.sqrt(np.maximum(b * b - 4.0 * a * c, 0.0))) / np.maximum(2.0 * a, 1e-12)
    alpha = np.where(c <= 0.0, np.clip(root, 0.0, 1.0), 0.0)
    out = np.array(targets, dtype=np.float64, copy=True)
    inside = np.linalg.norm(targets - hip, axis=-1) <= k
    slid = ankle[..., [0, 2]] + alpha[..., None] * v
    out[..., 0] = np.where(inside, targets[..., 0], slid[..., 0])
    out[..., 2] = np.where(inside, targets[..., 2], slid[..., 1])
    return out


def fade_weights(times, duration, fade_s, guard_frames=2, dt=1.0 / 30.0):
    """(K,) IK weight: 0 on the ``guard_frames`` next to each key, smooth-step ramps of ``fade_s`` inside."""
    t = np.asarray(times, np.float64)
    t_in = (guard_frames + 0.5) * dt
    t_out = duration - (guard_frames + 0.5) * dt
    L = max(fade_s, dt)
    a = np.clip((t - t_in) / L, 0.0, 1.0)
    b = np.clip((t_out - t) / L, 0.0, 1.0)
    s = lambda x: x * x * (3.0 - 2.0 * x)  # noqa: E731
    w = s(a) * s(b)
    w[(t < t_in) | (t > t_out)] = 0.0
    return w


def apply_foot_ik(local_rot, hips_pos, contacts, times, duration, root_fwd, fade_s=0.2, threshold=0.5,
                  release=0.5, max_offset=0.2, floor=None):
    """Foot-locking leg IK over a motion: local_rot (K, J, 4), hips (K, 3), contacts (K, 5), times (K,),
    root_fwd (K, 3) facing (the knee's bend hint). Returns a new local_rot (K, J, 4); Hips untouched.
    floor: canonical floor height (``floor.keys_floor``) the locked feet stand on; None: no floor."""
    K = len(local_rot)
    if K == 0:
        return local_rot
    wp, wr = quat.fk(local_rot, hips_pos, SKELETON.offsets, SKELETON.parents)
    chains = np.array(LEG_CHAINS)                      # (2, 3) hip, knee, ankle
    ankle = wp[:, chains[:, 2]]                        # (K, 2, 3)
    foot_c = contacts[:, list(FOOT_CONTACTS)]
    planted_y = None
    if floor is not None:
        toes = wp[:, [SKELETON.children(c[2])[0] for c in LEG_CHAINS], 1]
        planted_y = floor_heights.planted_ankle_heights(ankle[..., 1], toes, floor)
    targets = lock_targets(ankle, foot_c, threshold, release, max_offset, planted_y)
    if floor is not None:
        lengths = np.array([np.linalg.norm(SKELETON.offsets[c[1]]) + np.linalg.norm(SKELETON.offsets[c[2]])
                            for c in LEG_CHAINS])
        targets = reachable_targets(wp[:, chains[:, 0]], ankle, targets, np.broadcast_to(lengths, ankle.shape[:2]))
    w = fade_weights(times, duration, fade_s)
    targets = ankle + (targets - ankle) * w[:, None, None]
    move = np.linalg.norm(targets - ankle, axis=-1) > 1e-7          # (K, 2)
    if not np.any(move):
        return local_rot
    return leg_ik(local_rot, wp, wr, targets, move, root_fwd)


def leg_ik(local_rot, wp, wr, targets, move, root_fwd):
    """Both legs' hip and knee turned so each ankle reaches its target, the foot's world rotation kept.

    local_rot (K, J, 4) with its FK world positions wp (K, J, 3) and rotations wr (K, J, 4); targets (K, 2, 3)
    ankle targets (L, R); move (K, 2) which legs to solve; root_fwd (K, 3) facing (the knee's bend hint).
    Returns a new local_rot (K, J, 4); legs not moved keep their rotations exactly."""
    chains = np.array(LEG_CHAINS)                      # (2, 3) hip, knee, ankle
    R = quat.to_matrix(wr)                              # (K, J, 3, 3)
    a, b, c = wp[:, chains[:, 0]], wp[:, chains[:, 1]], wp[:, chains[:, 2]]
    Ra, Rb, Rc = R[:, chains[:, 0]], R[:, chains[:, 1]], R[:, chains[:, 2]]
    hint = np.broadcast_to(root_fwd[:, None, :], a.shape)
    Ra2, Rb2 = two_bone_ik(a, b, c, targets, Ra, Rb, hint)
    Rp = R[:, [SKELETON.parents[h] for h in chains[:, 0]]]          # parents of the hip joints
    L_hip = np.swapaxes(Rp, -1, -2) @ Ra2
    L_knee = np.swapaxes(Ra2, -1, -2) @ Rb2
    L_foot = np.swapaxes(Rb2, -1, -2) @ Rc                          # keep the foot's world rotation
    out = np.array(local_rot, copy=True)
    for col, L in zip(range(3), (L_hip, L_knee, L_foot), strict=False):
        q = quat.from_matrix(L)
        old = local_rot[:, chains[:, col]]
        q = np.where(np.sum(q * old, -1, keepdims=True) < 0, -q, q)
        out[:, chains[:, col]] = np.where(move[..., None], q, old)
    return out
