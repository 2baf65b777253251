"""Which gaps to fill: the active action's channelbag, its key frames, the selected ones.

Key selection is Blender's per-key ``select_control_point`` flag, shared by the
Dope Sheet and the Graph Editor. Only keys on the bones the model drives count:
keys on other bones (fingers, twist bones, props) never split or bound a gap.
"""
from __future__ import annotations

import numpy as np

from .armature_io import bone_data_path
from .runtime_bridge import InputError

FRAME_EPS = 1e-3
"""Key frames closer than this are the same frame."""
MIN_GAP_FRAMES = 2.0
"""A gap needs at least one frame strictly inside it."""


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


def key_frames(fcurves, selected_only: bool = False) -> np.ndarray:
    """Sorted distinct key frames (K,) of the curves; only selected keys if asked."""
    found = []
    for fc in fcurves:
        n = len(fc.keyframe_points)
        if n == 0:
            continue
        co = np.empty(2 * n, np.float32)
        fc.keyframe_points.foreach_get("co", co)
        x = co[0::2].astype(np.float64)
        if selected_only:
            sel = np.empty(n, bool)
            fc.keyframe_points.foreach_get("select_control_point", sel)
            x = x[sel]
        found.append(x)
    if not found:
        return np.empty(0)
    return unique_frames(np.concatenate(found))


def unique_frames(frames: np.ndarray) -> np.ndarray:
    frames = np.sort(np.asarray(frames, dtype=np.float64))
    if len(frames) == 0:
        return frames
    keep = np.concatenate([[True], np.diff(frames) > FRAME_EPS])
    return frames[keep]


def _pairs(frames) -> list[tuple[float, float]]:
    return [(float(a), float(b)) for a, b in zip(frames[:-1], frames[1:])]


def find_gaps(fcurves, current_frame: float, frame_range: tuple[float, float] | None = None):
    """The gaps [(start, end), ...] to fill, in scene frames.

    frame_range given: every pair of consecutive keys within it (batch baking).
    Otherwise: consecutive selected keys; with no key selected, the keys just
    before (or at) and after the current frame. Raises InputError when there is nothing to fill.
    """
    keys = key_frames(fcurves)
    if len(keys) < 2:
        raise InputError(f"The action has {len(keys)} keyframe(s) on the bones the model drives: key at least "
                         "two poses of the body first.")
    if frame_range is not None:
        lo, hi = frame_range
        inside = keys[(keys >= lo - FRAME_EPS) & (keys <= hi + FRAME_EPS)]
        if len(inside) < 2:
            raise InputError(f"Frames {lo:g}-{hi:g} hold {len(inside)} keyframe(s): the range must contain at least two keys.")
        gaps = _pairs(inside)
    else:
        selected = key_frames(fcurves, selected_only=True)
        if len(selected) >= 2:
            gaps = _pairs(selected)
        elif len(selected) == 1:
            raise InputError(
                f"Only the keys at frame {selected[0]:g} are selected: select the keys at both ends of the gap "
                "(or deselect all keys to fill the gap around the current frame)."
            )
        else:
            before = keys[keys <= current_frame + FRAME_EPS]
            after = keys[keys > current_frame + FRAME_EPS]
            if len(before) == 0 or len(after) == 0:
                raise InputError(
                    f"Frame {current_frame:g} is not between two keyframes (keys span {keys[0]:g}-{keys[-1]:g}): "
                    "move the playhead into a gap or select the keys at both ends."
                )
            gaps = [(float(before[-1]), float(after[0]))]
    short = [(a, b) for a, b in gaps if b - a < MIN_GAP_FRAMES - FRAME_EPS]
    if short:
        a, b = short[0]
        raise InputError(
            f"The keys at frames {a:g} and {b:g} are less than {MIN_GAP_FRAMES:g} frames apart, so there is no frame "
            "to fill between them: select keys further apart."
        )
    return gaps
