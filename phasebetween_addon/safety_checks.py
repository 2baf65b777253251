"""What the fill refuses or warns about before it changes anything.

    refuse_uneditable(obj)                 linked / non-editable rig or action -> InputError (how to make it local)
    refuse_unsaved_rig_map(obj)            armature data whose rig map would not be saved (linked, overridden)
    missing_action_message(obj) -> str     why there is no channelbag to fill (no action, NLA strips only, no slot)
    nla_time_warnings(obj) -> (str, ...)   tweak mode on a strip that maps the action's frames to other scene frames
    refuse_non_uniform_scale(obj)          world matrix with non-uniform scale or shear -> InputError
    override_warnings(obj, bones) -> (str, ...)   active constraints and drivers acting on the mapped bones

Writing keys into a linked action cannot be undone and is lost on reload, so it is refused,
never attempted. Armature *data* linked from a library is fine (the fill only reads the bones'
rest pose); that is how a library override of a character usually looks.
"""
from __future__ import annotations

import bpy
import numpy as np

from .runtime_bridge import InputError

SCALE_TOLERANCE = 1e-4
"""Relative spread of the world matrix's squared axis lengths (and their dot products) still read as uniform."""

MAKE_LOCAL = "Object > Relations > Make Local > Selected Objects and Data"
MAKE_OVERRIDE = "Object > Library Override > Make"


def _library_name(idb) -> str:
    lib = idb.library
    return bpy.path.basename(lib.filepath) or lib.name


def refuse_uneditable(obj) -> None:
    """Raise InputError when the object or its action cannot be changed safely (linked, system override)."""
    if obj.library is not None:
        raise InputError(
            f"Armature '{obj.name}' is linked from library '{_library_name(obj)}', so its keys cannot be changed: "
            f"make a library override ({MAKE_OVERRIDE}) or make it local ({MAKE_LOCAL}), then in-between. "
            "Nothing was changed.")
    override = obj.override_library
    if override is not None and override.is_system_override:
        raise InputError(
            f"Armature '{obj.name}' is a non-editable library override: select it and make it editable "
            f"({MAKE_OVERRIDE}), then in-between. Nothing was changed.")
    ad = obj.animation_data
    action = ad.action if ad is not None else None
    if action is None:
        return
    where = f"linked from library '{_library_name(action)}'" if action.library is not None else (
        "a library override" if action.override_library is not None else
        "not editable" if not getattr(action, "is_editable", True) else None)
    if where is not None:
        raise InputError(
            f"Action '{action.name}' of armature '{obj.name}' is {where}, so new keys could be neither saved nor "
            f"undone: make the action local ({MAKE_LOCAL}, or duplicate it in the Dope Sheet's Action Editor), "
            "then in-between. Nothing was changed.")


def refuse_unsaved_rig_map(obj) -> None:
    """Raise InputError when a rig map stored on the armature data would not be saved (linked or overridden data)."""
    data = obj.data
    if data.library is None and data.override_library is None:
        return
    where = f"linked from library '{_library_name(data)}'" if data.library is not None else "a library override"
    raise InputError(
        f"Armature data '{data.name}' is {where}, so a rig map stored on it would be lost on reload: make it "
        f"local ({MAKE_LOCAL}) or map the rig in the library's file. In-between still works, with the "
        "library's map or the auto-detected one.")


def _strip_names(ad) -> list[str]:
    return [f"'{strip.name}' (track '{track.name}')" for track in ad.nla_tracks for strip in track.strips
            if strip.action is not None]


def missing_action_message(obj) -> str:
    """The refusal for an armature without a channelbag to fill: what is there instead and what to do."""
    ad = obj.animation_data
    strips = _strip_names(ad) if ad is not None else []
    if ad is not None and ad.action is None and strips:
        shown = ", ".join(strips[:3]) + (f" and {len(strips) - 3} more" if len(strips) > 3 else "")
        return (f"Armature '{obj.name}' has no active action: its animation is in NLA strips ({shown}). "
                "In the NLA editor select the strip and press Tab to tweak its action (or assign the action in "
                "the Dope Sheet's Action Editor), then in-between.")
    if ad is not None and ad.action is not None:
        return (f"Action '{ad.action.name}' has no keys for armature '{obj.name}' (no action slot assigned, or "
                "its slot has no channels): pick the slot in the Action Editor, or key at least two poses first.")
    return f"Armature '{obj.name}' has no action: key at least two poses first."


def nla_time_warnings(obj) -> tuple[str, ...]:
    """A warning when the action is tweaked in an NLA strip that moves, scales or repeats its time."""
    ad = obj.animation_data
    if ad is None or not ad.use_tweak_mode or ad.action is None:
        return ()
    probe = (0.0, 100.0)
    if all(abs(ad.nla_tweak_strip_time_to_scene(f) - f) < 1e-4 for f in probe):
        return ()
    return (f"Action '{ad.action.name}' is tweaked in an NLA strip that moves or scales its time: gaps are "
            "filled in the action's own frames (the selected keys are right, but the playhead and --frames are "
            "read as action frames, and a scaled strip plays the in-between faster or slower).",)


def _uniform(matrix: np.ndarray) -> bool:
    """(3, 3) -> True when M^T M is a multiple of the identity (same scale on every axis, no shear)."""
    gram = matrix.T @ matrix
    s2 = np.trace(gram) / 3.0
    return s2 > 0 and np.abs(gram - s2 * np.eye(3)).max() <= SCALE_TOLERANCE * s2


def refuse_non_uniform_scale(obj) -> None:
    """Raise InputError when the object's world matrix scales its axes differently (itself or from a parent)."""
    bpy.context.view_layer.update()  # matrix_world is stale after a Python edit
    world = np.array(obj.matrix_world, dtype=np.float64)[:3, :3]
    if _uniform(world):
        return
    scale = ", ".join(f"{s:.3g}" for s in np.linalg.norm(world, axis=0))
    if not _uniform(np.diag(np.array(obj.scale, dtype=np.float64))):
        source = f"its own scale ({', '.join(f'{s:.3g}' for s in obj.scale)})"
    else:
        source = "a parent or constraint" + (f" (parent '{obj.parent.name}')" if obj.parent is not None else "")
    raise InputError(
        f"Armature '{obj.name}' is scaled non-uniformly in world space (axis scales {scale}, from {source}), "
        "which would distort the generated motion: apply the scale (Ctrl+A > Scale, on the armature and its "
        "parents) or use the same scale on all axes, then in-between. Nothing was changed.")


def _type_name(constraint) -> str:
    return bpy.types.Constraint.bl_rna.properties["type"].enum_items[constraint.type].name


def _acts(constraint) -> bool:
    return not constraint.mute and constraint.influence > 0.0 and constraint.is_valid


def _chain(pb, count: int):
    """The pose bone and its parents an IK-like constraint of chain length ``count`` moves (0: to the root)."""
    n = 0
    while pb is not None and (count <= 0 or n < count):
        yield pb
        pb, n = pb.parent, n + 1


def _constraint_sources(obj, mapped: set) -> dict:
    """Mapped bone name -> descriptions of the active constraints that move it."""
    out: dict[str, list[str]] = {}
    for pb in obj.pose.bones:
        for c in pb.constraints:
            if not _acts(c):
                continue
            kind = _type_name(c)
            moved = _chain(pb, c.chain_count) if c.type in ("IK", "SPLINE_IK") else (pb,)
            for bone in moved:
                if bone.name in mapped:
                    out.setdefault(bone.name, []).append(kind if bone == pb else f"{kind} on {pb.name}")
    return out


def _driver_sources(obj, mapped: set, out: dict) -> None:
    """Add 'driver on <property>' for every unmuted driver on a mapped bone's channels or constraints."""
    ad = obj.animation_data
    if ad is None:
        return
    for fc in ad.drivers:
        path = fc.data_path
        if fc.mute or not path.startswith('pose.bones["'):
            continue
        for name in mapped:
            prefix = f'pose.bones["{bpy.utils.escape_identifier(name)}"].'
            if path.startswith(prefix):
                out.setdefault(name, []).append(f"driver on {path[len(prefix):]}")


def override_warnings(obj, mapped_bones) -> tuple[str, ...]:
    """A warning naming each mapped bone whose pose active constraints or drivers change after baking."""
    mapped = set(mapped_bones)
    sources = _constraint_sources(obj, mapped)
    _driver_sources(obj, mapped, sources)
    if not sources:
        return ()
    listed = "; ".join(f"{name} ({', '.join(dict.fromkeys(kinds))})" for name, kinds in sorted(sources.items()))
    return (f"Constraints or drivers override the generated keys on: {listed}. The keys are written, but the "
            "rig shows what these compute; mute them (or set their influence to 0) to see the in-between.",)
