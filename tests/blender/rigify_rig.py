"""A generated Rigify rig keyed through its controls, for the control-rig tests.

``generate(path)`` builds Blender's human meta-rig, generates the Rigify rig from it (slow: build it once
per module) and saves the file; ``keyed_walk(path)`` opens it and keys the controls an animator keys for a
forward walk: torso, IK feet and IK hands at KEY_A and, STEP metres forward (-Y), at KEY_B.
"""
from __future__ import annotations

import bpy
import numpy as np
from mathutils import Vector

KEY_A, KEY_B = 1, 61
STEP = 2.0
"""Forward distance (m, -Y) between the two key poses."""
KEYED = ("torso", "foot_ik.L", "foot_ik.R", "hand_ik.L", "hand_ik.R")
FEET = ("DEF-foot.L", "DEF-foot.R", "DEF-toe.L", "DEF-toe.R")


def enable_rigify() -> None:
    bpy.ops.preferences.addon_enable(module="rigify")


def generate(path: str) -> None:
    """Meta-rig -> generated rig 'rig' (the meta-rig deleted), saved to ``path``."""
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.object.armature_human_metarig_add()
    meta = bpy.context.object
    bpy.ops.pose.rigify_generate()
    bpy.data.objects.remove(meta)
    bpy.ops.wm.save_as_mainfile(filepath=path)


def rig():
    return bpy.data.objects["rig"]


def _key(pb, frame) -> None:
    pb.keyframe_insert("location", frame=frame, group=pb.name)
    pb.keyframe_insert("rotation_quaternion", frame=frame, group=pb.name)


def keyed_walk(path: str, keyed=KEYED, step: float = STEP):
    """Open the generated rig and key ``keyed`` controls at KEY_A (rest) and KEY_B (``step`` m forward)."""
    bpy.ops.wm.open_mainfile(filepath=path)
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = 30, 1.0
    scene.frame_start, scene.frame_end = 1, 90
    ob = rig()
    bpy.context.view_layer.objects.active = ob
    for frame, offset in ((KEY_A, 0.0), (KEY_B, step)):
        scene.frame_set(frame)
        for name in keyed:
            pb = ob.pose.bones[name]
            pb.matrix_basis.identity()
            pb.location = (0.0, 0.0, 0.0)
            pb.rotation_quaternion = (1.0, 0.0, 0.0, 0.0)
            bpy.context.view_layer.update()
            head = pb.matrix.to_translation()
            M = pb.matrix.copy()
            M.translation = head + Vector((0.0, -offset, 0.0))
            pb.matrix = M
            bpy.context.view_layer.update()
            _key(pb, frame)
    scene.frame_set(KEY_A)
    return ob


def world_points(ob, names, frames) -> np.ndarray:
    """(F, len(names), 2, 3) world heads and tails of bones as Blender evaluates them at scene frames."""
    M = np.array(ob.matrix_world, dtype=np.float64)
    out = []
    for f in frames:
        bpy.context.scene.frame_set(int(f))
        out.append([[tuple(ob.pose.bones[n].head), tuple(ob.pose.bones[n].tail)] for n in names])
    return np.array(out, np.float64) @ M[:3, :3].T + M[:3, 3]
