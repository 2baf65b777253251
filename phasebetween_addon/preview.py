"""Preview an in-between on a copy of the action, then accept (commit) or reject (restore) it.

    start(obj) -> Action          copy the action ("<action> [PhaseBetween preview]"), assign the copy and its slot,
                                  keep the original with a fake user, remember it in ``Object.phasebetween_preview``
    pending(obj) -> bool          a preview waits for accept / reject
    accept(obj) -> int            the preview's keys into the original action (curves written), original re-assigned
    reject(obj)                   the original re-assigned untouched, the preview action removed

The original action is never written until accept, so a file saved during a preview keeps it (fake user), and
accept / reject still work after reopening. No bpy.ops calls; the operators push the undo step.
"""
from __future__ import annotations

import bpy
import numpy as np

from . import fcurve_io, gaps, safety_checks
from .runtime_bridge import InputError

SUFFIX = " [PhaseBetween preview]"
PENDING_HINT = " (preview: Accept or Reject it in the PhaseBetween panel)"


class PHASEBETWEEN_PG_preview(bpy.types.PropertyGroup):
    """``Object.phasebetween_preview``: the action a pending preview replaced, saved with the file."""

    source: bpy.props.PointerProperty(name="Original Action", type=bpy.types.Action)
    action: bpy.props.PointerProperty(name="Preview Action", type=bpy.types.Action)
    slot_identifier: bpy.props.StringProperty(name="Original Slot")
    had_fake_user: bpy.props.BoolProperty(name="Original Had Fake User")


def _state(obj):
    return getattr(obj, "phasebetween_preview", None) if obj is not None else None


def pending(obj) -> bool:
    state = _state(obj)
    return state is not None and state.action is not None


def refuse_pending(obj) -> None:
    """InputError when a preview waits: a new fill would mix into it."""
    if pending(obj):
        raise InputError(f"A PhaseBetween preview is pending on '{obj.name}' (action '{_state(obj).action.name}'): "
                         "Accept or Reject it in the PhaseBetween panel first. Nothing was changed.")


def start(obj):
    """Assign a copy of the object's action for the fill to write into; None where there is nothing to copy.

    Where this returns None the fill itself refuses with its own message (no armature, no action, no slot).
    """
    if obj is None or obj.type != "ARMATURE" or gaps.channelbag_of(obj) is None:
        return None
    refuse_pending(obj)
    safety_checks.refuse_uneditable(obj)
    ad = obj.animation_data
    if ad.use_tweak_mode:
        raise InputError(f"'{obj.name}' is tweaking an NLA strip, whose action cannot be swapped for a preview: "
                         "exit tweak mode (NLA editor, Tab) or in-between without preview. Nothing was changed.")
    source, slot = ad.action, ad.action_slot
    copy = source.copy()
    copy.name = source.name + SUFFIX
    state = obj.phasebetween_preview
    state.source, state.action = source, copy
    state.slot_identifier, state.had_fake_user = slot.identifier, source.use_fake_user
    source.use_fake_user = True
    _assign(ad, copy, slot.identifier)
    return copy


def _assign(ad, action, slot_identifier: str) -> None:
    ad.action = action
    slot = action.slots.get(slot_identifier)
    if slot is not None and ad.action_slot != slot:
        ad.action_slot = slot


def _channelbag(action, slot_identifier: str):
    slot = action.slots.get(slot_identifier)
    if slot is None:
        return None
    for layer in action.layers:
        for strip in layer.strips:
            cb = strip.channelbag(slot)
            if cb is not None:
                return cb
    return None


def _same(a: dict, b: dict) -> bool:
    return all(np.array_equal(a[k], b[k]) for k in a)


def _copy_curves(preview_bag, source_bag) -> int:
    """Write every curve of the preview that differs into the source channelbag; returns curves written."""
    written = 0
    for fc in preview_bag.fcurves:
        keys = fcurve_io.read_keys(fc)
        target = source_bag.fcurves.find(fc.data_path, index=fc.array_index)
        if target is not None and _same(fcurve_io.read_keys(target), keys):
            continue
        if target is None:
            target = fcurve_io.ensure_fcurve(source_bag, fc.data_path, fc.array_index,
                                             fc.group.name if fc.group is not None else "")
        fcurve_io.write_keys(target, keys)
        written += 1
    return written


def _finish(obj, keep_preview: bool = False) -> None:
    """Give the original back its fake-user flag, remove the preview action, forget the preview."""
    state = obj.phasebetween_preview
    if state.source is not None:
        state.source.use_fake_user = state.had_fake_user
    preview = state.action
    state.source = state.action = None
    state.slot_identifier = ""
    if preview is not None and not keep_preview:
        bpy.data.actions.remove(preview)


def accept(obj) -> int:
    """Commit the preview's keys to the original action and re-assign it; returns the curves written."""
    state = _state(obj)
    if not pending(obj):
        raise InputError("No PhaseBetween preview is pending on this object: In-between with Preview first.")
    ad = obj.animation_data
    if ad is None or ad.action != state.action:
        raise InputError(f"The armature's action is no longer the preview '{state.action.name}': assign it back in "
                         "the Action Editor to accept it, or Reject the preview. Nothing was changed.")
    if state.source is None:  # the original was deleted meanwhile: the preview becomes the action
        state.action.name = state.action.name.removesuffix(SUFFIX)
        _finish(obj, keep_preview=True)
        return 0
    preview_bag = _channelbag(state.action, state.slot_identifier)
    source_bag = _channelbag(state.source, state.slot_identifier)
    if preview_bag is None or source_bag is None:
        raise InputError(f"Slot '{state.slot_identifier}' is missing from action '{state.source.name}' or its "
                         "preview: Reject the preview and in-between again. Nothing was changed.")
    written = _copy_curves(preview_bag, source_bag)
    _assign(ad, state.source, state.slot_identifier)
    _finish(obj)
    return written


def reject(obj) -> None:
    """Re-assign the original action (never written during the preview) and remove the preview action."""
    state = _state(obj)
    if not pending(obj):
        raise InputError("No PhaseBetween preview is pending on this object: nothing to reject.")
    if state.source is None:
        raise InputError(f"The original action was deleted during the preview, so '{state.action.name}' is all "
                         "there is: Accept to keep it. Nothing was changed.")
    if obj.animation_data is None:
        obj.animation_data_create()
    _assign(obj.animation_data, state.source, state.slot_identifier)
    _finish(obj)
