"""Every refusal of the operator is an ERROR report + CANCELLED, and leaves the action exactly as it was."""
from __future__ import annotations

import sys

import bpy
import pytest

from tests.blender import addon_helpers as h

GAP = (41, 81)


@pytest.fixture()
def rig(addon):
    ob = h.import_bvh("walk.bvh")
    h.keep_keys(ob, (1, 41, 81, 100))
    h.select_keys(ob, GAP)
    return ob


def refuses(ob, match: str, **kwargs):
    """The operator raises Blender's report as RuntimeError; the action must be unchanged."""
    before = h.snapshot(ob) if ob is not None and ob.animation_data and ob.animation_data.action else None
    with pytest.raises(RuntimeError, match=match):
        h.run_inbetween(ob, **kwargs)
    if before is not None:
        h.assert_same(h.snapshot(ob), before)


def test_no_active_object(addon, tiny_model):
    bpy.ops.wm.read_homefile(use_empty=True)
    with bpy.context.temp_override(active_object=None, object=None):
        with pytest.raises(RuntimeError, match="Select an armature"):
            bpy.ops.phasebetween.inbetween(model_path=tiny_model)


def test_active_object_is_not_an_armature(rig, tiny_model):
    mesh = bpy.data.objects.new("Box", bpy.data.meshes.new("Box"))
    bpy.context.scene.collection.objects.link(mesh)
    before = h.snapshot(rig)
    with bpy.context.temp_override(active_object=mesh, object=mesh):
        with pytest.raises(RuntimeError, match="Select an armature.*'Box' \\(mesh\\)"):
            bpy.ops.phasebetween.inbetween(model_path=tiny_model)
    h.assert_same(h.snapshot(rig), before)


def test_armature_without_action(rig, tiny_model):
    rig.animation_data.action = None
    refuses(rig, "has no action", model_path=tiny_model)


def test_fewer_than_two_keys(rig, tiny_model):
    h.keep_keys(rig, (41,))
    refuses(rig, "has 1 keyframe", model_path=tiny_model)


def test_one_selected_key_only(rig, tiny_model):
    h.select_keys(rig, (41,))
    refuses(rig, "Only the keys at frame 41 are selected", model_path=tiny_model)


def test_selected_keys_closer_than_two_frames(addon, tiny_model):
    ob = h.import_bvh("walk.bvh")
    h.keep_keys(ob, (1, 41, 42, 100))
    h.select_keys(ob, (41, 42))
    refuses(ob, r"The selected keys \(frames 41-42\) hold no gap: .*less than 2 frames apart.*gaps: 1-41, 42-100",
            model_path=tiny_model)


def test_playhead_between_close_keys(addon, tiny_model):
    ob = h.import_bvh("walk.bvh")  # motion capture: a key on every frame
    h.keep_keys(ob, [f for f in range(1, 121) if not 40 < f < 100])
    h.select_keys(ob, ())
    bpy.context.scene.frame_set(20)
    refuses(ob, "Frame 20 lies between your keys at frames 20 and 21, less than 2 frames apart.*gaps: 40-100",
            model_path=tiny_model)


def test_no_gap_at_all(addon, tiny_model):
    ob = h.import_bvh("walk.bvh")
    h.select_keys(ob, range(1, 121))
    refuses(ob, r"The selected keys \(frames 1-120\) hold no gap.*the action has none", model_path=tiny_model)


@pytest.mark.parametrize("keep_hash,message", [(True, "is damaged: its weights do not match the hash"),
                                               (False, "gives implausible results on a standing pose")])
def test_bit_flipped_model(rig, tmp_path, keep_hash, message):
    from phasebetween_addon import runtime_bridge
    from tests.model_damage import bit_flipped_copy

    shipped = runtime_bridge.session.default_model_path()
    bad = bit_flipped_copy(shipped, tmp_path / "flipped.onnx", n_bytes=4000, keep_hash=keep_hash)
    runtime_bridge.forget_model()
    refuses(rig, message, model_path=str(bad))


def test_current_frame_outside_the_keys(rig, tiny_model):
    h.select_keys(rig, ())
    bpy.context.scene.frame_set(110)
    refuses(rig, "Frame 110 is not between two keyframes", model_path=tiny_model)


def test_gap_longer_than_the_model_supports(rig, model, tiny_model):
    render = bpy.context.scene.render
    render.fps_base = render.fps * model.max_gap_s * 1.01 / 40  # the 40-frame gap lasts 1.01 * max_gap_s
    refuses(rig, "the model supports at most", model_path=tiny_model)


def test_required_bones_unmapped(rig, tiny_model):
    rig.data.bones["Hand_L"].name = "Claw_L"
    refuses(rig, "no bone is mapped to .*Hand_L", model_path=tiny_model)


def test_axis_angle_bones(rig, tiny_model):
    rig.pose.bones["Spine"].rotation_mode = "AXIS_ANGLE"
    refuses(rig, "Axis-angle rotation is not supported: set the rotation mode of Spine", model_path=tiny_model)


def test_style_the_model_does_not_know(rig, model, tiny_model, monkeypatch):
    rig.phasebetween.style = "happy"  # chosen while another model was loaded
    monkeypatch.setattr(model, "styles", ("normal",))
    refuses(rig, "does not know style 'happy'", model_path=tiny_model)


def test_missing_model(rig, tmp_path):
    refuses(rig, "model file not found", model_path=str(tmp_path / "nope.onnx"))


def test_corrupt_model(rig, tmp_path):
    bad = tmp_path / "corrupt.onnx"
    bad.write_bytes(b"this is not an onnx file" * 100)
    refuses(rig, r"corrupt\.onnx is not a loadable ONNX model \(corrupt, truncated or not ONNX\)"
                 r".*Reinstall the extension", model_path=str(bad))


def test_onnxruntime_that_cannot_be_imported(rig, tiny_model, monkeypatch):
    from phasebetween_addon import runtime_bridge

    runtime_bridge.forget_model()
    monkeypatch.setitem(sys.modules, "onnxruntime", None)  # `import onnxruntime` now raises ImportError
    try:
        refuses(rig, "onnxruntime cannot be imported", model_path=tiny_model)
    finally:
        runtime_bridge.forget_model()


def test_locked_curves(rig, tiny_model):
    h.channelbag(rig).fcurves.find('pose.bones["Neck"].rotation_euler', index=0).lock = True
    refuses(rig, "Locked F-curves on Neck", model_path=tiny_model)


def test_edit_mode(rig, tiny_model):
    bpy.context.view_layer.objects.active = rig
    bpy.ops.object.mode_set(mode="EDIT")
    try:
        refuses(rig, "Leave Edit Mode", model_path=tiny_model)
    finally:
        bpy.ops.object.mode_set(mode="OBJECT")
