"""Where a rig's floor is in the canonical frame: scale and height offset that put its rest feet on the
canonical floor the model was trained on.

    StandingFit(scale, offset)              canonical = from_blender(world) * scale + (0, offset, 0)
    standing_fit(rig_hips_y, rig_ankle_y, rig_leg_length, canon_hips_to_ankle_y) -> StandingFit | None
    foot_clearance(ankle_y, toe_y) -> (..., 2)   how far each foot's lowest part is above the canonical floor
    keys_floor(key_world_positions) -> float | None   the floor the keys stand on (canonical height)
    planted_ankle_heights(ankle_y, toe_y, floor) -> (..., 2)  ankle heights that put each foot on that floor
    toe_tip_directions(toes_rot) -> (..., 2, 3); toe_tip_heights(ball_y, toes_rot) -> (..., 2)   the toe tips

The rig's rest pose stands with its feet flat on its floor.  Its rest ankles (the Foot joints) map to
:data:`STANCE_ANKLE_HEIGHT`, where the training skeleton's ankles are while its feet are planted, and its
rest Hips to the canonical reference pose's Hips standing on them.  So the keys of a rig standing like its
rest pose reach the model with the feet on its floor, whatever the rig's proportions, ankle height or Hips
bone placement (a Hips bone well above the hip joints, common in game rigs, used to put the canonical feet
below the floor: the model lifted them, and the rig hovered in the gap).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from .skeleton import FOOT_JOINTS, TOE_JOINTS

STANCE_ANKLE_HEIGHT = 0.117
"""Height (m) of the training skeleton's ankles (Foot joints) above its floor while a foot is planted (median
over contact frames of the training takes; checked by tests/runtime/test_retarget_floor.py)."""

STANCE_TOE_HEIGHT = 0.042
"""Height (m) of the training skeleton's Toes joints above its floor while a foot is planted (median, as above)."""

TOE_FORWARD_LOCAL = ((0.9204, 0.0120, 0.3908), (-0.9398, -0.0435, -0.3390))
"""Unit direction (L, R), in each Toes joint's local frame, that points forward along the floor while the foot
is planted (median over contact frames of the training takes, per side; checked by
tests/runtime/test_retarget_floor.py): where a rig's toes point from the ball of the foot."""

TOE_LENGTH = 0.06
"""Nominal length (m) from the Toes joint (the ball of the foot) to the tips of the toes; the canonical
skeleton ends at the ball, so the tips are placed this far along :data:`TOE_FORWARD_LOCAL`."""

KEY_STANDS = 0.05
"""A key whose lower foot is within this (m) of the canonical floor stands on a floor; keys that both lift
their feet higher (a jump) give no floor, and the planted feet are then left where the model puts them."""

MIN_STANDING_FRACTION = 0.5
"""Rest hips less than this fraction of the rig's leg length above its rest ankles: the rest pose does not
stand (no fit; the caller falls back to a leg-length scale on the world floor)."""


@dataclasses.dataclass(frozen=True)
class StandingFit:
    scale: float    # canonical metres per rig world unit
    offset: float   # canonical height of the rig's world z = 0


def standing_fit(rig_hips_y: float, rig_ankle_y: float, rig_leg_length: float,
                 canon_hips_to_ankle_y: float) -> StandingFit | None:
    """Rest heights (internal frame, world units) of the Hips head and the mean ankle, the rig's mean leg length
    (Hips head to ankle along the chain), and the canonical reference pose's Hips-above-ankles height (m)
    -> the fit, or None when the rest pose does not stand."""
    rise = rig_hips_y - rig_ankle_y
    if canon_hips_to_ankle_y <= 0 or rise < MIN_STANDING_FRACTION * rig_leg_length:
        return None
    scale = canon_hips_to_ankle_y / rise
    return StandingFit(scale, STANCE_ANKLE_HEIGHT - rig_ankle_y * scale)


def foot_clearance(ankle_y, toe_y):
    """Ankle and Toes joint heights (..., 2) (L, R) -> (..., 2) height of each foot's lowest part above the
    canonical floor: 0 when the foot stands flat, the heel or the toes touching."""
    return np.minimum(np.asarray(ankle_y) - STANCE_ANKLE_HEIGHT, np.asarray(toe_y) - STANCE_TOE_HEIGHT)


def keys_floor(key_positions) -> float | None:
    """World joint positions (K, J, 3) of the keys -> the canonical floor height they stand on (the lowest
    clearance of a standing key's lower foot), or None when no key stands."""
    p = np.asarray(key_positions, np.float64)
    clear = foot_clearance(p[:, FOOT_JOINTS, 1], p[:, TOE_JOINTS, 1]).min(axis=1)   # (K,)
    standing = clear[np.abs(clear) < KEY_STANDS]
    return float(standing.min()) if len(standing) else None


def planted_ankle_heights(ankle_y, toe_y, floor: float):
    """(..., 2) ankle heights that move each foot vertically until its lowest part is on ``floor``."""
    return np.asarray(ankle_y) - (foot_clearance(ankle_y, toe_y) - floor)


def toe_tip_directions(toes_rot):
    """World rotation matrices (..., 2, 3, 3) of the Toes joints (L, R) -> unit directions (..., 2, 3) from the
    ball to the tips of the toes (:data:`TOE_FORWARD_LOCAL` in each joint's frame)."""
    d = np.einsum("...sij,sj->...si", toes_rot, np.asarray(TOE_FORWARD_LOCAL))
    return d / np.linalg.norm(d, axis=-1, keepdims=True)


def toe_tip_heights(ball_y, toes_rot):
    """Heights (..., 2) of the tips of the toes, :data:`TOE_LENGTH` from the balls at heights ball_y (..., 2)
    along :func:`toe_tip_directions` of the Toes joints' world rotation matrices (..., 2, 3, 3)."""
    return np.asarray(ball_y) + TOE_LENGTH * toe_tip_directions(toes_rot)[..., 1]
