"""PHASEBETWEEN_PT_*: the 3D View sidebar tab and the Key menu entries; drawing only.

Drawing never loads the model or detects a rig: it shows what is known and asks for the rest to be done
right after the redraw (:func:`soon`), which then redraws the sidebar.
"""
from __future__ import annotations

import bpy

from . import operators, preview, rig_io, runtime_bridge

_pending: dict = {}
"""What drawing asked for: key -> the one-shot timer function doing it."""


def soon(key, work) -> None:
    """Run ``work()`` once, outside drawing (a one-shot timer), then redraw the sidebar."""
    if key in _pending:
        return

    def run():
        _pending.pop(key, None)
        work()
        for window in bpy.context.window_manager.windows:
            for area in window.screen.areas:
                if area.type == "VIEW_3D":
                    area.tag_redraw()
        return None

    _pending[key] = run
    bpy.app.timers.register(run, first_interval=0.0)


def run_pending() -> int:
    """Do now what drawing asked for (Blender's event loop runs it; headless nothing does); returns how many."""
    done = 0
    for run in list(_pending.values()):
        if bpy.app.timers.is_registered(run):
            bpy.app.timers.unregister(run)
        run()
        done += 1
    return done


def cancel_pending() -> None:
    for run in list(_pending.values()):
        if bpy.app.timers.is_registered(run):
            bpy.app.timers.unregister(run)
    _pending.clear()


def _load(path, threads) -> None:
    runtime_bridge.model_status(path, threads, load=True)


def _detect(name: str) -> None:
    obj = bpy.data.objects.get(name)
    if obj is not None and obj.type == "ARMATURE":
        rig_io.detect_rig_map(obj)


def _draw_model(layout, context) -> None:
    settings = operators.settings_for(context.active_object, context)
    model, error = runtime_bridge.model_status(settings.model_path, settings.threads)
    box = layout.box()
    if model is None and error is None:
        box.label(text="Loading the model...", icon="TIME")
        path, threads = settings.model_path, settings.threads
        soon(("model", path, threads), lambda: _load(path, threads))
    elif model is None:
        box.label(text="Model unavailable", icon="ERROR")
        for line in _wrap(error or "", 40):
            box.label(text=line)
    else:
        box.label(text=str(model.info.get("name", "PhaseBetween model")), icon="ARMATURE_DATA")
        box.label(text=str(model.info.get("licence", "")))
    box.operator("phasebetween.reload_model", icon="FILE_REFRESH")


def _draw_buttons(layout, obj) -> None:
    """In-between and Preview; Accept / Reject instead while a preview is pending."""
    if preview.pending(obj):
        layout.label(text=f"Previewing: {obj.phasebetween_preview.action.name}", icon="HIDE_OFF")
        row = layout.row(align=True)
        row.operator("phasebetween.accept", icon="CHECKMARK")
        row.operator("phasebetween.reject", icon="CANCEL")
        return
    row = layout.row(align=True)
    row.operator("phasebetween.inbetween", icon="IPO_BEZIER")
    row.operator("phasebetween.inbetween", text="Preview", icon="HIDE_OFF").preview = True


def _wrap(text: str, width: int) -> list[str]:
    lines, line = [], ""
    for word in text.split():
        if line and len(line) + 1 + len(word) > width:
            lines.append(line)
            line = word
        else:
            line = f"{line} {word}".strip()
    return lines + ([line] if line else [])


class PHASEBETWEEN_PT_main(bpy.types.Panel):
    bl_label = "PhaseBetween"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "PhaseBetween"

    def draw(self, context):
        layout = self.layout
        obj = context.active_object
        if obj is None or obj.type != "ARMATURE":
            layout.label(text="Select an armature", icon="INFO")
        else:
            props = obj.phasebetween
            col = layout.column()
            row = col.row(align=True)
            row.prop(props, "style")
            sub = row.row(align=True)
            sub.active = props.style != "AUTO"
            sub.prop(props, "style_strength", text="", slider=True)
            col.prop(props, "tau", slider=True)
            col.prop(props, "path")
            col.prop(props, "foot_ik")
            row = col.row(align=True)
            row.prop(props, "use_floor_height", text="Floor")
            sub = row.row(align=True)
            sub.active = props.use_floor_height
            sub.prop(props, "floor_height", text="")
            col.prop(props, "key_mode")
            if props.key_mode == "SPARSE":
                sub = col.column(align=True)
                sub.prop(props, "rotation_tolerance", text="Rotation (°)")
                sub.prop(props, "location_tolerance", text="Hips")
            col.separator()
            _draw_buttons(col, obj)
        _draw_model(layout, context)


class PHASEBETWEEN_PT_rig(bpy.types.Panel):
    bl_label = "Rig"
    bl_space_type = "VIEW_3D"
    bl_region_type = "UI"
    bl_category = "PhaseBetween"
    bl_parent_id = "PHASEBETWEEN_PT_main"
    bl_options = {"DEFAULT_CLOSED"}

    @classmethod
    def poll(cls, context):
        return context.active_object is not None and context.active_object.type == "ARMATURE"

    def draw(self, context):
        obj = context.active_object
        store = obj.data.phasebetween_rig
        layout = self.layout
        row = layout.row(align=True)
        row.operator("phasebetween.detect_rig", icon="VIEWZOOM")
        row.operator_menu_enum("phasebetween.detect_rig", "preset", text="", icon="DOWNARROW_HLT")
        if not store.preset:
            detected = rig_io.cached_detection(obj)
            if detected is None:
                layout.label(text="Detecting the rig...", icon="TIME")
                name = obj.name   # a plain name: the object may be gone when the timer runs
                soon(("rig", name), lambda: _detect(name))
                return
            layout.label(text=f"Auto-detected: {detected.preset} (not stored yet)", icon="INFO")
            layout.label(text=detected.summary())
            _draw_missing(layout, detected.missing_required, [])
            layout.label(text="Detect stores the map here, one editable bone per joint.")
            return
        missing, absent = rig_io.rig_map_issues(obj)
        layout.label(text=f"Preset: {store.preset}")
        if store.summary:
            layout.label(text=store.summary)
        _draw_missing(layout, missing, absent)
        flagged = set(missing) | {j for j, _b in absent}
        required = set(rig_io.rigs.REQUIRED_JOINTS)
        col = layout.column(align=True)
        for item in store.joints:
            row = col.row(align=True)
            row.alert = item.joint in flagged
            label = item.joint if item.joint in required else f"{item.joint} (optional)"
            if item.bone and item.confidence < UNSURE:
                label += " (check)"
            row.prop_search(item, "bone", obj.data, "bones", text=label)


UNSURE = 0.8
"""Joints detected by structure with a confidence below this are labelled "(check)"."""


def _draw_missing(layout, missing, absent) -> None:
    """Required joints without a bone and names of bones that do not exist, in red."""
    if not missing and not absent:
        return
    box = layout.box()
    box.alert = True
    if missing:
        box.label(text="Required joints without a bone:", icon="ERROR")
        for line in _wrap(", ".join(missing), 40):
            box.label(text=line)
    for joint, bone in absent:
        box.label(text=f"{joint}: no bone named '{bone}'", icon="ERROR")


def draw_key_menu(self, _context):
    """Appended to the Dope Sheet and Graph Editor Key menus."""
    self.layout.separator()
    self.layout.operator("phasebetween.inbetween", text="In-between (PhaseBetween)")
