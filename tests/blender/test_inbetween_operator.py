"""bpy.ops.phasebetween.inbetween on a BVH-imported armature, with the real runtime and a real ONNX model."""
from __future__ import annotations

import math

import bpy
import numpy as np
import pytest

from model_runtime import quat
from tests.blender import addon_helpers as h

KEYS = (1, 41, 81, 100)
GAP = (41, 81)
INSIDE = np.arange(GAP[0] + 1, GAP[1])
OUTSIDE = np.concatenate([np.arange(-5.0, GAP[0] + 1e-6, 0.1), np.arange(GAP[1], 110.0, 0.1)])
EULER_ORDERS = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")


@pytest.fixture()
def rig(addon):
    ob = h.import_bvh("walk.bvh")
    h.keep_keys(ob, KEYS)
    return ob


def written_curves(ob):
    """F-curves the fill writes on the training skeleton: every joint's rotation + Hips location."""
    out = []
    for fc in h.channelbag(ob).fcurves:
        bone = fc.data_path.split('"')[1]
        if bone == "joint_Root":
            continue
        if ".rotation_" in fc.data_path or (bone == "Hips" and fc.data_path.endswith(".location")):
            out.append(fc)
    return out


def assert_pose_matches_runtime(ob, calls, gap_index=0, atol_rad=1e-4, atol_m=1e-4):
    _requests, fps, results = calls[-1]
    res = results[gap_index]
    frames = GAP[0] + np.asarray(res.times_s) * fps
    local_rot, hips_pos = h.blender_canonical(ob, frames)
    assert quat.angle_between(local_rot, res.local_rot).max() < atol_rad
    assert np.abs(hips_pos - res.hips_pos).max() < atol_m


def test_fills_selected_gap_on_every_mapped_channel(rig, model, tiny_model):
    h.select_keys(rig, GAP, bones=["LowerArm_L"])  # keys selected on one bone count for the whole rig
    before = h.snapshot(rig)
    outside_before = h.evaluate_all(rig, OUTSIDE)
    with h.spy_fill(model) as calls:
        assert h.run_inbetween(rig, model_path=tiny_model) == {"FINISHED"}
    assert len(calls) == 1 and len(calls[0][0]) == 1
    request = calls[0][0][0]
    assert request.duration_s == pytest.approx((GAP[1] - GAP[0]) / (30 / bpy.context.scene.render.fps_base))
    assert request.history_local_rot is not None and request.history_local_rot.shape == (30, 21, 4)

    written = written_curves(rig)
    assert len(written) == 21 * 3 + 3
    for fc in written:
        keys = h.curve_keys(fc)
        x = keys["co"][:, 0]
        np.testing.assert_array_equal(x, np.concatenate([[1.0, 41.0], INSIDE, [81.0, 100.0]]))
        generated = (x > GAP[0]) & (x < GAP[1])
        generated_type = bpy.types.Keyframe.bl_rna.properties["type"].enum_items["GENERATED"].value
        assert (keys["type"][generated] == generated_type).all()
        assert not keys["select_control_point"][generated].any()
        old = before[(fc.data_path, fc.array_index)]
        np.testing.assert_array_equal(keys["co"][~generated], old["co"])  # end keys bit-identical
    names = {(fc.data_path, fc.array_index) for fc in written}
    for key, old in before.items():
        if key not in names:  # joint_Root, non-Hips locations: untouched
            h.assert_same({key: h.curve_keys(h.channelbag(rig).fcurves.find(key[0], index=key[1]))}, {key: old})
    after = h.evaluate_all(rig, OUTSIDE)
    for key, values in outside_before.items():
        np.testing.assert_array_equal(after[key], values, err_msg=str(key))
    assert_pose_matches_runtime(rig, calls)


def test_without_selection_fills_the_gap_around_the_current_frame(rig, model, tiny_model):
    h.select_keys(rig, [])
    bpy.context.scene.frame_set(57)
    with h.spy_fill(model) as calls:
        assert h.run_inbetween(rig, model_path=tiny_model) == {"FINISHED"}
    (request,), fps, _ = calls[0]
    assert request.duration_s * fps == pytest.approx(GAP[1] - GAP[0])
    fc = h.channelbag(rig).fcurves.find('pose.bones["Hips"].location', index=0)
    assert len(fc.keyframe_points) == len(KEYS) + len(INSIDE)


def test_several_selected_gaps_are_one_batched_fill(rig, model, tiny_model):
    h.select_keys(rig, (1, 41, 81))
    with h.spy_fill(model) as calls:
        assert h.run_inbetween(rig, model_path=tiny_model) == {"FINISHED"}
    assert len(calls) == 1
    requests = calls[0][0]
    assert [round(r.duration_s * calls[0][1]) for r in requests] == [40, 40]
    assert requests[1].history_local_rot is None  # the motion before it is being replaced in the same fill
    fc = h.channelbag(rig).fcurves.find('pose.bones["Spine"].rotation_euler', index=1)
    assert len(fc.keyframe_points) == 81 + 1  # 1..81 every frame, plus the key at 100


@pytest.mark.parametrize("mode", ("QUATERNION",) + EULER_ORDERS)
def test_every_rotation_mode_bakes_the_runtime_pose(addon, model, tiny_model, mode):
    ob = h.import_bvh("walk.bvh", rotate_mode=mode)
    h.keep_keys(ob, KEYS)
    h.select_keys(ob, GAP)
    with h.spy_fill(model) as calls:
        assert h.run_inbetween(ob, model_path=tiny_model) == {"FINISHED"}
    assert_pose_matches_runtime(ob, calls)
    assert {pb.rotation_mode for pb in ob.pose.bones} == {mode}  # the user's rotation mode is kept
    prop = "rotation_quaternion" if mode == "QUATERNION" else "rotation_euler"
    for pb in ob.pose.bones:
        if pb.name == "joint_Root":
            continue
        curves = h.channelbag(ob).fcurves
        vals = np.stack([[kp.co[1] for kp in curves.find(f'pose.bones["{pb.name}"].{prop}', index=i).keyframe_points]
                         for i in range(4 if mode == "QUATERNION" else 3)], -1)
        vals = vals[1:-1]  # the keys 41 .. 81 (the first and last keys are outside the gap)
        if mode == "QUATERNION":
            # continuous with both neighbouring keys; where the importer stored the two keys in opposite
            # hemispheres, one flip is unavoidable and sits between two (nearly) equal rotations
            dots = (np.sum(vals[1:] * vals[:-1], -1)
                    / np.linalg.norm(vals[1:], axis=-1) / np.linalg.norm(vals[:-1], axis=-1))
            assert dots[0] > 0 and dots[-1] > 0, pb.name
            assert (dots < 0).sum() <= 1 and (np.abs(dots) > 0.99).all(), pb.name
        else:
            assert np.abs(np.diff(vals, axis=0)).max() < math.pi, pb.name  # no 360 degree jump


@pytest.mark.parametrize("fps,fps_base", [(24, 1.0), (25, 1.0), (30, 1.0), (60, 1.0), (30, 1.001), (24, 1.001)])
def test_scene_frame_rates(rig, model, tiny_model, fps, fps_base):
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = fps, fps_base
    h.select_keys(rig, GAP)
    with h.spy_fill(model) as calls:
        assert h.run_inbetween(rig, model_path=tiny_model) == {"FINISHED"}
    (request,), used_fps, results = calls[0]
    assert used_fps == pytest.approx(fps / fps_base)
    assert request.duration_s == pytest.approx((GAP[1] - GAP[0]) * fps_base / fps)
    assert len(results[0].times_s) == len(INSIDE)
    fc = h.channelbag(rig).fcurves.find('pose.bones["Hips"].rotation_euler', index=2)
    np.testing.assert_array_equal([kp.co[0] for kp in fc.keyframe_points][1:-1],
                                  np.concatenate([[41.0], INSIDE, [81.0]]))
    assert_pose_matches_runtime(rig, calls)


@pytest.mark.parametrize("mode", ("POSE", "OBJECT"))
def test_moved_rotated_scaled_armature_in_pose_and_object_mode(rig, model, tiny_model, mode):
    rig.location = (1.5, -2.0, 0.3)
    rig.rotation_euler = (0.0, 0.0, 1.2)
    rig.scale = (2.0, 2.0, 2.0)
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode=mode)
    h.select_keys(rig, GAP)
    with h.spy_fill(model) as calls:
        assert h.run_inbetween(rig, model_path=tiny_model) == {"FINISHED"}
    assert_pose_matches_runtime(rig, calls)
    bpy.ops.object.mode_set(mode="OBJECT")


def test_bezier_neighbours_and_end_handles_are_preserved(addon, model, tiny_model):
    ob = h.import_bvh("walk.bvh")
    h.keep_keys(ob, KEYS, bezier=True)  # Blender's default keys: BEZIER + AUTO_CLAMPED, recalculated on change
    before = h.snapshot(ob)
    outside_before = h.evaluate_all(ob, OUTSIDE)
    h.select_keys(ob, GAP)
    assert h.run_inbetween(ob, model_path=tiny_model) == {"FINISHED"}
    after = h.evaluate_all(ob, OUTSIDE)
    for key, values in outside_before.items():
        np.testing.assert_array_equal(after[key], values, err_msg=str(key))  # bit for bit, sub-frames too
    free = bpy.types.Keyframe.bl_rna.properties["handle_left_type"].enum_items["FREE"].value
    for fc in written_curves(ob):
        keys = h.curve_keys(fc)
        old = before[(fc.data_path, fc.array_index)]
        a, b = (int(np.flatnonzero(keys["co"][:, 0] == f)[0]) for f in GAP)
        assert keys["handle_left_type"][a] == keys["handle_right_type"][b] == free
        np.testing.assert_array_equal(keys["handle_left"][a], old["handle_left"][1])   # outside handles kept
        np.testing.assert_array_equal(keys["handle_right"][b], old["handle_right"][2])


def test_curves_without_keys_at_the_gap_ends_are_split_exactly(addon, model, tiny_model):
    ob = h.import_bvh("walk.bvh")
    h.keep_keys(ob, KEYS, bezier=True)
    cb = h.channelbag(ob)
    for i in range(3):  # Head rotation keyed only at 1 and 100; the Spine has no rotation curves at all
        fc = cb.fcurves.find('pose.bones["Head"].rotation_euler', index=i)
        for kp in reversed(list(fc.keyframe_points)):
            if kp.co[0] in GAP:
                fc.keyframe_points.remove(kp)
        cb.fcurves.remove(cb.fcurves.find('pose.bones["Spine"].rotation_euler', index=i))
    spine_static = tuple(ob.pose.bones["Spine"].rotation_euler)
    outside_before = h.evaluate_all(ob, OUTSIDE)
    h.select_keys(ob, GAP)
    assert h.run_inbetween(ob, model_path=tiny_model) == {"FINISHED"}
    after = h.evaluate_all(ob, OUTSIDE)
    for key, values in outside_before.items():
        np.testing.assert_allclose(after[key], values, atol=2e-6, err_msg=str(key))
    for i in range(3):
        fc = cb.fcurves.find('pose.bones["Spine"].rotation_euler', index=i)
        assert fc is not None and fc.group.name == "Spine"
        x = [kp.co[0] for kp in fc.keyframe_points]
        assert x == [41.0, *INSIDE.tolist(), 81.0]
        assert fc.evaluate(0.0) == pytest.approx(spine_static[i])
        assert fc.evaluate(120.0) == pytest.approx(spine_static[i])
        assert len(cb.fcurves.find('pose.bones["Head"].rotation_euler', index=i).keyframe_points) == 2 + 2 + len(INSIDE)


def test_quaternion_keys_stay_in_the_neighbours_hemisphere(addon, model, tiny_model):
    ob = h.import_bvh("walk.bvh", rotate_mode="QUATERNION")
    h.keep_keys(ob, KEYS)
    cb = h.channelbag(ob)
    for i in range(4):  # store the end key of the hips with the opposite sign (the same rotation)
        fc = cb.fcurves.find('pose.bones["Hips"].rotation_quaternion', index=i)
        kp = next(k for k in fc.keyframe_points if k.co[0] == GAP[1])
        kp.co[1] = -kp.co[1]
        fc.update()
    h.select_keys(ob, GAP)
    assert h.run_inbetween(ob, model_path=tiny_model) == {"FINISHED"}
    path = 'pose.bones["Hips"].rotation_quaternion'
    q = np.stack([[kp.co[1] for kp in cb.fcurves.find(path, index=i).keyframe_points]
                  for i in range(4)], -1)[1:-1]  # keys 41 .. 81
    dots = np.sum(q[1:] * q[:-1], -1)
    assert dots[0] > 0 and dots[-1] > 0  # continuous with both neighbouring keys
    assert (dots < 0).sum() == 1  # the one unavoidable flip sits inside the gap


def test_euler_keys_a_full_turn_apart_unwind_over_the_gap(addon, model, tiny_model):
    ob = h.import_bvh("walk.bvh", rotate_mode="XYZ")
    h.keep_keys(ob, KEYS)
    cb = h.channelbag(ob)
    fc = cb.fcurves.find('pose.bones["Hips"].rotation_euler', index=2)
    kp = next(k for k in fc.keyframe_points if k.co[0] == GAP[1])
    kp.co[1] += 2 * math.pi
    fc.update()
    h.select_keys(ob, GAP)
    assert h.run_inbetween(ob, model_path=tiny_model) == {"FINISHED"}
    for i in range(3):
        z = np.array([kp.co[1] for kp in cb.fcurves.find('pose.bones["Hips"].rotation_euler', index=i).keyframe_points]
                     )[1:-1]
        assert np.abs(np.diff(z)).max() < math.pi / 4


def test_one_undo_step_restores_the_action(rig, model, tiny_model):
    # Operators called from Python in background mode push no undo step, so the steps are pushed below by hand;
    # what makes Blender push one around a click is the UNDO flag it registered for the operator.
    assert "UNDO" in bpy.ops.phasebetween.inbetween.bl_options
    name = rig.name
    h.select_keys(rig, GAP)
    selected = h.snapshot(rig)
    bpy.ops.ed.undo_push(message="before in-between")
    assert h.run_inbetween(rig, model_path=tiny_model) == {"FINISHED"}
    bpy.ops.ed.undo_push(message="after in-between")
    fc = h.channelbag(bpy.data.objects[name]).fcurves.find('pose.bones["Hips"].location', index=0)
    assert len(fc.keyframe_points) == len(KEYS) + len(INSIDE)
    bpy.ops.ed.undo()
    h.assert_same(h.snapshot(bpy.data.objects[name]), selected)
