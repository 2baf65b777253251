"""PHASEBETWEEN_OT_accept / _reject: end a pending preview (see preview.py); each is one undo step."""
from __future__ import annotations

import bpy

from . import preview
from .runtime_bridge import PhaseBetweenError

NOT_PENDING = "No PhaseBetween preview is pending on the active object: In-between with Preview first"


def _poll(cls, context) -> bool:
    if preview.pending(context.active_object):
        return True
    cls.poll_message_set(NOT_PENDING)
    return False


def _end(op, context, end, message):
    """Run ``end(obj)`` (accept or reject) on the active object, refresh the pose, report ``message(obj, result)``."""
    obj = context.active_object
    try:
        result = end(obj)
    except PhaseBetweenError as exc:
        op.report({"ERROR"}, str(exc))
        return {"CANCELLED"}
    context.scene.frame_set(context.scene.frame_current, subframe=context.scene.frame_subframe)
    op.report({"INFO"}, message(obj, result))
    return {"FINISHED"}


class PHASEBETWEEN_OT_accept(bpy.types.Operator):
    """Keep the previewed in-between: write its keys into the original action and assign that again"""

    bl_idname = "phasebetween.accept"
    bl_label = "Accept"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return _poll(cls, context)

    def execute(self, context):
        return _end(self, context, preview.accept,
                    lambda obj, written: f"Preview accepted: {written} F-curves of "
                                         f"'{obj.animation_data.action.name}' written")


class PHASEBETWEEN_OT_reject(bpy.types.Operator):
    """Drop the previewed in-between: assign the original action again, exactly as it was"""

    bl_idname = "phasebetween.reject"
    bl_label = "Reject"
    bl_options = {"REGISTER", "UNDO"}

    @classmethod
    def poll(cls, context):
        return _poll(cls, context)

    def execute(self, context):
        return _end(self, context, preview.reject,
                    lambda obj, _: f"Preview rejected: '{obj.animation_data.action.name}' is unchanged")
