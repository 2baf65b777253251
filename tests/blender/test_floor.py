"""Any proportions, on the floor: rigs with legs 0.8x-1.25x the training skeleton's, raised ankles, an A-pose,
a Hips bone 10 cm above the hip joints, random bone rolls, and real round trips through Blender's glTF and FBX
exporters and importers (a box-per-bone mesh skinned to the armature, flat soles under the feet).

Without the model: the rest pose reaches the model with its ankles at the canonical planted height, and the
planted feet of a real take land on the rig's rest ankle height.  With the trained model: two standing keys
1.2 m apart; over the gap the stance foot (ankle and toe heads of the deform bones) and the skinned mesh's
lowest vertex stay at the keys' floor height.
"""
from __future__ import annotations

import math

import bpy
import numpy as np
import pytest

from model_runtime import motion, quat
from model_runtime.floor import STANCE_ANKLE_HEIGHT
from model_runtime.skeleton import SKELETON
from training import bvh
from tests.blender import addon_helpers as h
from tests.blender import floor_helpers as fh
from tests.blender import rig_builders as rb
from tests.runtime.humanoid_rigs import humanoid
from tests.runtime.rig_fixtures import FIXTURES

FLOOR_TOLERANCE = 0.01   # m: stance foot and mesh vs the keys' floor
RIGS = {
    "mixamo": None,
    "legs_0.8": {"leg_scale": 0.8},
    "legs_1.25": {"leg_scale": 1.25},
    "ankles_5cm_up": {"ankle_raise": 0.05},
    "a_pose": {"arm_down_deg": 45.0},
    "hips_bone_10cm_up": {"hips_raise": 0.10},
}


def _rig(kind: str, fmt: str, folder):
    """(armature, skin, joint -> bone) in a fresh file: built, skinned, optionally exported and imported."""
    from phasebetween_addon import rig_io

    bpy.ops.wm.read_homefile(use_empty=True)
    if RIGS[kind] is None:
        bones = [b for b in rb.mixamo_bones() if "Prop" not in b[0]]
    else:
        bones = rb.parents_first(humanoid("b_lr", extras=False, **RIGS[kind])[0])
    rolls = np.random.default_rng(7).uniform(-math.pi, math.pi, len(bones))
    ob = rb.new_armature("Char", bones, rolls)
    rig_map = rig_io.detect_rig_map(ob).bones
    skin = fh.skin_boxes(ob, rig_map["Hips"], [(rig_map[f"Foot_{s}"], rig_map[f"Toes_{s}"]) for s in "LR"])
    if fmt != "native":
        ob, skin = fh.round_trip(ob, skin, fmt, folder)
        found = rig_io.detect_rig_map(ob)
        assert not found.missing_required, found
        rig_map = found.bones
    return ob, skin, rig_map


@pytest.mark.parametrize("fmt", ["gltf", "fbx"])
@pytest.mark.parametrize("kind", ["mixamo", "hips_bone_10cm_up"])
def test_round_trip_rest_and_planted_feet_on_the_floor(addon, kind, fmt, tmp_path):
    from phasebetween_addon import armature_io, rig_io

    ob, _skin, rig_map = _rig(kind, fmt, tmp_path)
    rig = armature_io.describe_rig(ob)
    rt = rig_io.make_retargeter(ob, rig.rest_data)
    rest = rig.rest_data.rest_matrices
    local, hips = rt.to_canonical(rest[None])
    wp, _ = quat.fk(local, hips, SKELETON.offsets, SKELETON.parents)
    assert wp[0, SKELETON.indices(("Foot_L", "Foot_R")), 1].mean() == pytest.approx(STANCE_ANKLE_HEIGHT, abs=0.002)
    m = motion.from_bvh(bvh.read_bvh(FIXTURES / "walk.bvh"))
    pose = rt.from_canonical(m.local_rot, m.world_pos[:, 0])
    M = np.array(ob.matrix_world)
    for s in "LR":
        b = rig.names.index(rig_map[f"Foot_{s}"])
        planted = m.contacts[:, list(SKELETON.contact_joints).index(SKELETON.index(f"Foot_{s}"))] > 0.5
        rest_z = (M @ rest[b])[2, 3]
        rig_z = np.einsum("ij,fj->fi", M, pose[planted, b, :, 3])[:, 2]
        canon = m.world_pos[planted, SKELETON.index(f"Foot_{s}"), 1] - STANCE_ANKLE_HEIGHT
        err = np.median(rig_z - rest_z) - np.median(canon) / rt.scale
        print(f"\n[{kind} {fmt}] planted {s} ankle vs rest ankle: {err * 100:+.2f} cm")
        assert abs(err) < FLOOR_TOLERANCE


CASES = [(k, "native") for k in RIGS] + [(k, f) for k in ("mixamo", "hips_bone_10cm_up") for f in ("gltf", "fbx")]
IDS = [f"{k}-{f}" for k, f in CASES]
_MEASURED: dict = {}


def _gap(kind, fmt, model_path, folder):
    """Stance foot (F,) and mesh lowest vertex (F,) relative to the keys over the gap (cached per rig)."""
    if (kind, fmt) not in _MEASURED:
        ob, skin, rig_map = _rig(kind, fmt, folder)
        fh.key_standing(ob, rig_map)
        h.select_keys(ob, (1, 61))
        bpy.context.view_layer.objects.active = ob
        assert h.run_inbetween(ob, model_path=model_path) == {"FINISHED"}
        ankle, toe, low = fh.feet_over_gap(ob, skin, rig_map, range(1, 62))
        np.testing.assert_allclose(ankle[-1], ankle[0], atol=1e-4)     # both keys stand on the same floor
        part = np.minimum(ankle - ankle[0], toe - toe[0])              # (F, 2) each foot's lowest bone head
        _MEASURED[kind, fmt] = part.min(axis=1), low - low[0]          # the lower foot is the stance foot
    stance, mesh = _MEASURED[kind, fmt]
    print(f"\n[{kind} {fmt}] stance foot {stance.min() * 100:+.1f}..{stance.max() * 100:+.1f} cm, "
          f"median {np.median(stance) * 100:+.1f}; mesh lowest vertex {mesh.min() * 100:+.1f}.."
          f"{mesh.max() * 100:+.1f} cm, median {np.median(mesh) * 100:+.1f}")
    return stance, mesh


@pytest.mark.needs_model
@pytest.mark.parametrize("kind, fmt", CASES, ids=IDS)
def test_no_hover_no_sink_over_the_gap(addon, quality_model, kind, fmt, tmp_path):
    """The whole gap on the keys' floor: the stance foot's and the mesh's median height within 1 cm."""
    stance, mesh = _gap(kind, fmt, quality_model, tmp_path)
    assert abs(np.median(stance)) < FLOOR_TOLERANCE and abs(np.median(mesh)) < FLOOR_TOLERANCE


@pytest.mark.needs_model
@pytest.mark.xfail(strict=True, reason=(
    "known limitation: on every frame within 1 cm is not reached; measured stance foot up to +0.8 to +2.6 cm "
    "(a planted foot before the standing key that the leg cannot reach down to: the hips ride too high) and "
    "down to -0.3 to -2.5 cm (the toe heads of a rolling foot dip below their flat height: the floor pass holds "
    "the canonical ball, which the rig's toe bone follows only approximately), mesh lowest vertex down to -0.7 to "
    "-3.3 cm"))
@pytest.mark.parametrize("kind, fmt", CASES, ids=IDS)
def test_stance_foot_and_mesh_on_the_keys_floor_every_frame(addon, quality_model, kind, fmt, tmp_path):
    stance, mesh = _gap(kind, fmt, quality_model, tmp_path)
    assert np.abs(stance).max() < FLOOR_TOLERANCE, "the stance foot leaves the keys' floor"
    assert np.abs(mesh).max() < FLOOR_TOLERANCE, "the mesh's lowest vertex leaves the keys' floor"


def _feet_over_gap(model_path, folder, raise_m=None):
    """Ankle and toe heads (F - 2, 2) over the generated frames of the skinned Mixamo rig's standing keys, each
    relative to its own height at the first key; raise_m: the armature's Floor Height set this far above the
    keys' soles (the mesh's lowest vertex; None: not set)."""
    ob, skin, rig_map = _rig("mixamo", "native", folder)
    fh.key_standing(ob, rig_map)
    if raise_m is not None:
        bpy.context.scene.frame_set(1)
        ob.phasebetween.use_floor_height = True
        ob.phasebetween.floor_height = fh.lowest_vertex(skin) + raise_m   # the keys' soles, raised
    h.select_keys(ob, (1, 61))
    bpy.context.view_layer.objects.active = ob
    assert h.run_inbetween(ob, model_path=model_path) == {"FINISHED"}
    ankle, toe, _ = fh.feet_over_gap(ob, None, rig_map, range(1, 62))
    return (ankle - ankle[0])[1:-1], (toe - toe[0])[1:-1]


@pytest.mark.needs_model
def test_a_floor_height_set_on_the_armature_is_the_one_the_feet_stand_on(addon, quality_model, tmp_path):
    """The armature's Floor Height setting replaces the keys' floor: set 3 cm above the keys' soles,
    the stance foot (the lower of the deform ankle and toe heads) stands 3 cm higher over the gap than without
    it, and no ankle goes more than 1 cm below that floor. (The toe heads of a rolling foot dip below their flat
    height on this rig with either floor: the every-frame limitation above.)"""
    raise_m = 0.03
    own_ankle, own_toe = _feet_over_gap(quality_model, tmp_path)
    ankle, toe = _feet_over_gap(quality_model, tmp_path, raise_m)
    own, user = np.minimum(own_ankle, own_toe).min(axis=1), np.minimum(ankle, toe).min(axis=1)
    print(f"\n[floor height] stance foot, keys' floor: {own.min() * 100:+.1f}..{own.max() * 100:+.1f} cm, median "
          f"{np.median(own) * 100:+.1f}; floor set 3 cm up: {user.min() * 100:+.1f}..{user.max() * 100:+.1f} cm, "
          f"median {np.median(user) * 100:+.1f}; lowest ankle {ankle.min() * 100:+.1f} cm")
    assert abs(np.median(user) - np.median(own) - raise_m) < FLOOR_TOLERANCE, "the feet do not stand on that floor"
    assert ankle.min() > raise_m - FLOOR_TOLERANCE, "an ankle goes more than 1 cm below that floor"


@pytest.mark.needs_model
def test_a_floor_height_far_from_the_keys_floor_is_reported(addon, quality_model, tmp_path):
    """A Floor Height 20 cm above the keys' soles still fills, with a warning that says so and how to undo it;
    one within a centimetre of them gives none."""
    from phasebetween_addon import pipeline

    warned = {}
    for raise_m in (0.2, 0.005):
        ob, skin, rig_map = _rig("mixamo", "native", tmp_path)
        fh.key_standing(ob, rig_map)
        bpy.context.scene.frame_set(1)
        soles = fh.lowest_vertex(skin)
        h.select_keys(ob, (1, 61))
        settings = pipeline.InbetweenSettings(model_path=quality_model, floor_height=soles + raise_m)
        warned[raise_m] = [w for w in pipeline.inbetween(ob, bpy.context.scene, settings).warnings if "Floor" in w]
    print(f"\n[floor warning] {warned[0.2]}")
    assert len(warned[0.2]) == 1 and "above the floor the keys stand on" in warned[0.2][0]
    assert "Turn Floor Height off" in warned[0.2][0] and warned[0.005] == []
