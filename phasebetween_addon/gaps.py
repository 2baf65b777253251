"""Which gaps to fill: the active action's channelbag, its key frames, the selected ones.

Key selection is Blender's per-key ``select_control_point`` flag, shared by the
Dope Sheet and the Graph Editor. Only keys on the bones the model drives count:
keys on other bones (fingers, twist bones, props) never split or bound a gap.
Keys of type GENERATED (the ones PhaseBetween writes) never bound a gap either:
they lie inside one and are replaced when it is filled again.
"""
from __future__ import annotations

import bpy
import numpy as np

from . import gap_rules
from .armature_io import bone_data_path

FRAME_EPS = gap_rules.FRAME_EPS
MIN_GAP_FRAMES = gap_rules.MIN_GAP_FRAMES
GENERATED = bpy.types.Keyframe.bl_rna.properties["type"].enum_items["GENERATED"].value
"""Keyframe type of the keys PhaseBetween writes; every other type is a key the user set."""


def channelbag_of(obj):
    """The channelbag of the object's assigned action slot, or None (slotted actions, Blender 4.4+)."""
    ad = obj.animation_data
    if ad is None or ad.action is None or ad.action_slot is None:
        return None
    for layer in ad.action.layers:
        for strip in layer.strips:
            cb = strip.channelbag(ad.action_slot)
            if cb is not None:
                return cb
    return None


def bone_fcurves(channelbag, bones=None) -> list:
    """F-curves of pose bones; only of the named ``bones`` (a collection of bone names) if given."""
    if bones is None:
        return [fc for fc in channelbag.fcurves if fc.data_path.startswith("pose.bones[")]
    prefixes = tuple(bone_data_path(name, "") for name in bones)
    return [fc for fc in channelbag.fcurves if fc.data_path.startswith(prefixes)]


def key_frames(fcurves, selected_only: bool = False, user_only: bool = False) -> np.ndarray:
    """Sorted distinct key frames (K,) of the curves; only selected keys, only the user's keys if asked."""
    found = []
    for fc in fcurves:
        n = len(fc.keyframe_points)
        if n == 0:
            continue
        co = np.empty(2 * n, np.float32)
        fc.keyframe_points.foreach_get("co", co)
        keep = np.ones(n, bool)
        if selected_only:
            fc.keyframe_points.foreach_get("select_control_point", keep)
        if user_only:
            kinds = np.empty(n, np.int32)
            fc.keyframe_points.foreach_get("type", kinds)
            keep &= kinds != GENERATED
        found.append(co[0::2].astype(np.float64)[keep])
    if not found:
        return np.empty(0)
    return unique_frames(np.concatenate(found))


def unique_frames(frames: np.ndarray) -> np.ndarray:
    frames = np.sort(np.asarray(frames, dtype=np.float64))
    if len(frames) == 0:
        return frames
    keep = np.concatenate([[True], np.diff(frames) > FRAME_EPS])
    return frames[keep]


def find_gaps(fcurves, current_frame: float, frame_range: tuple[float, float] | None = None):
    """The gaps [(start, end), ...] to fill, in scene frames (see gap_rules.choose_gaps).

    Raises InputError when there is nothing to fill.
    """
    return gap_rules.choose_gaps(key_frames(fcurves, user_only=True), key_frames(fcurves, selected_only=True),
                                 current_frame, frame_range)
