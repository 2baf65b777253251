"""Skinned rigs on a floor: a box-per-bone mesh skinned to an armature, round trips through Blender's own glTF
and FBX exporters and importers, two standing keys, and where the stance foot and the mesh's lowest vertex are
during the gap."""
from __future__ import annotations

import math
from pathlib import Path

import bpy
import numpy as np
from mathutils import Matrix, Vector

BOX = 0.025
"""Half width of each bone's box (metres)."""


def skin_boxes(ob, hips, feet=()):
    """A mesh skinned to ``ob``: a box along each bone under ``hips`` (its own x/z axes, weight 1 to it), for each
    (foot, toes) bone pair in ``feet`` (in place of their boxes and their children's), a flat sole from behind the heel
    to the toe tip lying on the rest pose's floor (world z = 0 under the object), the heel half weighted to the foot,
    the front to the toes."""
    verts, faces, groups = [], [], {}

    def box(corners, weights):
        base = len(verts)
        verts.extend(tuple(c) for c in corners)
        faces.extend((base + a, base + b, base + c, base + d) for a, b, c, d in
                     ((0, 1, 2, 3), (4, 7, 6, 5), (0, 4, 5, 1), (1, 5, 6, 2), (2, 6, 7, 3), (3, 7, 4, 0)))
        for i, w in enumerate(weights):
            for bone, value in w.items():
                groups.setdefault(bone, []).append((base + i, value))

    sole_bones = {b for pair in feet for b in pair}
    for b in [ob.data.bones[hips]] + list(ob.data.bones[hips].children_recursive):
        if b.name in sole_bones or any(p.name in sole_bones for p in b.parent_recursive):
            continue
        M = b.matrix_local
        x, z = Vector(M.col[0][:3]) * BOX, Vector(M.col[2][:3]) * BOX
        ends = (Vector(b.head_local), Vector(b.tail_local))
        box([e + x * sx + z * sz for e in ends for sx, sz in ((-1, -1), (1, -1), (1, 1), (-1, 1))],
            [{b.name: 1.0}] * 8)
    inv = Matrix(ob.matrix_world).inverted()
    for foot, toes in feet:
        f, t = ob.data.bones[foot], ob.data.bones[toes]
        W = ob.matrix_world
        ankle, ball, tip = W @ f.head_local, W @ t.head_local, W @ t.tail_local
        fwd = ball - ankle
        fwd.z = 0.0
        fwd.normalize()
        side = Vector((0.0, 0.0, 1.0)).cross(fwd) * 0.04
        heel = ankle - fwd * 0.05
        front = max((tip - heel).dot(fwd), (ball - heel).dot(fwd) + 0.03)
        for a, b, w in ((0.0, (ball - heel).dot(fwd), {foot: 1.0}), ((ball - heel).dot(fwd), front, {toes: 1.0})):
            pts = []
            for along in (a, b):
                p = heel + fwd * along
                p.z = 0.0
                pts.append(p)
            corners = [inv @ (p + side * sx + Vector((0, 0, 0.03 * up))) for p in pts
                       for sx, up in ((-1, 0), (1, 0), (1, 1), (-1, 1))]
            box(corners, [w] * 8)
    me = bpy.data.meshes.new(ob.name + "_skin")
    me.from_pydata(verts, [], faces)
    skin = bpy.data.objects.new(ob.name + "_skin", me)
    bpy.context.scene.collection.objects.link(skin)
    for bone, items in groups.items():
        vg = skin.vertex_groups.new(name=bone)
        for i, w in items:
            vg.add([i], w, "REPLACE")
    skin.parent = ob
    skin.matrix_parent_inverse = Matrix.Identity(4)
    skin.matrix_world = ob.matrix_world.copy()
    mod = skin.modifiers.new("Armature", "ARMATURE")
    mod.object = ob
    bpy.context.view_layer.update()
    return skin


def _select_only(objs):
    for o in bpy.context.scene.objects:
        o.select_set(False)
    for o in objs:
        o.select_set(True)
    bpy.context.view_layer.objects.active = objs[0]


def round_trip(ob, skin, fmt: str, folder: Path):
    """Export armature + skin with Blender's exporter, import into an empty file -> (armature, skin)."""
    _select_only([ob, skin])
    path = str(folder / f"char.{'glb' if fmt == 'gltf' else 'fbx'}")
    if fmt == "gltf":
        bpy.ops.export_scene.gltf(filepath=path, use_selection=True, export_format="GLB", export_animations=False)
    else:
        bpy.ops.export_scene.fbx(filepath=path, use_selection=True, add_leaf_bones=False, bake_anim=False)
    bpy.ops.wm.read_homefile(use_empty=True)
    if fmt == "gltf":
        bpy.ops.import_scene.gltf(filepath=path)
    else:
        bpy.ops.import_scene.fbx(filepath=path)
    arm = next(o for o in bpy.context.scene.objects if o.type == "ARMATURE")
    mesh = next(o for o in bpy.context.scene.objects if o.type == "MESH")
    bpy.context.view_layer.update()
    return arm, mesh


def world_points(ob, names, what="head"):
    M = np.array(ob.matrix_world, dtype=np.float64)
    pts = np.array([tuple(getattr(ob.pose.bones[n], what)) for n in names], np.float64)
    return pts @ M[:3, :3].T + M[:3, 3]


def lowest_vertex(mesh) -> float:
    dg = bpy.context.evaluated_depsgraph_get()
    ev = mesh.evaluated_get(dg)
    me = ev.to_mesh()
    try:
        co = np.empty(3 * len(me.vertices))
        me.vertices.foreach_get("co", co)
    finally:
        ev.to_mesh_clear()
    M = np.array(ev.matrix_world, dtype=np.float64)
    return float((co.reshape(-1, 3) @ M[:3, :3].T + M[:3, 3])[:, 2].min())


def key_standing(ob, rig_map, step=(0.0, -1.2, 0.0), frames=(1, 61)):
    """The rest pose (arms lowered 70 degrees) keyed at frames[0], and moved ``step`` (world) at frames[1]."""
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = 30, 1.0
    scene.frame_start, scene.frame_end = frames[0], frames[1] + 10
    for pb in ob.pose.bones:
        pb.matrix_basis = Matrix.Identity(4)
    bpy.context.view_layer.update()
    M = np.array(ob.matrix_world)
    for s, sign in (("L", 1.0), ("R", -1.0)):
        pb = ob.pose.bones[rig_map[f"UpperArm_{s}"]]
        arm_world = Matrix(M.tolist()) @ pb.matrix
        head = arm_world.to_translation()
        R = Matrix.Rotation(math.radians(sign * 70.0), 4, "Y")
        pb.matrix = Matrix(M.tolist()).inverted() @ Matrix.Translation(head) @ R @ Matrix.Translation(-head) @ arm_world
        bpy.context.view_layer.update()
    mapped = [b for b in rig_map.values() if b]
    hips = ob.pose.bones[rig_map["Hips"]]
    for i, frame in enumerate(frames):
        if i:
            world = Matrix(M.tolist()) @ hips.matrix
            hips.matrix = Matrix(M.tolist()).inverted() @ Matrix.Translation(Vector(step)) @ world
            bpy.context.view_layer.update()
        for n in mapped:
            pb = ob.pose.bones[n]
            if pb.rotation_mode != "QUATERNION":
                pb.rotation_mode = "QUATERNION"
            pb.keyframe_insert("rotation_quaternion", frame=frame, group=n)
        hips.keyframe_insert("location", frame=frame, group=hips.name)
    scene.frame_set(frames[0])


def feet_over_gap(ob, mesh, rig_map, frames):
    """Per frame: ankle heights (F, 2), toe heights (F, 2) (heads of the Foot/Toes bones, L then R), the mesh's
    lowest vertex (F,), world metres."""
    ankles, toes, low = [], [], []
    for f in frames:
        bpy.context.scene.frame_set(int(f))
        ankles.append(world_points(ob, [rig_map["Foot_L"], rig_map["Foot_R"]])[:, 2])
        toes.append(world_points(ob, [rig_map["Toes_L"], rig_map["Toes_R"]])[:, 2])
        low.append(lowest_vertex(mesh) if mesh is not None else np.nan)
    return np.array(ankles), np.array(toes), np.array(low)
