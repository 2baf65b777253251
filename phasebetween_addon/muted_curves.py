"""Muted F-curves (the curve or its group muted): Blender does not evaluate them, so neither does the fill.

They are left out of reading (their channel holds the bone's current value, as in Blender's
evaluation) and of writing (they get no keys), and the fill warns naming them.
"""
from __future__ import annotations

from .armature_io import bone_data_path


def is_muted(fc) -> bool:
    group = fc.group
    return bool(fc.mute or (group is not None and getattr(group, "mute", False)))


def split(table: dict) -> tuple[dict, set]:
    """(data_path, index) -> FCurve table -> (the table without muted curves, the muted curves' keys)."""
    muted = {key for key, fc in table.items() if is_muted(fc)}
    return {key: fc for key, fc in table.items() if key not in muted}, muted


def warnings(muted: set, rig, channels) -> tuple[str, ...]:
    """A warning naming the muted curves among the written channels [(bone, property, size)] of ``rig``."""
    names = [f"{rig.names[b]} {prop}[{i}]" for b, prop, size in channels for i in range(size)
             if (bone_data_path(rig.names[b], prop), i) in muted]
    if not names:
        return ()
    return ("Muted F-curves were skipped (not read, no keys written): " + ", ".join(names)
            + ". Unmute them and run again to in-between them.",)
