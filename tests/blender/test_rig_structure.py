"""Detect Rig by structure in Blender: the Mixamo-style test rig (with a root, IK targets, knee poles, a tail
and eyes added to its fingers, twist bone and props) and the Rigify meta-rig, renamed the ways no preset
lists; every joint must get the bone the name preset gave before the renaming."""
from __future__ import annotations

import math

import bpy
import numpy as np
import pytest

from tests.blender import addon_helpers as h
from tests.blender import rig_builders as rb
from tests.runtime.humanoid_rigs import NAMINGS

RENAMINGS = ("b_lr", "daz_genesis", "vroid", "japanese", "numbered")


def _extras(bones):
    """Mixamo bones + a root above the hips, foot IK targets and knee poles under it, a tail, eyes."""
    P = rb.PREFIX
    at = {n: np.array(hd) for n, _p, hd, _t in bones}
    out = [(n, P + "root" if n == P + "Hips" else p, hd, t) for n, p, hd, t in bones]
    out.insert(0, (P + "root", None, (0.0, 0.0, 0.0), (0.0, 0.3, 0.0)))
    for s in ("Left", "Right"):
        foot, knee = at[f"{P}{s}Foot"], at[f"{P}{s}Leg"]
        out.append((f"{P}{s}FootIK", P + "root", tuple(foot), tuple(foot + [0, -0.12, 0])))
        out.append((f"{P}{s}KneePole", P + "root", tuple(knee + [0, -0.5, 0]), tuple(knee + [0, -0.6, 0])))
        x = 0.03 if s == "Left" else -0.03
        out.append((f"{P}{s}Eye", P + "Head", (x, -0.09, 1.66), (x, -0.12, 1.66)))
    parent, p = P + "Hips", np.array([0.0, 0.1, 0.98])
    for k in range(4):
        q = p + [0.0, 0.12, -0.12]
        out.append((f"{P}Tail{k}", parent, tuple(p), tuple(q)))
        parent, p = f"{P}Tail{k}", q
    return out


def _names(preset_map: dict, all_names, naming: str, seed: int = 5) -> dict:
    """Old bone name -> new name: the joints' bones as the naming spells them, other bones numbered or prefixed."""
    if naming == "numbered":
        rng = np.random.default_rng(seed)
        return {n: f"bone_{k:03d}" for n, k in zip(all_names, rng.permutation(len(all_names)) + 1, strict=False)}
    spell = NAMINGS[naming]
    joint_of = {b: j for j, b in preset_map.items() if b}
    return {n: spell[joint_of[n]] if n in joint_of else f"x_{n.split(':')[-1]}" for n in all_names}


def _rename(ob, table) -> None:
    for b in list(ob.data.bones):
        b.name = table[b.name]


def detect(ob):
    with bpy.context.temp_override(active_object=ob, object=ob):
        return bpy.ops.phasebetween.detect_rig()


def _build(family: str, naming: str):
    """(armature, joint -> expected bone) for a renamed rig."""
    from phasebetween_addon import rig_io

    bpy.ops.wm.read_homefile(use_empty=True)
    if family == "mixamo":
        bones = _extras(rb.mixamo_bones())
        rolls = np.random.default_rng(11).uniform(-math.pi, math.pi, len(bones))
        ob = rb.new_armature("Char", bones, rolls)
    else:
        ob = rb.rigify_metarig()
    before = rig_io.detect_rig_map(ob)
    assert before.preset == {"mixamo": "mixamo", "rigify": "rigify_meta"}[family] and not before.missing_required
    table = _names(before.bones, [b.name for b in ob.data.bones], naming)
    _rename(ob, table)
    return ob, {j: table[b] if b else None for j, b in before.bones.items()}


@pytest.mark.parametrize("naming", RENAMINGS)
def test_renamed_mixamo_rig_every_joint(addon, naming):
    from tests.blender.test_rig_map import draw_rig_panel

    ob, expected = _build("mixamo", naming)
    log = draw_rig_panel(ob)                                  # not stored yet: the panel shows what it found
    labels = [c[3].get("text", "") for c in log if c[1] == "label"]
    assert "Detected by structure: 21/21 joints, confidence high" in labels
    assert detect(ob) == {"FINISHED"}
    store = ob.data.phasebetween_rig
    assert store.preset == "structure"
    assert {it.joint: it.bone or None for it in store.joints} == expected
    assert store.summary == "Detected by structure: 21/21 joints, confidence high"
    assert all(it.confidence >= 0.8 for it in store.joints)
    labels = [c[3].get("text", "") for c in draw_rig_panel(ob) if c[1] in ("label", "prop_search")]
    assert store.summary in labels and not any("(check)" in t for t in labels)


@pytest.mark.parametrize("naming", ["numbered", "b_lr"])
def test_renamed_rigify_metarig_every_joint(rigify_enabled, naming):
    ob, expected = _build("rigify", naming)
    assert detect(ob) == {"FINISHED"}
    store = ob.data.phasebetween_rig
    assert store.preset == "structure" and {it.joint: it.bone or None for it in store.joints} == expected


def test_y_up_armature_data_under_a_rotated_object(addon):
    """An FBX import's layout: bones Y up in armature space, the object rotated 90 degrees about X."""
    from phasebetween_addon import rig_io

    bpy.ops.wm.read_homefile(use_empty=True)
    bones = _extras(rb.mixamo_bones())
    z_to_y = lambda p: (p[0], p[2], -p[1])                # noqa: E731  armature space = world rotated -90 about X
    ob = rb.new_armature("Fbx", [(n, p, z_to_y(hd), z_to_y(t)) for n, p, hd, t in bones])
    ob.rotation_euler = (math.pi / 2, 0.0, 0.0)
    bpy.context.view_layer.update()
    table = _names({}, [b.name for b in ob.data.bones], "numbered")
    _rename(ob, table)
    m = rig_io.detect_rig_map(ob)
    inv = {v: k for k, v in table.items()}
    P = rb.PREFIX
    assert m.preset == "structure" and m.confidence_label == "high"
    assert inv[m.bones["UpperLeg_L"]] == P + "LeftUpLeg" and inv[m.bones["Hand_R"]] == P + "RightHand"
    assert inv[m.bones["Hips"]] == P + "Hips" and inv[m.bones["Head"]] == P + "Head"


def test_edited_joint_is_the_users_and_inbetween_runs(addon, model, tiny_model):
    """b_* names, detected with nothing picked by hand: the In-between runs, keeps every key and unmapped curve;
    a joint edited in the panel afterwards is the user's (custom map, full confidence)."""
    ob, expected = _build("mixamo", "b_lr")
    extra = tuple(f"x_{n.split(':')[-1]}" for n in rb.MIXAMO_EXTRA)
    assert detect(ob) == {"FINISHED"}
    rb.key_two_poses(ob, expected, extra, ("x_RightHandProp", "x_Prop"))
    h.select_keys(ob, (rb.KEY_A, rb.KEY_B))
    bpy.context.view_layer.objects.active = ob
    before = h.snapshot(ob)
    with h.spy_fill(model) as calls:
        assert h.run_inbetween(ob, model_path=tiny_model) == {"FINISHED"}
    assert len(calls) == 1
    after = h.snapshot(ob)
    untouched = {k for k in before if k[0].split('"')[1] in extra}
    h.assert_same({k: after[k] for k in untouched}, {k: before[k] for k in untouched})
    for k, old in before.items():                         # the user's keys are kept bit for bit
        x = after[k]["co"][:, 0]
        keep = np.isin(x, old["co"][:, 0])
        np.testing.assert_array_equal(after[k]["co"][keep], old["co"], err_msg=str(k))
    item = next(it for it in ob.data.phasebetween_rig.joints if it.joint == "Chest")
    item.bone = "x_Spine1"
    assert ob.data.phasebetween_rig.preset == "custom" and item.confidence == 1.0
