"""One ordered class list, the Object/Armature properties, menu entries and the CLI command; undone in reverse."""
from __future__ import annotations

import bpy

from . import bake_cli, operators, panels, preferences, preview, preview_operators, properties, rig_io

CLASSES = (
    *rig_io.RIG_CLASSES,
    properties.PHASEBETWEEN_PG_settings,
    preview.PHASEBETWEEN_PG_preview,
    preferences.PHASEBETWEEN_AP_preferences,
    operators.PHASEBETWEEN_OT_inbetween,
    operators.PHASEBETWEEN_OT_reload_model,
    operators.PHASEBETWEEN_OT_detect_rig,
    preview_operators.PHASEBETWEEN_OT_accept,
    preview_operators.PHASEBETWEEN_OT_reject,
    panels.PHASEBETWEEN_PT_main,
    panels.PHASEBETWEEN_PT_rig,
)
KEY_MENUS = ("DOPESHEET_MT_key", "GRAPH_MT_key")
CLI_COMMAND = "phasebetween"

_cli_handle = None


def register() -> None:
    global _cli_handle
    for cls in CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Object.phasebetween = bpy.props.PointerProperty(type=properties.PHASEBETWEEN_PG_settings)
    bpy.types.Armature.phasebetween_rig = bpy.props.PointerProperty(type=rig_io.PHASEBETWEEN_PG_rig_map)
    bpy.types.Object.phasebetween_preview = bpy.props.PointerProperty(type=preview.PHASEBETWEEN_PG_preview)
    for menu in KEY_MENUS:
        getattr(bpy.types, menu).append(panels.draw_key_menu)
    _cli_handle = bpy.utils.register_cli_command(CLI_COMMAND, bake_cli.command)


def unregister() -> None:
    global _cli_handle
    panels.cancel_pending()
    if _cli_handle is not None:
        bpy.utils.unregister_cli_command(_cli_handle)
        _cli_handle = None
    for menu in reversed(KEY_MENUS):
        getattr(bpy.types, menu).remove(panels.draw_key_menu)
    del bpy.types.Object.phasebetween_preview
    del bpy.types.Armature.phasebetween_rig
    del bpy.types.Object.phasebetween
    for cls in reversed(CLASSES):
        bpy.utils.unregister_class(cls)
