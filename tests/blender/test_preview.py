"""In-between with preview on a copy of the action, then Accept (commit) or Reject (restore), saved files, undo."""
from __future__ import annotations

import types

import bpy
import pytest

from tests.blender import addon_helpers as h
from tests.blender.test_ui import Recorder

KEYS = (1, 41, 81, 100)
GAP = (41, 81)
SUFFIX = " [PhaseBetween preview]"


def fresh_rig():
    ob = h.import_bvh("walk.bvh")
    h.keep_keys(ob, KEYS)
    h.select_keys(ob, GAP)
    bpy.context.view_layer.objects.active = ob
    return ob


@pytest.fixture()
def reference(addon, model, tiny_model):
    """Every key a plain (non-preview) In-between writes on the fixture rig."""
    ob = fresh_rig()
    assert h.run_inbetween(ob, model_path=tiny_model) == {"FINISHED"}
    return h.snapshot(ob)


@pytest.fixture()
def rig(reference):
    return fresh_rig()


def action_snapshot(action, slot_identifier: str) -> dict:
    """Like h.snapshot, for an action that need not be assigned."""
    bag = action.layers[0].strips[0].channelbag(action.slots[slot_identifier])
    return {(fc.data_path, fc.array_index): h.curve_keys(fc) for fc in bag.fcurves}


def run(op: str, ob):
    with bpy.context.temp_override(active_object=ob, object=ob):
        return getattr(bpy.ops.phasebetween, op)()


def start_preview(ob, tiny_model):
    """Preview on ``ob``; returns (original action name, slot identifier, snapshot of the original before)."""
    name, slot = ob.animation_data.action.name, ob.animation_data.action_slot.identifier
    before = h.snapshot(ob)
    assert h.run_inbetween(ob, model_path=tiny_model, preview=True) == {"FINISHED"}
    return name, slot, before


def assert_previewing(ob, name, slot, before, reference):
    """The preview action, with the keys a plain run writes, is assigned; the original is untouched and kept."""
    ad = ob.animation_data
    assert ad.action.name == name + SUFFIX and ad.action_slot.identifier == slot
    h.assert_same(h.snapshot(ob), reference)
    original = bpy.data.actions[name]
    assert original.use_fake_user
    h.assert_same(action_snapshot(original, slot), before)
    assert ob.phasebetween_preview.source == original


def assert_ended(ob, name, slot):
    ad = ob.animation_data
    assert ad.action.name == name and ad.action_slot.identifier == slot
    assert name + SUFFIX not in bpy.data.actions
    assert not bpy.data.actions[name].use_fake_user  # the flag it had before the preview
    assert ob.phasebetween_preview.source is None and ob.phasebetween_preview.action is None


def test_accept_commits_exactly_what_a_plain_in_between_writes(rig, reference, tiny_model):
    name, slot, before = start_preview(rig, tiny_model)
    assert_previewing(rig, name, slot, before, reference)
    assert run("accept", rig) == {"FINISHED"}
    assert_ended(rig, name, slot)
    h.assert_same(h.snapshot(rig), reference)


def test_reject_restores_the_action_bit_for_bit(rig, reference, tiny_model):
    name, slot, before = start_preview(rig, tiny_model)
    assert_previewing(rig, name, slot, before, reference)
    assert run("reject", rig) == {"FINISHED"}
    assert_ended(rig, name, slot)
    h.assert_same(h.snapshot(rig), before)


def test_accept_and_reject_need_a_pending_preview(rig):
    for op in ("accept", "reject"):
        with bpy.context.temp_override(active_object=rig, object=rig):
            assert not getattr(bpy.ops.phasebetween, op).poll()
        with pytest.raises(RuntimeError, match="No PhaseBetween preview is pending"):
            run(op, rig)


def test_no_new_fill_while_a_preview_is_pending(rig, reference, tiny_model):
    name, slot, before = start_preview(rig, tiny_model)
    for preview in (False, True):
        with pytest.raises(RuntimeError, match="preview is pending.*Accept or Reject"):
            h.run_inbetween(rig, model_path=tiny_model, preview=preview)
        assert_previewing(rig, name, slot, before, reference)


def test_a_refused_preview_leaves_nothing_behind(rig, tiny_model):
    h.channelbag(rig).fcurves.find('pose.bones["Neck"].rotation_euler', index=0).lock = True
    name, slot = rig.animation_data.action.name, rig.animation_data.action_slot.identifier
    before, actions = h.snapshot(rig), set(bpy.data.actions.keys())
    with pytest.raises(RuntimeError, match="Locked F-curves"):
        h.run_inbetween(rig, model_path=tiny_model, preview=True)
    assert set(bpy.data.actions.keys()) == actions
    assert_ended(rig, name, slot)
    h.assert_same(h.snapshot(rig), before)


def test_panel_offers_accept_and_reject_only_while_previewing(rig, tiny_model):
    def operators():
        log = []
        bpy.types.PHASEBETWEEN_PT_main.draw(types.SimpleNamespace(layout=Recorder(log)), bpy.context)
        return [a[0] for n, a, kw in log if n == "operator"]

    assert operators()[:2] == ["phasebetween.inbetween", "phasebetween.inbetween"]  # In-between, Preview
    start_preview(rig, tiny_model)
    shown = operators()
    assert "phasebetween.accept" in shown and "phasebetween.reject" in shown and "phasebetween.inbetween" not in shown
    run("reject", rig)
    assert "phasebetween.accept" not in operators()


def test_saving_during_a_preview_loses_nothing(rig, reference, tiny_model, tmp_path):
    ob_name = rig.name
    name, slot, before = start_preview(rig, tiny_model)
    path = str(tmp_path / "previewing.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    for op, expected in (("accept", reference), ("reject", before)):
        bpy.ops.wm.open_mainfile(filepath=path)
        ob = bpy.data.objects[ob_name]
        assert_previewing(ob, name, slot, before, reference)
        assert run(op, ob) == {"FINISHED"}
        assert_ended(ob, name, slot)
        h.assert_same(h.snapshot(ob), expected)


def test_undo_after_accept_gives_back_the_preview_then_the_action(rig, reference, tiny_model):
    assert "UNDO" in bpy.ops.phasebetween.accept.bl_options and "UNDO" in bpy.ops.phasebetween.reject.bl_options
    ob_name = rig.name
    bpy.ops.ed.undo_push(message="before preview")
    name, slot, before = start_preview(rig, tiny_model)
    bpy.ops.ed.undo_push(message="preview")
    assert run("accept", rig) == {"FINISHED"}
    bpy.ops.ed.undo_push(message="accept")
    bpy.ops.ed.undo()
    assert_previewing(bpy.data.objects[ob_name], name, slot, before, reference)
    bpy.ops.ed.undo()
    ob = bpy.data.objects[ob_name]
    assert_ended(ob, name, slot)
    h.assert_same(h.snapshot(ob), before)
