"""The rig map in the add-on: stored on the armature, filled by Detect (any preset), edited per joint in the
Rig sub-panel (a bone search field per canonical joint, problems in red), and used by the In-between operator."""
from __future__ import annotations

import types

import bpy
import numpy as np
import pytest

from model_runtime import quat
from model_runtime.rigs import PRESETS, REQUIRED_JOINTS
from model_runtime.skeleton import SKELETON
from tests.blender import addon_helpers as h
from tests.blender import rig_builders as rb

P = rb.PREFIX


class Layout:
    """A stand-in for UILayout (cannot be built headless) that records calls and the ``alert`` flag."""

    def __init__(self, log, parent=None):
        object.__setattr__(self, "log", log)
        object.__setattr__(self, "parent", parent)
        object.__setattr__(self, "own_alert", False)

    def __setattr__(self, name, value):
        if name == "alert":
            object.__setattr__(self, "own_alert", bool(value))
        else:
            object.__setattr__(self, name, value)

    @property
    def red(self) -> bool:
        return self.own_alert or (self.parent is not None and self.parent.red)

    def __getattr__(self, name):
        def call(*args, **kwargs):
            self.log.append((self, name, args, kwargs))
            return Layout(self.log, self)
        return call


def draw_rig_panel(obj):
    """What the Rig panel shows: drawn, and drawn again once the detection it asked for is done (Blender does
    that right after the redraw; drawing itself never detects)."""
    from phasebetween_addon import panels

    log = []
    with bpy.context.temp_override(active_object=obj, object=obj):
        bpy.types.PHASEBETWEEN_PT_rig.draw(types.SimpleNamespace(layout=Layout(log)), bpy.context)
        if panels.run_pending():
            log.clear()
            bpy.types.PHASEBETWEEN_PT_rig.draw(types.SimpleNamespace(layout=Layout(log)), bpy.context)
    return log


def detect(obj, **kwargs):
    with bpy.context.temp_override(active_object=obj, object=obj):
        return bpy.ops.phasebetween.detect_rig(**kwargs)


def joint_item(obj, joint):
    return next(it for it in obj.data.phasebetween_rig.joints if it.joint == joint)


@pytest.fixture()
def mixamo(addon):
    return rb.keyed_mixamo()


def test_rig_map_properties(addon):
    store = bpy.types.Armature.bl_rna.properties["phasebetween_rig"]
    assert store.type == "POINTER"
    props = store.fixed_type.properties
    assert (props["preset"].type, props["joints"].type) == ("STRING", "COLLECTION")
    item = props["joints"].fixed_type.properties
    assert (item["joint"].type, item["bone"].type) == ("STRING", "STRING")
    op = bpy.ops.phasebetween.detect_rig.get_rna_type().properties["preset"]
    assert [e.identifier for e in op.enum_items] == ["AUTO"] + [p.name for p in PRESETS]
    assert op.default == "AUTO"


def test_detect_fills_and_stores_the_map(mixamo):
    assert mixamo.data.phasebetween_rig.preset == ""
    log = draw_rig_panel(mixamo)                                      # not stored yet: detected, no fields
    assert not [c for c in log if c[1] == "prop_search"]
    assert any("Auto-detected: mixamo" in c[3].get("text", "") for c in log if c[1] == "label")
    assert detect(mixamo) == {"FINISHED"}
    store = mixamo.data.phasebetween_rig
    assert store.preset == "mixamo"
    assert [it.joint for it in store.joints] == list(SKELETON.names)
    assert joint_item(mixamo, "Chest").bone == P + "Spine2" and joint_item(mixamo, "Hand_L").bone == P + "LeftHand"
    assert all(it.bone in mixamo.data.bones for it in store.joints)


def test_panel_lists_every_joint_with_a_bone_search(mixamo):
    detect(mixamo)
    log = draw_rig_panel(mixamo)
    searches = [c for c in log if c[1] == "prop_search"]
    assert len(searches) == SKELETON.n_joints
    for (_lay, _n, args, kwargs), joint in zip(searches, SKELETON.names, strict=False):
        item, prop, owner, collection = args
        assert (item.joint, prop, collection) == (joint, "bone", "bones") and owner == mixamo.data
        assert joint in kwargs["text"] and (("optional" in kwargs["text"]) == (joint not in REQUIRED_JOINTS))
    assert not any(lay.red for lay, *_ in searches)
    ops = [c[2][0] for c in log if c[1] in ("operator", "operator_menu_enum")]
    assert ops == ["phasebetween.detect_rig", "phasebetween.detect_rig"]
    assert ("phasebetween.detect_rig", "preset") in [c[2] for c in log if c[1] == "operator_menu_enum"]


def test_missing_required_joints_are_red_and_refused(mixamo, tiny_model):
    detect(mixamo)
    for joint in ("UpperArm_L", "Foot_R"):
        joint_item(mixamo, joint).bone = ""                          # what clearing the field in the panel does
    assert mixamo.data.phasebetween_rig.preset == "custom"
    log = draw_rig_panel(mixamo)
    red = {c[2][0].joint for c in log if c[1] == "prop_search" and c[0].red}
    assert red == {"UpperArm_L", "Foot_R"}
    red_text = " ".join(c[3].get("text", "") for c in log if c[1] == "label" and c[0].red)
    assert "UpperArm_L, Foot_R" in red_text
    before = h.snapshot(mixamo)
    with pytest.raises(RuntimeError, match="no bone is mapped to UpperArm_L, Foot_R.*PhaseBetween panel"):
        h.run_inbetween(mixamo, model_path=tiny_model)
    h.assert_same(h.snapshot(mixamo), before)
    joint_item(mixamo, "Toes_L").bone = ""                           # optional joints may be empty
    joint_item(mixamo, "UpperArm_L").bone = P + "LeftArm"
    joint_item(mixamo, "Foot_R").bone = P + "RightFoot"
    assert not [c for c in draw_rig_panel(mixamo) if c[1] == "prop_search" and c[0].red]
    assert h.run_inbetween(mixamo, model_path=tiny_model) == {"FINISHED"}


def test_a_bone_that_does_not_exist_is_red_and_refused(mixamo, tiny_model):
    detect(mixamo)
    joint_item(mixamo, "Head").bone = P + "Hed"
    log = draw_rig_panel(mixamo)
    assert [c[2][0].joint for c in log if c[1] == "prop_search" and c[0].red] == ["Head"]
    assert any("no bone named 'mixamorig:Hed'" in c[3].get("text", "") for c in log if c[1] == "label" and c[0].red)
    before = h.snapshot(mixamo)
    with pytest.raises(RuntimeError, match="does not have.*mixamorig:Hed"):
        h.run_inbetween(mixamo, model_path=tiny_model)
    h.assert_same(h.snapshot(mixamo), before)


def test_detect_with_a_preset_that_does_not_fit_warns(mixamo):
    assert detect(mixamo, preset="rigify_meta") == {"FINISHED"}   # stored, with a warning report
    store = mixamo.data.phasebetween_rig
    missing = [j for j in REQUIRED_JOINTS if not joint_item(mixamo, j).bone]
    assert store.preset == "rigify_meta" and len(missing) >= 10
    log = draw_rig_panel(mixamo)
    red_text = " ".join(c[3].get("text", "") for c in log if c[1] == "label" and c[0].red)
    assert all(j in red_text for j in missing)
    assert {c[2][0].joint for c in log if c[1] == "prop_search" and c[0].red} == set(missing)
    assert detect(mixamo, preset="AUTO") == {"FINISHED"} and store.preset == "mixamo"
    box = bpy.data.objects.new("Box", bpy.data.meshes.new("Box"))
    with pytest.raises(RuntimeError, match="armature"):
        detect(box)


def test_edited_joint_changes_what_the_operator_writes(mixamo, model, tiny_model):
    """Chest played by Spine1 instead of Spine2: Spine1 gets the generated keys, Spine2 keeps its curves.

    Spine1 was an unmapped bone with secondary keys inside the gap; once it plays a joint, those are the user's
    keys on a mapped bone and would split the gap, so the animator clears them first (as here)."""
    detect(mixamo)
    joint_item(mixamo, "Chest").bone = P + "Spine1"
    for fc in h.channelbag(mixamo).fcurves:
        if fc.data_path.startswith(f'pose.bones["{P}Spine1"]'):
            while any(rb.KEY_A < k.co.x < rb.KEY_B for k in fc.keyframe_points):
                fc.keyframe_points.remove(next(k for k in fc.keyframe_points if rb.KEY_A < k.co.x < rb.KEY_B))
    before = h.snapshot(mixamo)

    def rotation_curves(bone):
        return [k for k in before if k[0] == f'pose.bones["{P}{bone}"].rotation_quaternion']

    with h.spy_fill(model) as calls:
        assert h.run_inbetween(mixamo, model_path=tiny_model) == {"FINISHED"}
    after = h.snapshot(mixamo)
    for key in rotation_curves("Spine2"):
        h.assert_same({key: after[key]}, {key: before[key]})
    inside = np.arange(rb.KEY_A + 1, rb.KEY_B)
    for key in rotation_curves("Spine1"):
        x = after[key]["co"][:, 0]
        np.testing.assert_array_equal(x, np.concatenate([[rb.KEY_A], inside, [rb.KEY_B]]))
    # Blender's pose, read with the edited map, is the runtime's motion
    (_request,), fps, (result,) = calls[0]
    local, hips = h.blender_canonical(mixamo, rb.KEY_A + np.asarray(result.times_s) * fps)
    assert quat.angle_between(local, result.local_rot).max() < 2e-4
    assert np.abs(hips - result.hips_pos).max() < 1e-4
