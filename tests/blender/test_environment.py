"""The Blender tier runs where it says: the right bpy, Blender's numpy, onnxruntime and model_runtime beside it."""
from __future__ import annotations

import os

import bpy
import mathutils
import numpy as np


def test_blender_version_is_the_one_this_tier_expects():
    assert bpy.app.version >= (4, 5, 0)
    expected = os.environ.get("PHASEBETWEEN_EXPECT_BLENDER")  # set by tools/run_tests.py
    if expected:
        assert "%d.%d" % bpy.app.version[:2] == expected


def test_runtime_stack_imports_next_to_bpy():
    import onnxruntime

    from model_runtime import skeleton

    assert int(np.__version__.split(".")[0]) < 2  # Blender's numpy 1.x, not a bundled numpy 2
    assert "CPUExecutionProvider" in onnxruntime.get_available_providers()
    assert skeleton.SKELETON.names[0] == "Hips"


def test_runtime_quaternions_agree_with_mathutils():
    """model_runtime.quat is w-first like mathutils.Quaternion and rotates vectors the same way."""
    from model_runtime import quat

    rng = np.random.default_rng(0)
    q = quat.normalize(rng.normal(size=(8, 4)))
    v = rng.normal(size=(8, 3))
    ours = quat.rotate(q, v)
    theirs = np.array([tuple(mathutils.Quaternion(qi) @ mathutils.Vector(vi)) for qi, vi in zip(q, v, strict=False)])
    np.testing.assert_allclose(ours, theirs, atol=1e-5)


def test_headless_scene_is_usable():
    bpy.ops.wm.read_homefile(use_empty=True)
    ob = bpy.data.objects.new("rig", bpy.data.armatures.new("rig"))
    bpy.context.scene.collection.objects.link(ob)
    assert [o.type for o in bpy.context.scene.objects] == ["ARMATURE"]
