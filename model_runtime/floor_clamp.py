"""Nothing generated goes through the floor (docs/features.md §Floor): a post-pass after the foot IK.

Every generated frame where a foot dips below the keys' floor (``floor.keys_floor``) is corrected in two
steps, each growing continuously from zero with the depth, so a foot that only touches the floor is left
alone and none is snapped:

1. **lift**: the ankle rises (two-bone leg IK, the foot's world rotation kept) until the foot's lowest part,
   ankle or ball (``floor.foot_clearance``), is on the floor; the knee of a lifted leg becomes a pure hinge
   first (from 1 cm deep on, blended in above), so a rig's IK leg can follow it;
2. **toes**: where the tips of the toes (``floor.TOE_LENGTH`` along ``floor.TOE_FORWARD_LOCAL`` from the
   ball) are still lower than the ball's planted height, the Toes joint bends them up until they are not,
   as real toes flex at the ball when the heel is up.

    keep_above_floor(local_rot (K, J, 4), hips_pos (K, 3), root_fwd (K, 3), floor) -> local_rot (K, J, 4)

Canonical frame: Y up, metres. The Hips are never moved.
"""
from __future__ import annotations

import numpy as np

from . import floor as floor_heights
from . import quat
from .ik import leg_ik
from .kinematics import axis_angle_matrix, unit
from .quat import cross
from .skeleton import LEG_CHAINS, SKELETON

TOES = tuple(SKELETON.children(chain[2])[0] for chain in LEG_CHAINS)
"""The Toes joint of each leg chain (L, R)."""
UP = np.array([0.0, 1.0, 0.0])
KNEES = tuple(chain[1] for chain in LEG_CHAINS)
HINGE_DEPTH = 0.01
"""Depth (m) below the floor from which a lifted leg's knee is a pure hinge (blended in from 0 m)."""


def keep_above_floor(local_rot, hips_pos, root_fwd, floor: float):
    """local_rot (K, J, 4), hips_pos (K, 3), root_fwd (K, 3) facing -> local_rot (K, J, 4) with every foot's
    ankle, ball and toe tips at or above ``floor`` (canonical height, m). Frames already above are unchanged."""
    K = len(local_rot)
    if K == 0:
        return local_rot
    out = local_rot
    wp, wr = quat.fk(out, hips_pos, SKELETON.offsets, SKELETON.parents)
    ankles = [chain[2] for chain in LEG_CHAINS]
    ankle = wp[:, ankles]                                                    # (K, 2, 3)
    depth = floor - floor_heights.foot_clearance(ankle[..., 1], wp[:, TOES, 1])   # (K, 2): > 0 below
    lift = depth > 1e-7
    if np.any(lift):
        out = _hinged_knees(out, np.clip(depth / HINGE_DEPTH, 0.0, 1.0))
        wp, wr = quat.fk(out, hips_pos, SKELETON.offsets, SKELETON.parents)
        targets = wp[:, ankles].copy()
        targets[..., 1] += np.maximum(depth, 0.0)
        out = leg_ik(out, wp, wr, targets, lift, root_fwd)
        wp, wr = quat.fk(out, hips_pos, SKELETON.offsets, SKELETON.parents)
    return _flex_toes(out, wp, wr, floor)


def _hinged_knees(local_rot, weight):
    """Knees (LowerLeg joints) turned toward the pure hinge about their local Y axis by ``weight`` (K, 2).

    The training skeleton's knees bend about local Y only (over the training takes the axis varies by less
    than 0.01), and a rig's IK knee is a hinge too; the network's knees carry a little twist besides.  The
    leg IK keeps the knee's plane, so on a hinged knee its result stays one a rig's leg can follow."""
    q = local_rot[:, KNEES]                                               # (K, 2, 4) w, x, y, z
    hinge = q * np.array([1.0, 0.0, 1.0, 0.0])
    hinge /= np.maximum(np.linalg.norm(hinge, axis=-1, keepdims=True), 1e-12)
    blended = q + (hinge - q) * weight[..., None]
    out = np.array(local_rot, copy=True)
    out[:, KNEES] = blended / np.linalg.norm(blended, axis=-1, keepdims=True)
    return out


def _flex_toes(local_rot, wp, wr, floor):
    R = quat.to_matrix(wr)
    R_toes = R[:, TOES]                                                      # (K, 2, 3, 3)
    tip = floor_heights.toe_tip_directions(R_toes)                         # (K, 2, 3)
    ball_y = wp[:, TOES, 1]
    lowest = np.clip((floor + floor_heights.STANCE_TOE_HEIGHT - ball_y) / floor_heights.TOE_LENGTH, -1.0, 1.0)
    angle = np.arcsin(lowest) - np.arcsin(np.clip(tip[..., 1], -1.0, 1.0))  # raise the tips by this much
    bend = angle > 1e-7
    if not np.any(bend):
        return local_rot
    axis = cross(tip, np.broadcast_to(UP, tip.shape))
    axis = unit(np.where(np.linalg.norm(axis, axis=-1, keepdims=True) > 1e-9, axis, [1.0, 0.0, 0.0]))
    turned = axis_angle_matrix(axis, np.maximum(angle, 0.0)) @ R_toes       # world rotations of the toes
    R_feet = R[:, [SKELETON.parents[t] for t in TOES]]
    q = quat.from_matrix(np.swapaxes(R_feet, -1, -2) @ turned)
    old = local_rot[:, TOES]
    q = quat.align(q, old)
    out = np.array(local_rot, copy=True)
    out[:, TOES] = np.where(bend[..., None], q, old)
    return out
