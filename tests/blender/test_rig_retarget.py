"""Retargeting on real Blender armatures: the imported training skeleton, a renamed/re-rolled copy of it,
a Mixamo-named T-pose rig and the Rigify human meta-rig, all driven by the same canonical motion."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from model_runtime import motion, quat, retarget
from model_runtime.retarget import STANCE_PITCH_DEG
from model_runtime.skeleton import SKELETON, to_blender
from training import bvh
from tests.runtime.rig_fixtures import MIXAMO_TPOSE, with_bone

bpy = pytest.importorskip("bpy")

from mathutils import Matrix  # noqa: E402

from phasebetween_addon import path_sampling, rig_io  # noqa: E402
from tests.blender.rig_builders import new_armature  # noqa: E402

FIXTURE = Path(__file__).resolve().parents[1] / "fixtures" / "walk.bvh"
FRAMES = range(0, 120, 7)

RENAME = {"Hips": "pelvis", "Spine": "spine", "Chest": "chest", "Neck": "neck", "Head": "head",
          "Shoulder": "clavicle", "UpperArm": "upper_arm", "LowerArm": "forearm", "Hand": "hand",
          "UpperLeg": "thigh", "LowerLeg": "shin", "Foot": "foot", "Toes": "toe", "joint_Root": "root"}


def renamed(name: str) -> str:
    base, _, side = name.partition("_")
    if name == "joint_Root":
        return "root"
    return RENAME[base] + (f".{side}" if side else "")


def world_heads(ob) -> np.ndarray:
    buf = np.empty(len(ob.pose.bones) * 3, np.float32)
    ob.pose.bones.foreach_get("head", buf)
    M = np.array(ob.matrix_world)
    return buf.reshape(-1, 3).astype(np.float64) @ M[:3, :3].T + M[:3, 3]


def apply_pose_matrices(ob, pose: np.ndarray) -> None:
    """Set every bone's channels so the armature-space pose is pose (B, 4, 4), bones in ob.pose.bones order."""
    basis = retarget.basis_from_pose(rig_io.read_rig_rest(ob, update=False), np.asarray(pose, np.float64)[None])[0]
    for pb, m in zip(ob.pose.bones, basis, strict=True):
        pb.matrix_basis = Matrix(m.tolist())
    bpy.context.view_layer.update()


def drive(ob, rt, local_rot, hips_pos):
    """Pose the armature with the canonical frames one by one; -> (F, B, 3) world heads."""
    pose = rt.from_canonical(local_rot, hips_pos)
    out = []
    for p in pose:
        apply_pose_matrices(ob, p)
        out.append(world_heads(ob))
    return np.stack(out), pose


@pytest.fixture()
def registered():
    """rig_io's property groups registered (by this fixture unless the whole add-on already is)."""
    bpy.ops.wm.read_factory_settings(use_empty=True)
    mine = not hasattr(bpy.types.Armature, "phasebetween_rig")
    if mine:
        rig_io.register()
    yield
    if mine:
        rig_io.unregister()


@pytest.fixture()
def imported(registered):
    bpy.ops.import_anim.bvh(filepath=str(FIXTURE), global_scale=0.01)
    ob = bpy.context.object
    bpy.context.view_layer.update()
    return ob


def test_imported_training_skeleton_reads_the_bvh_motion(imported):
    ob = imported
    rt = rig_io.make_retargeter(ob)
    assert rt.rig_map.preset == "canonical" and rt.reference_kind == "canonical_rest"
    pose = rig_io.read_pose_matrices(ob, [1 + f for f in FRAMES])
    local, hips = rt.to_canonical(pose)
    m = motion.from_bvh(bvh.read_bvh(FIXTURE))
    assert quat.angle_between(local, m.local_rot[list(FRAMES)]).max() < 1e-4   # float32 pose matrices
    assert np.abs(hips - m.world_pos[list(FRAMES), 0]).max() < 1e-4


def test_renamed_rerolled_copy_moves_like_the_original(imported):
    """Same heads/tails, other names and bone rolls: same world joint positions (<= 1 mm) under the same motion."""
    src = imported
    rt_src = rig_io.make_retargeter(src)
    local, hips = rt_src.to_canonical(rig_io.read_pose_matrices(src, [1 + f for f in FRAMES]))
    src.animation_data_clear()
    bones = []
    for b in src.data.bones:
        bones.append((renamed(b.name), renamed(b.parent.name) if b.parent else None,
                      tuple(b.head_local), tuple(b.tail_local)))
    rolls = np.random.default_rng(0).uniform(-np.pi, np.pi, len(bones))
    copy = new_armature("Copy", bones, rolls, connect=False)   # like the importer: every bone has location keys
    rt_copy = rig_io.make_retargeter(copy)
    assert not rt_src.hips_location_locked and not rt_copy.hips_location_locked
    assert rt_copy.rig_map.preset == "generic" and rt_copy.rig_map.missing_required == []
    assert rt_copy.rig_map.bones["UpperArm_L"] == "upper_arm.L"
    # the rolls really differ
    r0 = np.array([np.array(b.matrix_local)[:3, :3] for b in src.data.bones])
    r1 = np.array([np.array(b.matrix_local)[:3, :3] for b in copy.data.bones])
    assert np.abs(r0 - r1).max() > 0.5
    a, _ = drive(src, rt_src, local, hips)
    b, _ = drive(copy, rt_copy, local, hips)
    assert np.linalg.norm(a - b, axis=-1).max() < 1e-3
    # and both reproduce the canonical joint positions of the BVH motion
    m = motion.from_bvh(bvh.read_bvh(FIXTURE))
    cols = [[bb.name for bb in src.pose.bones].index(n) for n in SKELETON.names]
    assert np.linalg.norm(a[:, cols] - to_blender(m.world_pos[list(FRAMES)]), axis=-1).max() < 2e-3


def _direction_errors(rt, heads, local, hips) -> dict[str, float]:
    """Per mapped joint with a mapped child: the largest angle (degrees) between the rig's joint -> child
    direction and the canonical one over the frames."""
    canon, _ = quat.fk(local, hips, SKELETON.offsets, SKELETON.parents)
    out = {}
    for j in range(SKELETON.n_joints):
        c = (SKELETON.children(j) or [-1])[0]
        if c < 0 or rt.bone_of_joint[j] < 0 or rt.bone_of_joint[c] < 0:
            continue
        u = to_blender(canon[:, c] - canon[:, j])
        v = heads[:, rt.bone_of_joint[c]] - heads[:, rt.bone_of_joint[j]]
        cos = np.sum(u * v, -1) / np.linalg.norm(u, axis=-1) / np.linalg.norm(v, axis=-1)
        out[SKELETON.names[j]] = float(np.degrees(np.arccos(np.clip(cos, -1, 1))).max())
    return out


def _check_directions(ob, rt, heads, local, hips):
    errors = _direction_errors(rt, heads, local, hips)
    return max(errors.values()), len(errors)


FEET = ("Foot_L", "Foot_R")


def _check_stance_feet(ob, rt, heads, local, hips):
    """The fill's retargeter (feet="stance"): every direction as the canonical one's except the feet, which are
    pitched by the canonical planted pitch minus the rig's rest foot pitch (below the plane normal to the rig's
    rest hips -> head), so planted feet land flat."""
    errors = _direction_errors(rt, heads, local, hips)
    assert len(errors) == 16 and max(e for j, e in errors.items() if j not in FEET) < 0.01
    world = np.array(ob.matrix_world)
    def rest_head(joint):
        return (world @ np.array([*ob.data.bones[rt.rig_map.bones[joint]].head_local, 1.0]))[:3]

    up = rest_head("Head") - rest_head("Hips")
    up /= np.linalg.norm(up)
    for foot in FEET:
        toes = SKELETON.names[SKELETON.children(SKELETON.index(foot))[0]]
        d = rest_head(toes) - rest_head(foot)
        rest_pitch = np.degrees(np.arcsin(-np.dot(d, up) / np.linalg.norm(d)))
        assert errors[foot] == pytest.approx(STANCE_PITCH_DEG["Foot"] - rest_pitch, abs=0.01)
        assert errors[foot] > 5.0


def _canonical_walk():
    m = motion.from_bvh(bvh.read_bvh(FIXTURE))
    return m.local_rot[list(FRAMES)], m.world_pos[list(FRAMES), 0]


def test_mixamo_tpose_rig_in_blender(registered):
    bones = [("mixamorig:" + n, None if p is None else "mixamorig:" + p, h, t) for n, p, h, t in MIXAMO_TPOSE]
    rolls = np.random.default_rng(1).uniform(-np.pi, np.pi, len(bones))
    ob = new_armature("Mixamo", bones, rolls, location=(2.0, -1.0, 0.0), rotation_z=0.6)
    rt = rig_io.make_retargeter(ob, feet="aligned")   # the runtime's mode that points every bone as the canonical one
    assert rt.rig_map.preset == "mixamo" and rt.reference_kind == "aligned"
    local, hips = _canonical_walk()
    heads, pose = drive(ob, rt, local, hips)
    worst, pairs = _check_directions(ob, rt, heads, local, hips)
    assert pairs == 16 and worst < 0.01                 # degrees (float32 pose in Blender)
    fill_rt = rig_io.make_retargeter(ob)              # the fill's
    _check_stance_feet(ob, fill_rt, drive(ob, fill_rt, local, hips)[0], local, hips)
    hb = rt.bone_of_joint[0]
    assert np.abs(heads[:, hb] - rt.points_from_canonical(hips)).max() < 1e-4
    # Blender's evaluated pose, read back, gives the canonical motion again
    read = []
    for p in pose:
        apply_pose_matrices(ob, p)
        buf = np.empty(len(ob.pose.bones) * 16, np.float32)
        ob.pose.bones.foreach_get("matrix", buf)
        read.append(buf.reshape(-1, 4, 4).transpose(0, 2, 1))
    l2, h2 = rt.to_canonical(np.stack(read))
    assert quat.angle_between(l2, local).max() < 1e-4 and np.abs(h2 - hips).max() < 1e-4


@pytest.fixture()
def rigify(registered):
    bpy.ops.preferences.addon_enable(module="rigify")
    yield
    bpy.ops.preferences.addon_disable(module="rigify")   # its load_post handler would outlive the test


def test_rigify_metarig_in_blender(rigify):
    bpy.ops.object.armature_human_metarig_add()
    meta = bpy.context.object
    meta.location = (1.0, 3.0, 0.0)
    bpy.context.view_layer.update()
    rt = rig_io.make_retargeter(meta, feet="aligned")
    assert rt.rig_map.preset == "rigify_meta" and rt.rig_map.missing_required == []
    local, hips = _canonical_walk()
    heads, _ = drive(meta, rt, local, hips)
    worst, pairs = _check_directions(meta, rt, heads, local, hips)
    assert pairs == 16 and worst < 0.01
    fill_rt = rig_io.make_retargeter(meta)
    fill_heads, _ = drive(meta, fill_rt, local, hips)
    _check_stance_feet(meta, fill_rt, fill_heads, local, hips)
    foot = fill_heads[:, [fill_rt.bone_of_joint[SKELETON.index(n)] for n in ("Foot_L", "Foot_R")], 2]
    assert foot.min() > -0.05 and np.all(fill_heads[:, fill_rt.bone_of_joint[SKELETON.index("Head")], 2] > 1.2)
    # feet stay near the ground, the head stays up
    foot = heads[:, [rt.bone_of_joint[SKELETON.index(n)] for n in ("Foot_L", "Foot_R")], 2]
    assert foot.min() > -0.05 and np.all(heads[:, rt.bone_of_joint[SKELETON.index("Head")], 2] > 1.2)


def test_rig_map_is_stored_on_the_armature_and_saved(registered, tmp_path):
    bones = [(n, p, h, t) for n, p, h, t in MIXAMO_TPOSE]
    ob = new_armature("Store", bones)
    assert rig_io.load_rig_map(ob) is None
    found = rig_io.detect_rig_map(ob)
    rig_io.store_rig_map(ob, found)
    assert found.preset == "mixamo" and rig_io.load_rig_map(ob) == found
    edited = with_bone(with_bone(found, "Chest", "Spine1"), "Toes_L", None)
    rig_io.store_rig_map(ob, edited)
    assert rig_io.make_retargeter(ob).rig_map == edited     # a stored map is not re-detected
    path = tmp_path / "rig.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.wm.open_mainfile(filepath=str(path))
    loaded = rig_io.load_rig_map(bpy.data.objects["Store"])
    assert loaded.preset == "custom" and loaded.bones == edited.bones
    assert loaded.bones["Chest"] == "Spine1" and loaded.bones["Toes_L"] is None
    with pytest.raises(rig_io.InputError, match="armature"):
        rig_io.load_rig_map(None)


def test_connected_hips_are_flagged(registered):
    """A Hips bone connected to its parent cannot take root motion in Blender: the retargeter says so."""
    bones = [(n, p, h, t) for n, p, h, t in MIXAMO_TPOSE]
    bones[0] = ("root", None, (0, 0.01, 0.5), (0, 0.01, 1.0))          # its tail on the Hips head
    ob = new_armature("Connected", bones)
    assert ob.data.bones["Hips"].use_connect
    assert rig_io.make_retargeter(ob).hips_location_locked


def test_incomplete_rig_map_gives_a_clear_error(registered):
    ob = new_armature("Few", [("hips", None, (0, 0, 1), (0, 0, 1.1)), ("head", "hips", (0, 0, 1.6), (0, 0, 1.8))])
    with pytest.raises(rig_io.InputError, match="Hand_L.*PhaseBetween panel"):
        rig_io.make_retargeter(ob)


def test_curve_world_points(registered):
    from model_runtime.path import path_length, resample_path
    curve = bpy.data.curves.new("Path", "CURVE")
    curve.dimensions = "3D"
    sp = curve.splines.new("BEZIER")
    pts = [(0, 0, 0), (2, 0, 0), (2, 2, 1), (0, 3, 0)]
    sp.bezier_points.add(len(pts) - 1)
    for bp, co in zip(sp.bezier_points, pts, strict=False):
        bp.co = co
        bp.handle_left_type = bp.handle_right_type = "AUTO"
    ob = bpy.data.objects.new("Path", curve)
    bpy.context.scene.collection.objects.link(ob)
    ob.location, ob.rotation_euler, ob.scale = (1, 2, 3), (0, 0, np.pi / 2), (2, 2, 2)
    bpy.context.view_layer.update()
    p = path_sampling.curve_world_points(ob)
    assert np.allclose(p[0], (1, 2, 3)) and np.allclose(p[-1], (-5, 2, 3), atol=1e-6)
    assert path_length(p) == pytest.approx(14.17363, abs=1e-3)      # the exact cubic length
    even = resample_path(p, 50)
    s = np.linalg.norm(np.diff(even, axis=0), axis=-1)
    assert s.std() / s.mean() < 0.01
    poly = bpy.data.curves.new("Poly", "CURVE")
    ps = poly.splines.new("POLY")
    ps.points.add(2)
    for q, co in zip(ps.points, [(0, 0, 0, 1), (1, 0, 0, 1), (1, 1, 0, 1)], strict=False):
        q.co = co
    pob = bpy.data.objects.new("Poly", poly)
    bpy.context.scene.collection.objects.link(pob)
    pob.location = (0, 0, 5)
    bpy.context.view_layer.update()
    assert np.allclose(path_sampling.curve_world_points(pob), [(0, 0, 5), (1, 0, 5), (1, 1, 5)])
    mesh_ob = bpy.data.objects.new("NotACurve", bpy.data.meshes.new("m"))
    with pytest.raises(rig_io.InputError, match="curve"):
        path_sampling.curve_world_points(mesh_ob)
