"""Rigs and key poses for the any-rig tests: a Mixamo-style rig with fingers, twist and prop bones, the Rigify
human meta-rig, and the two key poses an animator would set (standing; hips 1.5 m forward, a leg lifted, an
arm raised).  Both rig families face -Y in Blender (checked by :func:`forward_is_minus_y`).
"""
from __future__ import annotations

import math

import bpy
import numpy as np
from mathutils import Matrix, Vector

from tests.runtime.rig_fixtures import MIXAMO_TPOSE

PREFIX = "mixamorig:"
KEY_A, KEY_B = 1, 61
"""Frames of the two key poses (60 frames = 2 s at 30 fps)."""
INSIDE_KEYS = (16, 31, 46)
"""Frames where the extra (unmapped) bones get keys of their own, inside the gap."""
STEP = (0.0, -1.5, 0.0)
"""Hips offset of the second key pose, world metres: 1.5 m forward (-Y)."""


def _fingers(side: str, x: float):
    """Thumb, index, middle: three segments and an end bone each (Mixamo naming), T-pose, metres."""
    out = []
    for finger, dy, dz, seg in (("Thumb", -0.035, -0.01, 0.030), ("Index", -0.02, 0.0, 0.035),
                                ("Middle", 0.0, 0.0, 0.038)):
        parent = f"{side}Hand"
        head = np.array([0.76 * x + (-0.02 * x if finger == "Thumb" else 0.0), dy, 1.45 + dz])
        for i in range(1, 5):
            length = seg if i < 4 else 0.015
            tail = head + np.array([length * x, 0.0, 0.0])
            name = f"{side}Hand{finger}{i}"
            out.append((name, parent, head, tail))
            parent, head = name, tail
    return out


def mixamo_bones():
    """(name, parent, head, tail) of a Mixamo rig: the MIXAMO_TPOSE body without its extra root
    (the Hips are the root, as in Mixamo's FBX), full fingers, a forearm twist bone, a prop in the
    right hand and a free prop (both unmapped), T-pose, facing -Y, 1.80 m tall."""
    body = [(n, None if p == "root" else p, h, t) for n, p, h, t in MIXAMO_TPOSE
            if n != "root" and "HandIndex" not in n]
    extra = _fingers("Left", 1.0) + _fingers("Right", -1.0)
    extra += [
        ("LeftForeArmTwist", "LeftForeArm", np.array([0.55, 0.01, 1.45]), np.array([0.62, 0.005, 1.45])),
        ("RightHandProp", "RightHand", np.array([-0.72, -0.05, 1.45]), np.array([-0.72, -0.35, 1.45])),
        ("Prop", None, np.array([0.6, -0.4, 0.0]), np.array([0.6, -0.4, 0.3])),
    ]
    return [(PREFIX + n, None if p is None else PREFIX + p, tuple(h), tuple(t)) for n, p, h, t in body + extra]


MIXAMO_EXTRA = tuple(PREFIX + n for n in ("Spine1", "HeadTop_End", "LeftHandThumb1", "LeftHandIndex2",
                                          "RightHandMiddle1", "LeftForeArmTwist", "RightHandProp", "Prop"))
"""Unmapped bones of :func:`mixamo_rig` keyed inside the gap: extra spine, end bone, fingers, twist, props."""
MIXAMO_MOVED_PROPS = (PREFIX + "RightHandProp", PREFIX + "Prop")
"""Unmapped bones that also get location keys."""

RIGIFY_EXTRA = ("spine.002", "spine.005", "f_index.01.L", "thumb.01.R", "breast.L", "heel.02.L", "pelvis.L")
"""Unmapped bones of the Rigify meta-rig keyed inside the gap (extra spine/neck, fingers, breast, heel, pelvis)."""


def new_armature(name, bones, rolls=None, location=(0, 0, 0), rotation_z=0.0, connect=True):
    """bones: (name, parent, head, tail) in the object's space; rolls in radians.

    connect: connect bones whose head sits on their parent's tail (a connected bone ignores location).
    """
    arm = bpy.data.armatures.new(name)
    ob = bpy.data.objects.new(name, arm)
    bpy.context.scene.collection.objects.link(ob)
    ob.location = location
    ob.rotation_euler = (0.0, 0.0, rotation_z)
    bpy.context.view_layer.objects.active = ob
    bpy.ops.object.mode_set(mode="EDIT")
    for i, (n, p, h, t) in enumerate(bones):
        eb = arm.edit_bones.new(n)
        eb.head, eb.tail = Vector(h), Vector(t)
        if rolls is not None:
            eb.roll = float(rolls[i])
        if p:
            eb.parent = arm.edit_bones[p]
            eb.use_connect = connect and (eb.head - eb.parent.tail).length < 1e-6
    bpy.ops.object.mode_set(mode="OBJECT")
    bpy.context.view_layer.update()
    return ob


def mixamo_rig(name="Mixamo"):
    """The Mixamo-style rig in the current file (random bone rolls, like FBX imports)."""
    bones = mixamo_bones()
    rolls = np.random.default_rng(7).uniform(-math.pi, math.pi, len(bones))
    return new_armature(name, bones, rolls)


def rigify_metarig():
    """Blender's Rigify human meta-rig (the rigify add-on must be enabled)."""
    bpy.ops.object.armature_human_metarig_add()
    ob = bpy.context.object
    bpy.context.view_layer.update()
    return ob


def world_matrix(ob) -> np.ndarray:
    return np.array(ob.matrix_world, dtype=np.float64)


def bone_points(ob, names) -> np.ndarray:
    """(len(names), 2, 3) world head and tail of the named pose bones (current evaluated pose)."""
    M = world_matrix(ob)
    pts = np.array([[tuple(ob.pose.bones[n].head), tuple(ob.pose.bones[n].tail)] for n in names], np.float64)
    return pts @ M[:3, :3].T + M[:3, 3]


def forward_is_minus_y(ob, rig_map) -> bool:
    """Rest toes in front of the ankles along -Y, and the left leg on +X (a character facing -Y)."""
    b = ob.data.bones
    for s in ("L", "R"):
        foot, toe = b[rig_map[f"Foot_{s}"]], b[rig_map[f"Toes_{s}"]]
        if not toe.tail_local.y < foot.head_local.y - 0.05:
            return False
    return b[rig_map["UpperLeg_L"]].head_local.x > b[rig_map["UpperLeg_R"]].head_local.x


def _rotate(ob, bone: str, axis: str, degrees: float) -> None:
    """Rotate a pose bone about a world axis through its head (children follow); object at identity."""
    pb = ob.pose.bones[bone]
    M = pb.matrix.copy()
    head = M.to_translation()
    R = Matrix.Rotation(math.radians(degrees), 4, axis)
    pb.matrix = Matrix.Translation(head) @ R @ Matrix.Translation(-head) @ M
    bpy.context.view_layer.update()


def _elevation(ob, bone: str) -> float:
    d = ob.pose.bones[bone].tail - ob.pose.bones[bone].head
    return math.degrees(math.atan2(d.z, abs(d.x)))


def _standing(ob, m) -> None:
    """Arms down 75 degrees below horizontal, elbows bent 20 degrees forward, legs as in the rest pose."""
    for s, sign in (("L", 1.0), ("R", -1.0)):
        arm = m[f"UpperArm_{s}"]
        _rotate(ob, arm, "Y", sign * (75.0 + _elevation(ob, arm)))
        _rotate(ob, m[f"LowerArm_{s}"], "X", -20.0)


def _step_pose(ob, m) -> None:
    """Standing, then: hips 1.5 m forward, left thigh lifted 60 degrees (shin hanging down), right arm raised
    to 60 degrees above horizontal."""
    _standing(ob, m)
    pb = ob.pose.bones[m["Hips"]]
    pb.matrix = Matrix.Translation(Vector(STEP)) @ pb.matrix
    bpy.context.view_layer.update()
    _rotate(ob, m["UpperLeg_L"], "X", -60.0)
    _rotate(ob, m["LowerLeg_L"], "X", 60.0)
    arm = m["UpperArm_R"]
    _rotate(ob, arm, "Y", 60.0 - _elevation(ob, arm))


def _basis(ob) -> dict:
    return {pb.name: pb.matrix_basis.copy() for pb in ob.pose.bones}


def _clear(ob) -> None:
    for pb in ob.pose.bones:
        pb.matrix_basis = Matrix.Identity(4)
    bpy.context.view_layer.update()


def _rotation_path(pb) -> str:
    return {"QUATERNION": "rotation_quaternion", "AXIS_ANGLE": "rotation_axis_angle"}.get(pb.rotation_mode,
                                                                                          "rotation_euler")


def _key(ob, frame, basis, bones, located) -> None:
    bpy.context.scene.frame_set(frame)
    for name in bones:
        pb = ob.pose.bones[name]
        pb.matrix_basis = basis[name]
        pb.keyframe_insert(_rotation_path(pb), frame=frame, group=name)
        if name in located:
            pb.keyframe_insert("location", frame=frame, group=name)


def key_two_poses(ob, rig_map: dict, extra=(), moved_props=()) -> None:
    """Key the standing pose at KEY_A and the step pose at KEY_B on the mapped bones and ``extra`` (rotation;
    location on the hips and ``moved_props``), then give each extra bone keys of its own at INSIDE_KEYS
    (finger curls, twist, prop moves), as an animator polishing secondary motion would."""
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = 30, 1.0
    scene.frame_start, scene.frame_end = 1, 90
    _clear(ob)
    _standing(ob, rig_map)
    pose_a = _basis(ob)
    _clear(ob)
    _step_pose(ob, rig_map)
    pose_b = _basis(ob)
    _clear(ob)
    bones = [b for b in rig_map.values() if b] + list(extra)
    located = {rig_map["Hips"], *moved_props}
    _key(ob, KEY_A, pose_a, bones, located)
    _key(ob, KEY_B, pose_b, bones, located)
    rng = np.random.default_rng(3)
    for frame in INSIDE_KEYS:
        scene.frame_set(frame)
        for name in extra:
            pb = ob.pose.bones[name]
            pb.matrix_basis = Matrix.Rotation(float(rng.uniform(0.2, 0.6)), 4, "X") @ Matrix.Rotation(
                float(rng.uniform(-0.3, 0.3)), 4, "Z")
            if name in moved_props:
                pb.location = tuple(rng.uniform(-0.1, 0.1, 3))
                pb.keyframe_insert("location", frame=frame, group=name)
            pb.keyframe_insert(_rotation_path(pb), frame=frame, group=name)
    scene.frame_set(KEY_A)


def keyed_mixamo():
    """A fresh file with the Mixamo-style rig keyed at KEY_A and KEY_B (extra bones and props too), keys selected."""
    from tests.blender import addon_helpers as h
    from phasebetween_addon import rig_io

    bpy.ops.wm.read_homefile(use_empty=True)
    ob = mixamo_rig()
    key_two_poses(ob, rig_io.detect_rig_map(ob).bones, MIXAMO_EXTRA, MIXAMO_MOVED_PROPS)
    h.select_keys(ob, (KEY_A, KEY_B))
    bpy.context.view_layer.objects.active = ob
    return ob


def parents_first(bones):
    """(name, parent, ...) bone rows reordered so every parent comes before its children."""
    done, out = set(), []
    while len(out) < len(bones):
        for b in bones:
            if b[0] not in done and (b[1] is None or b[1] in done):
                out.append(b)
                done.add(b[0])
    return out
