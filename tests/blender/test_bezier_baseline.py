"""The Bezier-ease baseline reproduces what Blender shows between two default keys (real bpy)."""
from __future__ import annotations

import numpy as np
import pytest

from evaluation import baselines
from model_runtime import quat
from model_runtime.skeleton import SKELETON

bpy = pytest.importorskip("bpy")

BONES = ("root", "mid", "tip")
START = 10


@pytest.fixture()
def rig():
    bpy.ops.wm.read_factory_settings(use_empty=True)
    arm = bpy.data.armatures.new("BezRig")
    ob = bpy.data.objects.new("BezRig", arm)
    bpy.context.scene.collection.objects.link(ob)
    bpy.context.view_layer.objects.active = ob
    bpy.ops.object.mode_set(mode="EDIT")
    parent = None
    for i, name in enumerate(BONES):
        b = arm.edit_bones.new(name)
        b.head, b.tail = (0.0, 0.0, float(i)), (0.0, 0.0, float(i + 1))
        b.parent = parent
        parent = b
    bpy.ops.object.mode_set(mode="POSE")
    for pb in ob.pose.bones:
        pb.rotation_mode = "QUATERNION"
    yield ob
    bpy.ops.object.mode_set(mode="OBJECT")


def key_two_poses(ob, gap, q0, q1, p0, p1):
    """Keys rotation_quaternion and location of every bone at START and START + gap (default settings)."""
    for frame, q, p in ((START, q0, p0), (START + gap, q1, p1)):
        for i, pb in enumerate(ob.pose.bones):
            pb.rotation_quaternion = q[i].tolist()
            pb.location = p[i].tolist()
            pb.keyframe_insert("rotation_quaternion", frame=frame)
            pb.keyframe_insert("location", frame=frame)
    ad = ob.animation_data
    return ad.action.layers[0].strips[0].channelbag(ad.action_slot)


def curve_values(cb, ob, gap):
    """(N, bones, 4) quaternion and (N, bones, 3) location F-curve values at the in-between frames."""
    frames = range(START + 1, START + gap)
    rot = np.zeros((gap - 1, len(BONES), 4))
    loc = np.zeros((gap - 1, len(BONES), 3))
    for b, pb in enumerate(ob.pose.bones):
        for c in range(4):
            fc = cb.fcurves.find(f'pose.bones["{pb.name}"].rotation_quaternion', index=c)
            rot[:, b, c] = [fc.evaluate(f) for f in frames]
        for c in range(3):
            fc = cb.fcurves.find(f'pose.bones["{pb.name}"].location', index=c)
            loc[:, b, c] = [fc.evaluate(f) for f in frames]
    return rot, loc


def random_keys(rng, same_hemisphere=True):
    q0 = quat.normalize(rng.normal(size=(len(BONES), 4)))
    q1 = quat.normalize(rng.normal(size=(len(BONES), 4)))
    dot = np.sum(q0 * q1, -1, keepdims=True)
    q1 = np.where((dot < 0) == same_hemisphere, -q1, q1)
    return q0, q1, rng.uniform(-1, 1, (len(BONES), 3)), rng.uniform(-1, 1, (len(BONES), 3))


def full_pose(q):
    """Blender bones' quaternions in the first joints of a canonical (J, 4) pose."""
    pose = quat.identity((SKELETON.n_joints,))
    pose[: len(q)] = q
    return pose


@pytest.mark.parametrize("gap", [2, 9, 31])
def test_default_two_key_bezier_matches_fcurves(rig, gap):
    q0, q1, p0, p1 = random_keys(np.random.default_rng(gap))
    cb = key_two_poses(rig, gap, q0, q1, p0, p1)
    for fc in cb.fcurves:
        assert [k.interpolation for k in fc.keyframe_points] == ["BEZIER", "BEZIER"]
        assert [k.handle_right_type for k in fc.keyframe_points] == ["AUTO_CLAMPED", "AUTO_CLAMPED"]
    rot, loc = curve_values(cb, rig, gap)
    np.testing.assert_allclose(baselines.bezier_ease_channels(q0, q1, gap - 1), rot, atol=1e-5)
    np.testing.assert_allclose(baselines.bezier_ease_channels(p0, p1, gap - 1), loc, atol=1e-5)
    # the pose Blender applies is the normalised channel values
    ours, _ = baselines.interpolate_bezier_ease(full_pose(q0), p0[0], full_pose(q1), p1[0], gap - 1)
    for i, frame in enumerate(range(START + 1, START + gap)):
        bpy.context.scene.frame_set(frame)
        for b, pb in enumerate(rig.pose.bones):
            applied = np.array(pb.matrix_basis.to_quaternion())
            applied *= np.sign(np.dot(applied, ours[i, b]))
            np.testing.assert_allclose(applied, ours[i, b], atol=1e-5)
            np.testing.assert_allclose(np.array(pb.matrix_basis.translation), loc[i, b], atol=1e-5)


def test_bezier_without_auto_smoothing_matches_fcurves(rig):
    gap = 13
    q0, q1, p0, p1 = random_keys(np.random.default_rng(7))
    cb = key_two_poses(rig, gap, q0, q1, p0, p1)
    for fc in cb.fcurves:
        fc.auto_smoothing = "NONE"
        fc.update()
        handle = (fc.keyframe_points[0].handle_right[0] - START) / gap
        assert handle == pytest.approx(baselines.BLENDER_HANDLE_NO_SMOOTHING, abs=1e-5)
    rot, loc = curve_values(cb, rig, gap)
    h = baselines.BLENDER_HANDLE_NO_SMOOTHING
    np.testing.assert_allclose(baselines.bezier_ease_channels(q0, q1, gap - 1, h), rot, atol=1e-5)
    np.testing.assert_allclose(baselines.bezier_ease_channels(p0, p1, gap - 1, h), loc, atol=1e-5)
    assert not np.allclose(baselines.bezier_ease_channels(p0, p1, gap - 1), loc, atol=1e-3)


def test_opposite_hemisphere_keys_follow_the_stored_signs(rig):
    gap = 8
    q0, q1, p0, p1 = random_keys(np.random.default_rng(11), same_hemisphere=False)
    cb = key_two_poses(rig, gap, q0, q1, p0, p1)
    rot, _ = curve_values(cb, rig, gap)
    literal, _ = baselines.interpolate_bezier_ease(full_pose(q0), p0[0], full_pose(q1), p1[0], gap - 1,
                                                   match_hemisphere=False)
    np.testing.assert_allclose(literal[:, : len(BONES)], quat.normalize(rot), atol=1e-5)
    shortest, _ = baselines.interpolate_bezier_ease(full_pose(q0), p0[0], full_pose(q1), p1[0], gap - 1)
    assert np.max(np.abs(shortest[:, : len(BONES)] - quat.normalize(rot))) > 0.05
