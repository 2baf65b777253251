"""PHASEBETWEEN_OT_*: turn properties into settings, call the pipeline, report."""
from __future__ import annotations

import traceback

import bpy

from . import pipeline, preview, rig_io, runtime_bridge, safety_checks, settings
from .runtime_bridge import PhaseBetweenError


def settings_for(obj, context, model_path: str = "") -> pipeline.InbetweenSettings:
    """The object's settings and the add-on preferences; ``model_path`` (the operator's) overrides the preference."""
    return settings.inbetween_settings(obj, context, model_path=model_path or None)


def _poll(cls, message: str | None) -> bool:
    """An operator's poll: True, or False with the reason shown on the greyed-out button or menu entry."""
    if message is None:
        return True
    cls.poll_message_set(message)
    return False


class Progress:
    """Progress bar + status text for the runtime's callback; does nothing harmful headless."""

    def __init__(self, context):
        self.wm = context.window_manager
        self.workspace = getattr(context, "workspace", None)
        self.started = False
        self.shown = -1

    def update(self, done: int, total: int) -> None:
        if not self.started:
            self.wm.progress_begin(0, max(total, 1))
            self.started = True
        percent = 100 * done // max(total, 1)
        if percent // 5 == self.shown // 5 and done != total:
            return  # redrawing the status bar every step costs more than the step
        self.shown = percent
        self.wm.progress_update(done)
        if self.workspace is not None:
            self.workspace.status_text_set(f"PhaseBetween: in-betweening {percent}%")

    def end(self) -> None:
        if self.started:
            self.wm.progress_end()
        if self.workspace is not None:
            self.workspace.status_text_set(None)


class PHASEBETWEEN_OT_inbetween(bpy.types.Operator):
    """Fill the gaps between the selected keyframes (or around the current frame) with generated motion"""

    bl_idname = "phasebetween.inbetween"
    bl_label = "In-between"
    bl_options = {"REGISTER", "UNDO"}

    model_path: bpy.props.StringProperty(
        name="Model File", description="ONNX model to use for this call (empty: preferences / shipped model)",
        subtype="FILE_PATH", default="", options={"SKIP_SAVE", "HIDDEN"},
    )
    preview: bpy.props.BoolProperty(
        name="Preview", description="Show the motion on a copy of the action, to Accept or Reject it afterwards",
        default=False, options={"SKIP_SAVE"},
    )

    @classmethod
    def poll(cls, context):
        return _poll(cls, pipeline.unavailable_message(context.active_object))

    def execute(self, context):
        obj = context.active_object
        if obj is not None and obj.mode == "EDIT":
            self.report({"ERROR"}, "Leave Edit Mode first: in-betweening works in Pose or Object Mode.")
            return {"CANCELLED"}
        progress = Progress(context)
        copied = None
        try:
            preview.refuse_pending(obj)
            copied = preview.start(obj) if self.preview else None
            summary = pipeline.inbetween(
                obj, context.scene, settings_for(obj, context, self.model_path),
                progress=progress.update, depsgraph=context.evaluated_depsgraph_get(),
            )
        except PhaseBetweenError as exc:
            if copied is not None:
                preview.reject(obj)
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        except Exception as exc:  # a bug: say so instead of a bare traceback in the UI
            if copied is not None:
                preview.reject(obj)
            traceback.print_exc()
            self.report({"ERROR"}, f"PhaseBetween failed unexpectedly ({type(exc).__name__}: {exc}); see the console.")
            return {"CANCELLED"}
        finally:
            progress.end()
        context.scene.frame_set(context.scene.frame_current, subframe=context.scene.frame_subframe)
        for warning in summary.warnings:
            self.report({"WARNING"}, warning)
        self.report({"INFO"}, summary.message() + (preview.PENDING_HINT if copied is not None else ""))
        return {"FINISHED"}


class PHASEBETWEEN_OT_reload_model(bpy.types.Operator):
    """Load the model file again (after replacing it, or to retry after an error)"""

    bl_idname = "phasebetween.reload_model"
    bl_label = "Reload Model"

    def execute(self, context):
        settings = settings_for(context.active_object, context)
        runtime_bridge.forget_model()
        try:
            model = runtime_bridge.load_inbetweener(settings.model_path, settings.threads)
        except PhaseBetweenError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        self.report({"INFO"}, f"Loaded {model.info.get('name', 'model')}")
        return {"FINISHED"}


class PHASEBETWEEN_OT_detect_rig(bpy.types.Operator):
    """Map the model's joints to this armature's bones from their names (stored on the armature, editable)"""

    bl_idname = "phasebetween.detect_rig"
    bl_label = "Detect Rig"
    bl_options = {"REGISTER", "UNDO"}

    preset: bpy.props.EnumProperty(
        name="Preset", description="Rig family whose bone names to look for (Auto-detect: the best match)",
        items=rig_io.preset_items(), default=rig_io.AUTO_PRESET, options={"SKIP_SAVE"},
    )

    @classmethod
    def poll(cls, context):
        return _poll(cls, pipeline.not_an_armature_message(context.active_object))

    def execute(self, context):
        obj = context.active_object
        try:
            if obj is not None and obj.type == "ARMATURE":
                safety_checks.refuse_unsaved_rig_map(obj)
            rig_map = rig_io.rig_map_for_preset(obj, self.preset)
        except PhaseBetweenError as exc:
            self.report({"ERROR"}, str(exc))
            return {"CANCELLED"}
        rig_io.store_rig_map(obj, rig_map)
        missing = rig_map.missing_required
        if missing:
            self.report({"WARNING"}, f"Preset '{rig_map.preset}': pick bones for {', '.join(missing)} in the Rig panel")
        else:
            self.report({"INFO"}, f"Rig mapped with preset '{rig_map.preset}': {rig_map.summary()}")
        return {"FINISHED"}
