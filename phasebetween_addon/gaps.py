"""Which gaps to fill: the active action's channelbag, its key frames, the selected ones.

Key selection is Blender's per-key ``select_control_point`` flag, shared by the
Dope Sheet and the Graph Editor. Only keys on the bones the model drives count:
keys on other bones (fingers, twist bones, props) never split or bound a gap.
Keys of type GENERATED (the ones PhaseBetween writes) never bound a gap either:
they lie inside one and are replaced when it is filled again.
"""
from __future__ import annotations

import dataclasses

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


def curves_of_bones(fcurves, bones=None) -> list:
    """The curves (an iterable of FCurves) of pose bones; only of the named ``bones`` if given."""
    prefixes = "pose.bones[" if bones is None else tuple(bone_data_path(name, "") for name in bones)
    return [fc for fc in fcurves if fc.data_path.startswith(prefixes)]


@dataclasses.dataclass(frozen=True)
class Keys:
    """Every key of some F-curves, read once: its frame, whether it is selected, whether the user set it."""

    frames: np.ndarray     # (K,) float64
    selected: np.ndarray   # (K,) bool
    user: np.ndarray       # (K,) bool: not GENERATED

    def frames_of(self, selected_only: bool = False, user_only: bool = False) -> np.ndarray:
        """Sorted distinct key frames; only selected keys, only the user's keys if asked."""
        keep = np.ones(len(self.frames), bool)
        if selected_only:
            keep &= self.selected
        if user_only:
            keep &= self.user
        return unique_frames(self.frames[keep])


def read_keys(fcurves) -> Keys:
    """The keys of the curves: frame, selection and type of each, one ``foreach_get`` per attribute and curve."""
    frames, selected, user = [np.empty(0)], [np.empty(0, bool)], [np.empty(0, bool)]
    for fc in fcurves:
        n = len(fc.keyframe_points)
        if n == 0:
            continue
        co, sel, kinds = np.empty(2 * n, np.float32), np.empty(n, bool), np.empty(n, np.int32)
        fc.keyframe_points.foreach_get("co", co)
        fc.keyframe_points.foreach_get("select_control_point", sel)
        fc.keyframe_points.foreach_get("type", kinds)
        frames.append(co[0::2].astype(np.float64))
        selected.append(sel)
        user.append(kinds != GENERATED)
    return Keys(np.concatenate(frames), np.concatenate(selected), np.concatenate(user))


def unique_frames(frames: np.ndarray) -> np.ndarray:
    frames = np.sort(np.asarray(frames, dtype=np.float64))
    if len(frames) == 0:
        return frames
    keep = np.concatenate([[True], np.diff(frames) > FRAME_EPS])
    return frames[keep]


def find_gaps(keys: Keys, current_frame: float, frame_range: tuple[float, float] | None = None):
    """The gaps [(start, end), ...] to fill, in scene frames (see gap_rules.choose_gaps), from ``read_keys``.

    Raises InputError when there is nothing to fill.
    """
    return gap_rules.choose_gaps(keys.frames_of(user_only=True), keys.frames_of(selected_only=True),
                                 current_frame, frame_range)
