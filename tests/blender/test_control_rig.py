"""In-betweening a generated Rigify rig through its controls (bundled rigify add-on, human meta-rig).

The rig is generated once per module and saved; each test opens the file.  The animator keys torso, IK feet
and IK hands at two frames, 2 m apart; PhaseBetween reads the key poses from the deform bones as Blender
evaluates them, and writes the generated motion onto the controls.  With the trained model: the feet step,
the hips travel, nothing sinks into the floor, the keys and one undo are exact, and the deform bones land
on the generated pose.
"""
from __future__ import annotations

import time

import bpy
import numpy as np
import pytest

from tests.blender import addon_helpers as h
from tests.blender import rig_builders as rb
from tests.blender import rigify_rig as rr

LIFT = 0.05            # m: each deform foot lifts at least this much during the gap
MID_TOLERANCE = 0.20   # m: hips at the mid frame within this of the middle of the path
FLOOR_TOLERANCE = 0.01  # m: deform feet and toes never lower than this below the keys' floor
SOLES = ("ORG-heel.02.L", "ORG-heel.02.R")
"""The heel bones lie on the soles: at the keys they give the floor the character stands on (the deform toe
bones run inside the toes, 1.7 cm above it)."""
FOLLOW_POSITION = 0.01  # m
FOLLOW_ANGLE = 1.0      # degrees
TWISTED = ("DEF-thigh.L", "DEF-thigh.R", "DEF-upper_arm.L", "DEF-upper_arm.R", "DEF-forearm.L", "DEF-forearm.R")
"""Bones whose twist about their own axis Rigify spreads over the limb's segments by itself: their heads and
directions are checked, not their twist."""


@pytest.fixture(scope="module")
def rig_file(addon, tmp_path_factory):
    rr.enable_rigify()
    path = str(tmp_path_factory.mktemp("rigify") / "generated.blend")
    rr.generate(path)
    yield path
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.preferences.addon_disable(module="rigify")   # its load_post handler would outlive the module


def _walk(rig_file):
    ob = rr.keyed_walk(rig_file)
    h.select_keys(ob, (rr.KEY_A, rr.KEY_B))
    return ob


def test_generated_rig_is_in_betweened_through_its_controls(rig_file):
    from phasebetween_addon import control_rig, gaps, rig_io

    ob = _walk(rig_file)
    assert control_rig.rig_kind(ob) == "rigify"
    assert control_rig.uses_control_path(ob, rig_io.detect_rig_map(ob))
    assert control_rig.deform_map(ob).bones["Foot_L"] == "DEF-foot.L"
    fcurves = {(fc.data_path, fc.array_index): fc for fc in gaps.channelbag_of(ob).fcurves}
    modes = control_rig.limb_modes(ob, fcurves, [rr.KEY_A, rr.KEY_B])
    assert all(m.ik and not m.fk and not m.pole for m in modes.values())   # the generated rig's defaults
    names = {c.name for c in control_rig.controls_for(modes)}
    assert {"torso", "foot_ik.L", "hand_ik.R", "thigh_ik.L"} <= names and "thigh_fk.L" not in names
    ob.pose.bones["thigh_parent.L"]["IK_FK"] = 1.0      # the left leg switched to FK
    ob.pose.bones["upper_arm_parent.R"]["pole_vector"] = True
    modes = control_rig.limb_modes(ob, fcurves, [rr.KEY_A, rr.KEY_B])
    names = {c.name for c in control_rig.controls_for(modes)}
    assert {"thigh_fk.L", "shin_fk.L", "foot_fk.L", "foot_ik.R", "upper_arm_ik_target.R"} <= names
    assert "foot_ik.L" not in names and "upper_arm_ik.R" not in names


def test_no_keys_on_the_controls_is_refused_naming_them(rig_file, tiny_model):
    from phasebetween_addon import pipeline
    from phasebetween_addon.runtime_bridge import InputError

    bpy.ops.wm.open_mainfile(filepath=rig_file)
    ob = rr.rig()
    pb = ob.pose.bones["f_index.01.L"]          # a finger control only: no body pose to fill
    for frame in (rr.KEY_A, rr.KEY_B):
        pb.keyframe_insert("rotation_quaternion", frame=frame)
    before = h.snapshot(ob)
    with pytest.raises(InputError, match="body controls.*torso"):
        pipeline.inbetween(ob, bpy.context.scene, pipeline.InbetweenSettings(model_path=tiny_model))
    h.assert_same(h.snapshot(ob), before)


def test_auto_rig_pro_deform_bones_are_refused_naming_the_rig(addon, tiny_model):
    from phasebetween_addon import pipeline
    from phasebetween_addon.runtime_bridge import InputError
    from model_runtime.rigs import auto_rig_pro

    bpy.ops.wm.read_homefile(use_empty=True)
    bones = [("c_root_master.x", None, (0, 0, 0), (0, 0.3, 0)), ("c_foot_ik.l", None, (0.1, 0, 0), (0.1, -0.1, 0))]
    for i, name in enumerate(n[0] for n in auto_rig_pro.PRESET.candidates.values()):
        bones.append((name, None, (0.0, 0.0, 0.1 * i), (0.0, 0.0, 0.1 * i + 0.05)))
    ob = rb.new_armature("ARP", bones)
    pb = ob.pose.bones["c_foot_ik.l"]
    for frame, z in ((1, 0.0), (31, 0.3)):
        pb.location = (0.0, 0.0, z)
        pb.keyframe_insert("location", frame=frame)
    before = h.snapshot(ob)
    with pytest.raises(InputError, match="Auto-Rig Pro.*FK"):
        pipeline.inbetween(ob, bpy.context.scene, pipeline.InbetweenSettings(model_path=tiny_model))
    h.assert_same(h.snapshot(ob), before)


def _targets(ob, result, fps):
    """The runtime's generated frames as the deform bones' armature-space matrices (F, D, 4, 4)."""
    from phasebetween_addon import control_rig, control_rig_fill, rig_io

    rig_map = control_rig.deform_map(ob)
    rest = control_rig_fill.joint_rest(ob, rig_map)
    retargeter = rig_io.retargeter(rig_map, rest)
    frames = rr.KEY_A + np.asarray(result.times_s) * fps
    return frames, rest.bone_names, retargeter.from_canonical(result.local_rot, result.hips_pos)


def _follow(ob, frames, names, targets):
    """Head distance (F, D) m, rotation (F, D) and direction (F, D) errors in degrees, Blender's evaluation."""
    from phasebetween_addon import control_solver, rig_io

    pose = rig_io.read_pose_matrices(ob, frames, names)
    dist, angle = control_solver.deform_errors(pose, targets)
    def y(m):
        return m[..., :3, 1] / np.linalg.norm(m[..., :3, 1], axis=-1, keepdims=True)

    direction = np.degrees(np.arccos(np.clip(np.sum(y(pose) * y(targets), -1), -1.0, 1.0)))
    return dist, angle, direction


@pytest.mark.needs_model
def test_walk_on_ik_controls_end_to_end(rig_file, quality_model):
    from phasebetween_addon import runtime_bridge

    ob = _walk(rig_file)
    name = ob.name
    before = h.snapshot(ob)
    deform = [b.name for b in ob.data.bones if b.name.startswith("DEF-")]
    key_pose = rr.world_points(ob, deform, np.array([rr.KEY_A, rr.KEY_B]))
    model = runtime_bridge.load_inbetweener(quality_model)
    bpy.ops.ed.undo_push(message="before in-between")
    started = time.perf_counter()
    with h.spy_fill(model) as calls:
        assert h.run_inbetween(ob, model_path=quality_model) == {"FINISHED"}
    print(f"\n[rigify] In-between of {rr.KEY_B - rr.KEY_A - 1} frames: {time.perf_counter() - started:.1f} s")
    bpy.ops.ed.undo_push(message="after in-between")
    ob = bpy.data.objects[name]
    (requests, fps, results), = calls
    after = h.snapshot(ob)

    # the animator's keys: bit-identical; controls written one key per frame strictly inside the gap
    inside = np.arange(rr.KEY_A + 1, rr.KEY_B, dtype=np.float32)
    for key, old in before.items():
        x = after[key]["co"][:, 0]
        ends = np.isin(x, [rr.KEY_A, rr.KEY_B])
        np.testing.assert_array_equal(after[key]["co"][ends], old["co"], err_msg=str(key))
        np.testing.assert_array_equal(x[~ends], inside, err_msg=str(key))
    written = {k[0].split('"')[1] for k in after}
    assert {"torso", "foot_ik.L", "foot_ik.R", "hand_ik.L", "hand_ik.R", "thigh_ik.L", "neck"} <= written
    assert not any(n.startswith(("DEF-", "ORG-", "MCH-")) for n in written)
    for key, keys in after.items():
        assert all(np.isfinite(keys[a]).all() for a in ("co", "handle_left", "handle_right")), key

    # the key poses, as Blender evaluates them, are the animator's: controls without keys (the toes) are keyed
    # at the keys with the values they held, not with the solver's last frame
    np.testing.assert_allclose(rr.world_points(ob, deform, np.array([rr.KEY_A, rr.KEY_B])), key_pose, atol=1e-5)

    # the motion, as Blender evaluates the deform bones
    frames = np.arange(rr.KEY_A, rr.KEY_B + 1)
    feet = rr.world_points(ob, rr.FEET, frames)        # (F, 4, 2, 3) heads and tails
    hips = rr.world_points(ob, ["DEF-spine"], frames)[:, 0, 0]
    floor = rr.world_points(ob, SOLES, frames[[0, -1]])[..., 2].min()
    lift = feet[:, :2, 0, 2].max(axis=0) - feet[0, :2, 0, 2]
    mid = len(frames) // 2
    middle = 0.5 * (hips[0] + hips[-1])
    sunk = (feet[[0, -1]].min(axis=0) - feet.min(axis=0))[..., 2].max()
    print(f"\n[rigify] foot lift L {lift[0] * 100:.1f} cm, R {lift[1] * 100:.1f} cm; lowest foot/toe point "
          f"{(feet[..., 2].min() - floor) * 100:.1f} cm from the keys' floor (a point at most {sunk * 100:.1f} cm "
          f"below its own height at the keys); hips at the mid frame "
          f"{np.linalg.norm(hips[mid, :2] - middle[:2]) * 100:.1f} cm from the middle of the path")
    assert lift.min() >= LIFT
    assert feet[..., 2].min() >= floor - FLOOR_TOLERANCE
    assert np.linalg.norm(hips[mid, :2] - middle[:2]) <= MID_TOLERANCE
    assert np.isfinite(feet).all() and np.isfinite(hips).all()

    # the deform bones land on the pose the runtime generated
    frames, names, targets = _targets(ob, results[0], fps)
    dist, angle, direction = _follow(ob, frames, names, targets)
    for i, n in enumerate(names):
        print(f"  {n:18s} head {dist[:, i].max() * 100:5.2f} cm  rotation {angle[:, i].max():6.2f} deg  "
              f"direction {direction[:, i].max():5.2f} deg")
    untwisted = [i for i, n in enumerate(names) if n not in TWISTED]
    assert dist.max() <= FOLLOW_POSITION
    assert direction.max() <= FOLLOW_ANGLE
    assert angle[:, untwisted].max() <= FOLLOW_ANGLE

    bpy.ops.ed.undo()
    h.assert_same(h.snapshot(bpy.data.objects[name]), before)


@pytest.mark.needs_model
def test_limbs_switched_to_fk_get_their_fk_controls_keyed(rig_file, quality_model):
    """The left leg and the right arm switched to FK (IK_FK = 1): their FK chains are written and follow the
    generated pose; their IK controls keep their keys; the other limbs stay on IK."""
    ob = _walk(rig_file)
    ob.pose.bones["thigh_parent.L"]["IK_FK"] = 1.0
    ob.pose.bones["upper_arm_parent.R"]["IK_FK"] = 1.0
    before = h.snapshot(ob)
    from phasebetween_addon import runtime_bridge

    model = runtime_bridge.load_inbetweener(quality_model)
    with h.spy_fill(model) as calls:
        assert h.run_inbetween(ob, model_path=quality_model) == {"FINISHED"}
    (_requests, fps, results), = calls
    after = h.snapshot(ob)
    written = {k[0].split('"')[1] for k, v in after.items() if len(v["co"]) > 2}
    assert {"thigh_fk.L", "shin_fk.L", "foot_fk.L", "upper_arm_fk.R", "forearm_fk.R", "hand_fk.R"} <= written
    assert {"foot_ik.R", "hand_ik.L"} <= written and not {"foot_ik.L", "hand_ik.R"} & written
    for key in ('pose.bones["foot_ik.L"].location', 'pose.bones["hand_ik.R"].location'):
        h.assert_same({key: after[(key, 0)]}, {key: before[(key, 0)]})
    frames, names, targets = _targets(ob, results[0], fps)
    dist, _angle, direction = _follow(ob, frames, names, targets)
    print(f"\n[rigify FK] heads within {dist.max() * 100:.2f} cm, directions within {direction.max():.2f} deg")
    assert dist.max() <= FOLLOW_POSITION and direction.max() <= FOLLOW_ANGLE


def test_the_armature_floor_height_reaches_the_control_rig_fill(rig_file, tiny_model):
    """Floor Height set to the world floor the keys stand on (z = 0) reaches the runtime as the canonical floor
    of the keys' feet (within 2 cm: a key's foot counts as standing within that of the floor); unset, none."""
    from model_runtime import floor, quat
    from model_runtime.skeleton import SKELETON
    from phasebetween_addon import runtime_bridge

    model = runtime_bridge.load_inbetweener(tiny_model)
    seen = []
    for use in (False, True):
        ob = _walk(rig_file)
        ob.phasebetween.use_floor_height, ob.phasebetween.floor_height = use, 0.0
        with h.spy_fill(model) as calls:
            assert h.run_inbetween(ob, model_path=tiny_model) == {"FINISHED"}
        (request,), _fps, _results = calls[0]
        seen.append(request.floor_height)
    keys = [quat.fk(q, p, SKELETON.offsets, SKELETON.parents)[0] for q, p in
            ((request.start_local_rot, request.start_hips_pos), (request.target_local_rot, request.target_hips_pos))]
    print(f"\n[rigify floor] canonical floor of world z = 0: {seen[1]:+.4f} m; the keys': "
          f"{floor.keys_floor(np.stack(keys)):+.4f} m")
    assert seen[0] is None and abs(seen[1] - floor.keys_floor(np.stack(keys))) < 0.02
