"""Helpers of the add-on tests: a BVH-imported rig with sparse keys, selection, snapshots, a spy on fill."""
from __future__ import annotations

import contextlib
from pathlib import Path

import bpy
import numpy as np

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
ATTRS = ("co", "handle_left", "handle_right", "handle_left_type", "handle_right_type", "interpolation",
         "easing", "type", "back", "amplitude", "period", "select_control_point")


def import_bvh(name: str = "walk.bvh", rotate_mode: str = "NATIVE"):
    """A fresh empty file with the fixture imported by Blender's BVH importer (21 joints + joint_Root)."""
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.import_anim.bvh(filepath=str(FIXTURES / name), global_scale=0.01, rotate_mode=rotate_mode,
                            update_scene_fps=True, update_scene_duration=True)
    return bpy.context.object


def channelbag(ob):
    ad = ob.animation_data
    return ad.action.layers[0].strips[0].channelbag(ad.action_slot)


def keep_keys(ob, frames, bezier: bool = False):
    """Delete every key not at ``frames``; optionally make the rest BEZIER with AUTO_CLAMPED handles."""
    keep = set(float(f) for f in frames)
    for fc in channelbag(ob).fcurves:
        kps = fc.keyframe_points
        for kp in reversed(list(kps)):
            if float(kp.co[0]) not in keep:
                kps.remove(kp, fast=True)
        if bezier:
            for kp in kps:
                kp.interpolation = "BEZIER"
                kp.handle_left_type = kp.handle_right_type = "AUTO_CLAMPED"
        fc.update()


def select_keys(ob, frames, bones=None):
    """Select the keys at ``frames`` (only on ``bones`` if given), deselect every other key."""
    want = set(float(f) for f in frames)
    for fc in channelbag(ob).fcurves:
        on_bone = bones is None or any(f'["{b}"]' in fc.data_path for b in bones)
        for kp in fc.keyframe_points:
            kp.select_control_point = on_bone and float(kp.co[0]) in want


def curve_keys(fc) -> dict:
    n = len(fc.keyframe_points)
    out = {}
    for a in ATTRS:
        width = 2 if a in ("co", "handle_left", "handle_right") else 1
        integer = a.endswith("type") or a in ("interpolation", "easing")
        dtype = bool if a.startswith("select") else (np.int32 if integer else np.float32)
        buf = np.empty(n * width, dtype)
        fc.keyframe_points.foreach_get(a, buf)
        out[a] = buf.reshape(n, width) if width == 2 else buf
    return out


def snapshot(ob) -> dict:
    """Every F-curve of the object's action with all key attributes (to assert 'nothing changed')."""
    return {(fc.data_path, fc.array_index): curve_keys(fc) for fc in channelbag(ob).fcurves}


def assert_same(a: dict, b: dict):
    assert a.keys() == b.keys()
    for key in a:
        for attr in ATTRS:
            np.testing.assert_array_equal(a[key][attr], b[key][attr], err_msg=f"{key} {attr}")


def evaluate_all(ob, frames) -> dict:
    return {(fc.data_path, fc.array_index): np.array([fc.evaluate(f) for f in frames]) for fc in channelbag(ob).fcurves}


def run_inbetween(ob, **kwargs):
    with bpy.context.temp_override(active_object=ob, object=ob):
        return bpy.ops.phasebetween.inbetween(**kwargs)


@contextlib.contextmanager
def spy_fill(model):
    """Records every fill call on the cached model: list of (requests, fps, results)."""
    calls = []
    original = model.fill

    def fill(requests, fps, progress=None):
        results = original(requests, fps, progress=progress)
        calls.append((list(requests), fps, results))
        return results

    model.fill = fill
    try:
        yield calls
    finally:
        model.fill = original


def blender_canonical(ob, frames):
    """Blender's own evaluation (frame_set + PoseBone.matrix) at frames -> canonical (local_rot, hips_pos)."""
    from phasebetween_addon import armature_io, rig_io

    rig = armature_io.describe_rig(ob)
    pose = rig_io.read_pose_matrices(ob, list(frames), rig.names)
    return rig_io.make_retargeter(ob, rig.rest_data).to_canonical(pose)
