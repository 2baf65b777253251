"""Add-on preferences: a model file overriding the shipped one, onnxruntime threads."""
from __future__ import annotations

import bpy

from .runtime_bridge import DEFAULT_THREADS


class PHASEBETWEEN_AP_preferences(bpy.types.AddonPreferences):
    bl_idname = __package__

    model_path: bpy.props.StringProperty(
        name="Model File", description="ONNX model to use instead of the shipped one (empty: shipped model)",
        subtype="FILE_PATH", default="",
    )
    threads: bpy.props.IntProperty(
        name="Threads",
        description="Threads the network runs on; 1 keeps Blender responsive and is fastest on most machines",
        default=DEFAULT_THREADS, min=1, max=64,
    )

    def draw(self, _context):
        col = self.layout.column()
        col.prop(self, "model_path")
        col.prop(self, "threads")


def addon_preferences(context):
    """This add-on's preferences, or None when it is not enabled as an add-on (e.g. registered by a script)."""
    addon = context.preferences.addons.get(__package__)
    return addon.preferences if addon is not None else None
