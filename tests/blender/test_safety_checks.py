"""What cannot be done safely is refused before anything changes; what the rig overrides is warned about.

Linked rigs and actions come from a real library file (saved, then linked or overridden), and the
batch bake is run as a real subprocess on a file that links them.
"""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import bpy
import numpy as np
import pytest

from phasebetween_addon import rig_io
from tests.blender import addon_helpers as h
from tests.blender.test_inbetween_operator import assert_pose_matches_runtime

REPO = Path(__file__).resolve().parents[2]
KEYS = (1, 41, 81, 100)
GAP = (41, 81)
LIBRARY = "character.blend"


def keyed_rig():
    """A fresh file with the walk rig keyed at KEYS and the keys of GAP selected."""
    ob = h.import_bvh("walk.bvh")
    h.keep_keys(ob, KEYS)
    h.select_keys(ob, GAP)
    return ob


@pytest.fixture()
def rig(addon):
    return keyed_rig()


@pytest.fixture()
def library(addon, tmp_path) -> tuple[Path, str]:
    """A library .blend holding the keyed rig, and the rig's name."""
    ob = keyed_rig()
    path = tmp_path / LIBRARY
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path, ob.name


def bake(*args):
    return subprocess.run([sys.executable, str(REPO / "tools" / "bake.py"), "--", *map(str, args)],
                          capture_output=True, text=True, timeout=300, cwd=REPO)


def refuses(ob, match: str, tiny_model: str):
    """ERROR + CANCELLED with a message matching ``match``; every F-curve's keys bit-identical."""
    before = h.snapshot(ob)
    with pytest.raises(RuntimeError, match=match):
        h.run_inbetween(ob, model_path=tiny_model)
    h.assert_same(h.snapshot(ob), before)


def fills_and_undoes(name: str, tiny_model: str):
    """The operator fills the local object ``name``; one undo brings the action back bit for bit."""
    ob = bpy.data.objects[name, None]
    bpy.context.scene.frame_set(60)
    before = h.snapshot(ob)
    bpy.ops.ed.undo_push(message="before in-between")
    assert h.run_inbetween(ob, model_path=tiny_model) == {"FINISHED"}
    bpy.ops.ed.undo_push(message="after in-between")
    after = h.snapshot(bpy.data.objects[name, None])
    hips = after[('pose.bones["Hips"].location', 1)]["co"]
    assert len(hips) == len(KEYS) + GAP[1] - GAP[0] - 1 and np.isfinite(hips).all()
    bpy.ops.ed.undo()
    h.assert_same(h.snapshot(bpy.data.objects[name, None]), before)


# ------------------------------------------------------------------ linked and overridden rigs
def _linked(path: Path, name: str):
    """A new empty file with the rig linked from ``path`` into its scene."""
    bpy.ops.wm.read_homefile(use_empty=True)
    with bpy.data.libraries.load(str(path), link=True) as (_src, dst):
        dst.objects = [name]
    ob = dst.objects[0]
    bpy.context.scene.collection.objects.link(ob)
    bpy.context.scene.frame_set(60)
    assert ob.library is not None and ob.animation_data.action.library is not None
    return ob


def _select_only(ob):
    bpy.context.view_layer.objects.active = ob
    for other in bpy.context.view_layer.objects:
        other.select_set(other == ob)


def linked_object(path, name):
    return _linked(path, name)


def system_override(path, name):
    ob = _linked(path, name)
    override = ob.override_hierarchy_create(bpy.context.scene, bpy.context.view_layer, do_fully_editable=False)
    assert override.override_library.is_system_override
    return override


def editable_override(path, name):
    """Object > Library Override > Make: an editable override whose action stays linked."""
    ob = _linked(path, name)
    _select_only(ob)
    assert bpy.ops.object.make_override_library() == {"FINISHED"}
    override = bpy.data.objects[name, None]
    assert not override.override_library.is_system_override and override.animation_data.action.library is not None
    return override


def local_object_linked_action(path, name):
    """A local copy of the linked rig: its own object, the library's action."""
    ob = _linked(path, name).copy()
    bpy.context.scene.collection.objects.link(ob)
    assert ob.library is None and ob.animation_data.action.library is not None
    return ob


LINKED_CASES = {
    "linked object": (linked_object, f"Armature 'walk' is linked from library '{LIBRARY}'.*Make Local"),
    "system override": (system_override, r"non-editable library override: .* \(Object > Library Override > Make\)"),
    "editable override": (editable_override, f"Action 'walk' of armature 'walk' is linked from library '{LIBRARY}'"),
    "local object": (local_object_linked_action, "Action 'walk' .* linked .*make the action local"),
}


@pytest.mark.parametrize("case", LINKED_CASES)
def test_linked_rigs_and_actions_are_refused_untouched(library, tiny_model, case):
    make, message = LINKED_CASES[case]
    ob = make(*library)
    refuses(ob, message, tiny_model)


@pytest.mark.parametrize("case", ("linked object", "editable override"))
def test_the_advised_make_local_makes_it_work(library, tiny_model, case):
    ob = LINKED_CASES[case][0](*library)
    name = ob.name
    _select_only(ob)
    assert bpy.ops.object.make_local(type="SELECT_OBDATA") == {"FINISHED"}
    local = bpy.data.objects[name, None]
    assert local.library is None and local.animation_data.action.library is None
    fills_and_undoes(name, tiny_model)


def test_the_advised_override_make_turns_a_system_override_editable(library, tiny_model):
    """Object > Library Override > Make on the system override: editable now; its linked action is refused next."""
    ob = system_override(*library)
    _select_only(ob)
    assert bpy.ops.object.make_override_library() == {"FINISHED"}
    assert not ob.override_library.is_system_override
    refuses(ob, LINKED_CASES["editable override"][1], tiny_model)


def test_linked_armature_data_alone_is_fine(library, tiny_model):
    """Make Local > Selected Objects keeps the armature linked: the fill only reads its rest pose."""
    ob = linked_object(*library)
    _select_only(ob)
    assert bpy.ops.object.make_local(type="SELECT_OBJECT") == {"FINISHED"}
    local = bpy.data.objects[ob.name, None]
    assert local.data.library is not None and local.animation_data.action.library is None
    fills_and_undoes(local.name, tiny_model)


def test_detect_rig_refuses_to_store_a_map_on_linked_armature_data(library, tiny_model):
    """The map would only live in memory: refused; the in-between still runs with the auto-detected rig."""
    ob = editable_override(*library)
    name = ob.name
    with bpy.context.temp_override(active_object=ob, object=ob):
        with pytest.raises(RuntimeError, match="Armature data 'walk' is linked from library .*lost on reload"):
            bpy.ops.phasebetween.detect_rig()
    assert not ob.data.phasebetween_rig.preset
    _select_only(ob)
    assert bpy.ops.object.make_local(type="SELECT_OBJECT") == {"FINISHED"}   # the action, not the data
    fills_and_undoes(name, tiny_model)


@pytest.mark.parametrize("case", ("linked object", "editable override"))
def test_bake_cli_refuses_linked_rigs(library, tiny_model, tmp_path, case):
    ob = LINKED_CASES[case][0](*library)
    name, before = ob.name, h.snapshot(ob)
    shot = tmp_path / "shot.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(shot))
    out = tmp_path / "baked.blend"
    proc = bake("--input", shot, "--object", name, "--model", tiny_model, "--output", out)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    assert f"linked from library '{LIBRARY}'" in proc.stderr and "make" in proc.stderr.lower()
    assert not out.exists()
    bpy.ops.wm.open_mainfile(filepath=str(library[0]))   # the library itself: untouched
    h.assert_same(h.snapshot(bpy.data.objects[name]), before)


# ------------------------------------------------------------------ scale
def test_non_uniform_object_scale_is_refused(rig, tiny_model):
    rig.scale = (1.0, 2.0, 0.5)
    refuses(rig, r"scaled non-uniformly .*own scale \(1, 2, 0.5\).*Ctrl\+A > Scale", tiny_model)


def test_non_uniform_scale_from_a_parent_is_refused(rig, tiny_model):
    stage = bpy.data.objects.new("Stage", None)
    bpy.context.scene.collection.objects.link(stage)
    stage.rotation_euler = (0.0, 0.4, 0.7)
    stage.scale = (1.0, 1.0, 3.0)   # with the rotation: a sheared world matrix for the child
    rig.parent = stage
    refuses(rig, r"scaled non-uniformly .*parent 'Stage'.*same scale on all axes", tiny_model)


def _world_hips(ob, frames) -> np.ndarray:
    """(F, 3) world position of the Hips head as Blender evaluates it."""
    pose = rig_io.read_pose_matrices(ob, frames, ["Hips"])[:, 0]
    world = np.array(ob.matrix_world, dtype=np.float64)
    return pose[:, :3, 3] @ world[:3, :3].T + world[:3, 3]


def test_uniform_scale_from_a_parent_scales_the_motion(addon, model, tiny_model):
    """Scale 2 (from a parent) gives the same in-between, twice as large in world space."""
    frames = np.arange(GAP[0], GAP[1] + 1, dtype=np.float64)
    results, world = [], []
    for scale in (1.0, 2.0):
        ob = keyed_rig()
        stage = bpy.data.objects.new("Stage", None)
        bpy.context.scene.collection.objects.link(stage)
        stage.scale = (scale,) * 3
        ob.parent = stage
        with h.spy_fill(model) as calls:
            assert h.run_inbetween(ob, model_path=tiny_model) == {"FINISHED"}
        assert_pose_matches_runtime(ob, calls)
        results.append(calls[-1][2][0])
        world.append(_world_hips(ob, frames))
    np.testing.assert_allclose(results[1].hips_pos, results[0].hips_pos, atol=1e-5)
    assert np.isfinite(world[1]).all()
    np.testing.assert_allclose(world[1], 2.0 * world[0], atol=1e-4)


# ------------------------------------------------------------------ NLA
def _push_to_nla(ob):
    """Move the active action into an NLA strip (what Push Down does) -> the strip."""
    ad = ob.animation_data
    action, slot = ad.action, ad.action_slot
    strip = ad.nla_tracks.new().strips.new("walk strip", 1, action)
    if hasattr(strip, "action_slot"):
        strip.action_slot = slot
    ad.action = None
    return strip


def _action_snapshot(action) -> dict:
    """Like addon_helpers.snapshot, for an action no object has assigned (its first slot)."""
    bag = action.layers[0].strips[0].channelbag(action.slots[0])
    return {(fc.data_path, fc.array_index): h.curve_keys(fc) for fc in bag.fcurves}


def test_action_only_in_the_nla_says_so(rig, tiny_model):
    strip = _push_to_nla(rig)
    before = _action_snapshot(strip.action)
    with pytest.raises(RuntimeError, match=r"no active action: its animation is in NLA strips \('walk strip'.*Tab"):
        h.run_inbetween(rig, model_path=tiny_model)
    h.assert_same(_action_snapshot(strip.action), before)


def _tweak(ob, start: float | None = None):
    """Push the action into a strip (moved to frame ``start`` if given) and tweak it, as Tab in the NLA editor."""
    strip = _push_to_nla(ob)
    if start is not None:
        strip.frame_start_ui = start
    ad = ob.animation_data
    ad.nla_tracks.active = ad.nla_tracks[0]
    strip.select = True
    ad.use_tweak_mode = True
    assert ad.action is not None


def test_tweaking_the_strip_as_advised_makes_it_work(rig, tiny_model, capfd):
    _tweak(rig)
    capfd.readouterr()
    fills_and_undoes(rig.name, tiny_model)
    out, err = capfd.readouterr()
    assert "NLA strip that moves" not in out + err


def test_tweaking_a_moved_strip_warns_about_its_time(rig, tiny_model, capfd):
    _tweak(rig, start=11.0)   # the strip plays the action 10 frames later
    assert rig.animation_data.nla_tweak_strip_time_to_scene(41.0) == pytest.approx(51.0)
    capfd.readouterr()
    assert h.run_inbetween(rig, model_path=tiny_model) == {"FINISHED"}
    out, err = capfd.readouterr()
    assert "is tweaked in an NLA strip that moves or scales its time" in out + err


def test_action_without_a_slot_says_so(rig, tiny_model):
    rig.animation_data.action_slot = None
    before = _action_snapshot(rig.animation_data.action)
    with pytest.raises(RuntimeError, match="Action 'walk' has no keys for armature 'walk' .*pick the slot"):
        h.run_inbetween(rig, model_path=tiny_model)
    h.assert_same(_action_snapshot(rig.animation_data.action), before)


def test_armature_without_any_animation_still_says_no_action(rig, tiny_model):
    rig.animation_data.action = None
    with pytest.raises(RuntimeError, match="has no action: key at least two poses"):
        h.run_inbetween(rig, model_path=tiny_model)


# ------------------------------------------------------------------ constraints and drivers
def add_overrides(ob):
    """IK (chain 2) on LowerLeg_L, Child Of on Hand_R, Copy Rotation on Foot_R, a driver on Head; muted /
    zero-influence ones on Spine and Neck, which must not be reported."""
    target = bpy.data.objects.new("Target", None)
    bpy.context.scene.collection.objects.link(target)
    target.location = (0.3, -0.2, 0.4)
    pb = ob.pose.bones
    ik = pb["LowerLeg_L"].constraints.new("IK")
    ik.target, ik.chain_count = target, 2
    pb["Hand_R"].constraints.new("CHILD_OF").target = target
    pb["Foot_R"].constraints.new("COPY_ROTATION").target = target
    muted = pb["Spine"].constraints.new("COPY_ROTATION")
    muted.target, muted.mute = target, True
    weightless = pb["Neck"].constraints.new("COPY_TRANSFORMS")
    weightless.target, weightless.influence = target, 0.0
    driver = pb["Head"].driver_add("rotation_euler", 0).driver
    driver.type, driver.expression = "SCRIPTED", "0.25"
    bpy.context.view_layer.update()


WARNED = ("LowerLeg_L (Inverse Kinematics)", "UpperLeg_L (Inverse Kinematics on LowerLeg_L)", "Hand_R (Child Of)",
          "Foot_R (Copy Rotation)", "Head (driver on rotation_euler)")


def assert_warning(text: str):
    line = next((ln for ln in text.splitlines() if "Constraints or drivers override" in ln), None)
    assert line is not None, text
    for part in WARNED:
        assert part in line
    for quiet in ("Spine", "Neck", "Hand_L"):
        assert quiet not in line


def test_constraints_and_drivers_on_mapped_bones_warn(rig, tiny_model, capfd):
    add_overrides(rig)
    name = rig.name
    before = h.snapshot(rig)
    bpy.ops.ed.undo_push(message="before in-between")
    capfd.readouterr()
    assert h.run_inbetween(rig, model_path=tiny_model) == {"FINISHED"}
    out, err = capfd.readouterr()
    assert_warning(out + err)
    bpy.ops.ed.undo_push(message="after in-between")
    after = h.snapshot(bpy.data.objects[name])
    for key, keys in after.items():
        assert np.isfinite(keys["co"]).all(), key
    assert len(after[('pose.bones["Hips"].location', 1)]["co"]) == len(KEYS) + GAP[1] - GAP[0] - 1
    bpy.ops.ed.undo()
    h.assert_same(h.snapshot(bpy.data.objects[name]), before)


def test_no_warning_without_active_constraints(rig, tiny_model, capfd):
    pb = rig.pose.bones["Hand_R"]
    pb.constraints.new("CHILD_OF").mute = True
    capfd.readouterr()
    assert h.run_inbetween(rig, model_path=tiny_model) == {"FINISHED"}
    out, err = capfd.readouterr()
    assert "Constraints or drivers override" not in out + err


def test_bake_cli_prints_the_constraint_warning(rig, tiny_model, tmp_path):
    add_overrides(rig)
    shot, out = tmp_path / "shot.blend", tmp_path / "baked.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(shot))
    proc = bake("--input", shot, "--object", rig.name, "--model", tiny_model, "--output", out)
    assert proc.returncode == 0, proc.stderr
    assert "bake.py: warning: Constraints or drivers override" in proc.stderr
    assert_warning(proc.stderr)
    assert out.exists()
