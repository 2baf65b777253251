"""Which gaps a fill takes, from key frames alone (numpy, no bpy).

A gap is the interval between two consecutive keys the user set (generated keys do
not count) at least MIN_GAP_FRAMES apart. Closer keys (dense motion capture, a
tweak one frame after a key) are simply not gaps; only a request that takes no gap
at all is refused, saying why.
"""
from __future__ import annotations

import numpy as np

from .runtime_bridge import InputError

FRAME_EPS = 1e-3
"""Key frames closer than this are the same frame."""
MIN_GAP_FRAMES = 2.0
"""A gap needs at least one frame strictly inside it."""
LISTED = 4
"""Gaps named in a refusal at most."""


def all_gaps(user_keys: np.ndarray) -> list[tuple[float, float]]:
    """Every gap [(start, end), ...] between consecutive user keys (K,) sorted."""
    return [(float(a), float(b)) for a, b in zip(user_keys[:-1], user_keys[1:], strict=False)
            if b - a >= MIN_GAP_FRAMES - FRAME_EPS]


def _named(gaps) -> str:
    if not gaps:
        return "the action has none"
    shown = ", ".join(f"{a:g}-{b:g}" for a, b in gaps[:LISTED])
    return f"the action's gaps: {shown}" + (f" and {len(gaps) - LISTED} more" if len(gaps) > LISTED else "")


def in_range(gaps, lo: float, hi: float) -> list[tuple[float, float]]:
    """The gaps lying within frames lo..hi (ends included)."""
    chosen = [(a, b) for a, b in gaps if a >= lo - FRAME_EPS and b <= hi + FRAME_EPS]
    if chosen:
        return chosen
    if not np.isfinite(lo) and not np.isfinite(hi):
        raise InputError("There is no gap to fill: your keys on the bones the model drives are all less than "
                         f"{MIN_GAP_FRAMES:g} frames apart. Delete the keys where the motion should be generated, "
                         "keeping a key at each end.")
    crossing = [(a, b) for a, b in gaps if a < hi and b > lo]
    why = (f"the gap(s) {', '.join(f'{a:g}-{b:g}' for a, b in crossing[:LISTED])} reach past it: widen the range"
           if crossing else f"no two of your keys in it are {MIN_GAP_FRAMES:g} or more frames apart ({_named(gaps)})")
    raise InputError(f"Frames {lo:g}-{hi:g} contain no whole gap to fill: {why}.")


def in_selection(gaps, selected: np.ndarray) -> list[tuple[float, float]]:
    """The gaps within the span of the selected key frames (S,), or holding a selected (generated) key."""
    lo, hi = float(selected[0]), float(selected[-1])
    chosen = [(a, b) for a, b in gaps
              if (a >= lo - FRAME_EPS and b <= hi + FRAME_EPS)
              or np.any((selected > a + FRAME_EPS) & (selected < b - FRAME_EPS))]
    if chosen:
        return chosen
    if len(selected) == 1:
        raise InputError(
            f"Only the keys at frame {lo:g} are selected: select the keys at both ends of the gap "
            "(or deselect all keys to fill the gap around the current frame).")
    raise InputError(
        f"The selected keys (frames {lo:g}-{hi:g}) hold no gap: your keys there are less than {MIN_GAP_FRAMES:g} "
        f"frames apart, so there is no frame to fill between them. Select the keys at both ends of a gap "
        f"({_named(gaps)}).")


def around(gaps, user_keys: np.ndarray, frame: float) -> list[tuple[float, float]]:
    """The gap around the current frame (a frame on a key belongs to the gap after it)."""
    before = user_keys[user_keys <= frame + FRAME_EPS]
    after = user_keys[user_keys > frame + FRAME_EPS]
    if len(before) == 0 or len(after) == 0:
        raise InputError(
            f"Frame {frame:g} is not between two keyframes (keys span {user_keys[0]:g}-{user_keys[-1]:g}): "
            "move the playhead into a gap or select the keys at both ends.")
    a, b = float(before[-1]), float(after[0])
    if (a, b) not in gaps:
        raise InputError(
            f"Frame {frame:g} lies between your keys at frames {a:g} and {b:g}, less than {MIN_GAP_FRAMES:g} frames "
            f"apart, so there is no frame to fill: move the playhead into a gap ({_named(gaps)}).")
    return [(a, b)]


def choose_gaps(user_keys: np.ndarray, selected: np.ndarray, current_frame: float,
                frame_range: tuple[float, float] | None = None) -> list[tuple[float, float]]:
    """The gaps [(start, end), ...] to fill.

    user_keys (K,): sorted distinct frames of the user's keys; selected (S,): sorted distinct frames of the
    selected keys (any type). frame_range given: every gap within it (batch baking). Otherwise the gaps the
    selection spans; with no key selected, the gap around the current frame. Raises InputError when no gap is taken.
    """
    if len(user_keys) < 2:
        raise InputError(f"The action has {len(user_keys)} keyframe(s) on the bones the model drives (not counting "
                         "generated keys): key at least two poses of the body first.")
    gaps = all_gaps(user_keys)
    if frame_range is not None:
        return in_range(gaps, *frame_range)
    if len(selected):
        return in_selection(gaps, selected)
    return around(gaps, user_keys, current_frame)
