"""Retargeting rig <-> canonical pose (model_runtime.retarget), on real BVH fixtures and synthetic rigs."""
from __future__ import annotations

import numpy as np
import pytest

from model_runtime import motion, quat, rigs
from model_runtime.errors import InputError
from model_runtime.floor import STANCE_ANKLE_HEIGHT
from model_runtime.retarget import (TWIST_AXES, Retargeter, RigRest, basis_from_pose,
                                    pose_from_basis)
from model_runtime.skeleton import SKELETON, to_blender
from tests.runtime.rig_fixtures import (MIXAMO_TPOSE, imported_bvh_pose, imported_bvh_rig, load_fixture, make_rest,
                                        random_rotations, with_bone)


def object_matrix(angle_z=0.0, translation=(0, 0, 0), scale=1.0, angle_x=0.0):
    rz = quat.to_matrix(quat.from_axis_angle(np.array([0, 0, 1.0]), angle_z))
    rx = quat.to_matrix(quat.from_axis_angle(np.array([1.0, 0, 0]), angle_x))
    m = np.eye(4)
    m[:3, :3] = rz @ rx * scale
    m[:3, 3] = translation
    return m


def tpose_rig(rolls_seed=None, obj=None, size=1.0, drop=()):
    bones = [(n, p, h * size, t * size) for n, p, h, t in MIXAMO_TPOSE]
    rolls = None if rolls_seed is None else np.random.default_rng(rolls_seed).uniform(-np.pi, np.pi, len(bones))
    names, parents, rest = make_rest(bones, rolls)
    rr = RigRest(names, parents, rest, np.eye(4) if obj is None else obj)
    rm = rigs.detect(names)
    for j in drop:
        rm = with_bone(rm, j, None)
    return rr, rm


def random_pose(rr: RigRest, rng, frames=6, hips_motion=True):
    """Armature-space poses from random bone rotations (no location keys except on the Hips' parent chain)."""
    B = len(rr.bone_names)
    basis = np.tile(np.eye(4), (frames, B, 1, 1))
    basis[..., :3, :3] = random_rotations(rng, (frames, B), 1.2)
    if hips_motion:
        basis[:, 1, :3, 3] = rng.normal(scale=0.3, size=(frames, 3))   # Hips location channel
    return pose_from_basis(rr, basis)


@pytest.fixture(scope="module")
def walk():
    b = load_fixture("walk.bvh")
    return b, motion.from_bvh(b)


@pytest.fixture(scope="module")
def bvh_rig(walk):
    b, _ = walk
    names, parents, rest = imported_bvh_rig(b, rolls=np.random.default_rng(3).uniform(-3, 3, len(b.names)))
    rr = RigRest(names, parents, rest, np.eye(4))
    return rr, imported_bvh_pose(b, rest)


def test_training_skeleton_reproduces_the_bvh_motion(walk, bvh_rig):
    _, m = walk
    rr, pose = bvh_rig
    rt = Retargeter(rigs.detect(rr.bone_names), rr)
    assert rt.reference_kind == "canonical_rest"
    assert rt.scale == pytest.approx(1.0, abs=1e-4)
    local, hips = rt.to_canonical(pose)
    assert quat.angle_between(local, m.local_rot).max() < 1e-6
    assert np.abs(hips - m.world_pos[:, SKELETON.index("Hips")]).max() < 1e-4
    wp, _ = quat.fk(local, hips, SKELETON.offsets, SKELETON.parents)
    assert np.linalg.norm(wp - m.world_pos, axis=-1).max() < 1e-3     # metres


def test_training_skeleton_in_centimetres_scales_to_metres(walk):
    b, m = walk
    names, parents, rest = imported_bvh_rig(b, scale=1.0)
    rt = Retargeter(rigs.detect(names), RigRest(names, parents, rest, np.eye(4)))
    local, hips = rt.to_canonical(imported_bvh_pose(b, rest, scale=1.0))
    assert rt.scale == pytest.approx(0.01, rel=1e-4)
    assert np.abs(hips - m.world_pos[:, 0]).max() < 1e-4
    assert quat.angle_between(local, m.local_rot).max() < 1e-6


@pytest.mark.parametrize("which", ["bvh", "tpose", "tpose_moved", "tpose_partial"])
def test_round_trip_rig_canonical_rig(which, bvh_rig):
    rng = np.random.default_rng(7)
    if which == "bvh":
        rr, _ = bvh_rig
        rm = rigs.detect(rr.bone_names)
    else:
        obj = object_matrix(0.7, (3, -2, 0.5), 1.7, angle_x=0.2) if which == "tpose_moved" else None
        drop = ("Neck", "Shoulder_L", "Toes_R") if which == "tpose_partial" else ()
        rr, rm = tpose_rig(rolls_seed=1, obj=obj, drop=drop)
    pose = random_pose(rr, rng)
    rt = Retargeter(rm, rr)
    local, hips = rt.to_canonical(pose)
    back = rt.from_canonical(local, hips, reference_pose_matrices=pose)
    assert np.abs(back - pose).max() < 1e-5                                # every bone, mapped or not
    mapped = list(rt.mapped_bones)
    plain = rt.from_canonical(local, hips)                                 # reference = rest
    R0, R1 = pose[:, mapped, :3, :3], plain[:, mapped, :3, :3]
    assert np.abs(R0 - R1).max() < 1e-5                                    # rotations do not need the reference
    hb = rt.bone_of_joint[0]
    assert np.abs(plain[:, hb, :3, 3] - pose[:, hb, :3, 3]).max() < 1e-5


def test_canonical_rig_canonical_is_exact_for_fully_mapped_rigs(walk):
    _, m = walk
    rr, rm = tpose_rig(rolls_seed=2, obj=object_matrix(-1.1, (1, 2, 0), 0.5))
    rt = Retargeter(rm, rr)
    pose = rt.from_canonical(m.local_rot, m.world_pos[:, 0])
    local, hips = rt.to_canonical(pose)
    assert quat.angle_between(local, m.local_rot).max() < 1e-6
    assert np.abs(hips - m.world_pos[:, 0]).max() < 1e-9


def _world_heads(rt: Retargeter, pose):
    return (pose[..., :, 3] @ rt.rest.object_matrix.T)[..., :3]


def _chain_pairs(rt):
    """(joint, its first child) pairs with both mapped: the canonical bones whose direction the rig must copy.

    (Rig bones between them that are not mapped, like Mixamo's Spine1, are carried rigidly.)
    """
    out = []
    for j in range(SKELETON.n_joints):
        c = (SKELETON.children(j) or [-1])[0]
        if c >= 0 and rt.bone_of_joint[j] >= 0 and rt.bone_of_joint[c] >= 0:
            out.append((j, c))
    return out


@pytest.mark.parametrize("drop", [(), ("Neck", "Chest", "Shoulder_R")])
def test_tpose_rig_follows_canonical_bone_directions(walk, drop):
    """Driven by the canonical walk, every mapped bone of a T-pose rig points where the canonical bone points."""
    _, m = walk
    rr, rm = tpose_rig(rolls_seed=4, obj=object_matrix(0.3, (0.5, 0, 0), 1.3), drop=drop)
    rt = Retargeter(rm, rr)
    assert rt.reference_kind == "aligned"
    pose = rt.from_canonical(m.local_rot, m.world_pos[:, 0])
    heads = _world_heads(rt, pose)
    canon, _ = quat.fk(m.local_rot, m.world_pos[:, 0], SKELETON.offsets, SKELETON.parents)
    worst = 0.0
    for j, c in _chain_pairs(rt):
        u = to_blender(canon[:, c] - canon[:, j])
        v = heads[:, rt.bone_of_joint[c]] - heads[:, rt.bone_of_joint[j]]
        cos = np.sum(u * v, -1) / np.linalg.norm(u, axis=-1) / np.linalg.norm(v, axis=-1)
        worst = max(worst, float(np.degrees(np.arccos(np.clip(cos, -1, 1))).max()))
    assert len(_chain_pairs(rt)) == (12 if drop else 16) and worst < 1e-4
    # the hips follow the canonical hips in world space, scaled by the hip-height ratio
    hb = rt.bone_of_joint[0]
    assert np.abs(heads[:, hb] - rt.points_from_canonical(m.world_pos[:, 0])).max() < 1e-9


def test_twist_faces_forward_and_feet_stay_on_the_ground(walk):
    """The reference twist puts the canonical forward on the rig's forward (-Y in Blender) and the feet down."""
    _, m = walk
    rr, rm = tpose_rig(rolls_seed=5)
    rt = Retargeter(rm, rr)
    # rest pose in, canonical out: the character faces the rig's forward (-Y in Blender = +Z internal)
    local, hips = rt.to_canonical(rr.rest_matrices[None])
    wp, _ = quat.fk(local, hips, SKELETON.offsets, SKELETON.parents)
    fwd = motion.raw_facing(wp)[0]
    assert fwd @ np.array([0, 0, 1.0]) > 0.99
    # arms stretched sideways, legs straight down, on the rig's left and right
    L, R = SKELETON.index("Hand_L"), SKELETON.index("Hand_R")
    assert wp[0, L, 0] - wp[0, SKELETON.index("UpperArm_L"), 0] > 0.4
    assert wp[0, R, 0] - wp[0, SKELETON.index("UpperArm_R"), 0] < -0.4
    toes = wp[0, list(SKELETON.indices(("Toes_L", "Toes_R"))), 1]
    assert np.all(toes < 0.12)
    # driving the rig with the walk keeps its feet near the ground and the head up
    pose = rt.from_canonical(m.local_rot, m.world_pos[:, 0])
    heads = _world_heads(rt, pose)
    foot = heads[:, [rt.bone_of_joint[SKELETON.index(n)] for n in ("Foot_L", "Foot_R")], 2]
    assert foot.min() > -0.05 and np.median(foot.min(1)) < 0.15
    assert np.all(heads[:, rt.bone_of_joint[SKELETON.index("Head")], 2] > 1.3)


def test_leg_twist_keeps_the_knee_hinge_sideways(walk):
    """The rig's thigh axis that points sideways at rest stays the knee's hinge axis during the walk.

    Bone directions alone do not fix the twist; a wrong twist would turn this axis into the leg's plane.
    """
    _, m = walk
    rr, rm = tpose_rig(rolls_seed=12, obj=object_matrix(0.8, (1, 1, 0), 1.0))
    rt = Retargeter(rm, rr)
    pose = rt.from_canonical(m.local_rot, m.world_pos[:, 0])
    heads = _world_heads(rt, pose)
    W = rr.object_matrix[:3, :3]
    for s in ("L", "R"):
        thigh, shin, foot = (rt.bone_of_joint[SKELETON.index(f"{n}_{s}")] for n in ("UpperLeg", "LowerLeg", "Foot"))
        side_world_rest = W @ np.array([1.0, 0, 0])                           # the character's left at rest
        side_local = rr.rest_matrices[thigh, :3, :3].T @ (W.T @ side_world_rest)
        side_now = np.einsum("ij,fjk,k->fi", W, pose[:, thigh, :3, :3], side_local)
        a = heads[:, shin] - heads[:, thigh]
        b = heads[:, foot] - heads[:, shin]
        n = np.cross(a, b)
        sine = np.linalg.norm(n, axis=-1) / np.linalg.norm(a, axis=-1) / np.linalg.norm(b, axis=-1)
        bent = sine > np.sin(np.radians(20))
        assert bent.sum() > 10
        cos = np.abs(np.sum(n * side_now, -1)) / np.linalg.norm(n, axis=-1) / np.linalg.norm(side_now, axis=-1)
        assert np.median(cos[bent]) > 0.9, s


def test_object_transform_does_not_change_world_motion(walk):
    """Same canonical motion -> same world motion, whether the armature object is moved/rotated or not."""
    _, m = walk
    rr0, rm = tpose_rig(rolls_seed=6)
    rt0 = Retargeter(rm, rr0)
    W = object_matrix(1.2, (4, -3, 0), 1.0)
    # the second object holds the same rig placed identically in world space: armature data moved by W^-1
    rest1 = np.linalg.inv(W) @ rr0.rest_matrices
    rt1 = Retargeter(rm, RigRest(rr0.bone_names, rr0.parents, rest1, W))
    p0 = rt0.from_canonical(m.local_rot, m.world_pos[:, 0])
    p1 = rt1.from_canonical(m.local_rot, m.world_pos[:, 0])
    assert np.abs(_world_heads(rt0, p0) - _world_heads(rt1, p1)).max() < 1e-9
    assert rt0.scale == pytest.approx(rt1.scale)


def test_scale_stands_the_rest_ankles_on_the_canonical_floor():
    """The rest pose read back: ankles at the canonical planted height, hips at the reference pose's height
    above them; twice the size (or half the object scale) halves the scale and keeps the canonical pose."""
    rr, rm = tpose_rig(size=2.0)
    rt = Retargeter(rm, rr)
    local, hips = rt.to_canonical(rr.rest_matrices[None])
    wp, _ = quat.fk(local, hips, SKELETON.offsets, SKELETON.parents)
    ankles = wp[0, SKELETON.indices(("Foot_L", "Foot_R")), 1]
    assert ankles.mean() == pytest.approx(STANCE_ANKLE_HEIGHT, abs=1e-9)
    rr1, _ = tpose_rig(size=1.0)
    assert Retargeter(rm, rr1).scale == pytest.approx(2.0 * rt.scale)
    rr2, _ = tpose_rig(size=2.0, obj=object_matrix(scale=0.5))
    rt2 = Retargeter(rm, rr2)
    assert rt2.scale == pytest.approx(2.0 * rt.scale)
    np.testing.assert_allclose(rt2.to_canonical(rr2.rest_matrices[None])[1], hips, atol=1e-9)


def test_unmapped_joints_hold_their_reference_pose():
    rr, rm = tpose_rig(rolls_seed=8, drop=("Neck", "Toes_L"))
    rt = Retargeter(rm, rr)
    local, _ = rt.to_canonical(random_pose(rr, np.random.default_rng(9)))
    for name in ("Neck", "Toes_L"):
        j = SKELETON.index(name)
        p = SKELETON.parents[j]
        ref = quat.from_matrix(rt.reference_world_rot[p].T @ rt.reference_world_rot[j])
        assert quat.angle_between(local[:, j], ref[None]).max() < 1e-6


def test_twist_axes_match_the_training_data(walk):
    """In the data, each joint's TWIST_AXES local axis points (perpendicular to the bone) to forward or left."""
    _, m = walk
    fwd = quat.rotate(m.root_rot, np.array([0, 0, 1.0]))
    left = np.cross(np.array([0, 1.0, 0]), fwd)
    for j, name in enumerate(SKELETON.names):
        axis, sem = TWIST_AXES[name]
        target = fwd if sem == "forward" else left
        local = quat.inv_rotate(m.world_rot[:, j], target).mean(0)
        bone = (SKELETON.offsets[SKELETON.children(j)[0]] if SKELETON.children(j) else SKELETON.offsets[j])
        bone = bone / np.linalg.norm(bone)
        perp = local - (local @ bone) * bone
        ang = np.degrees(np.arccos(perp @ np.array(axis) / np.linalg.norm(perp)))
        assert ang < 40, (name, ang)


def test_basis_and_pose_are_inverse():
    rr, _ = tpose_rig(rolls_seed=10)
    rng = np.random.default_rng(11)
    basis = np.tile(np.eye(4), (3, len(rr.bone_names), 1, 1))
    basis[..., :3, :3] = random_rotations(rng, basis.shape[:2], 2.0)
    basis[..., :3, 3] = rng.normal(size=basis.shape[:2] + (3,))
    assert np.abs(basis_from_pose(rr, pose_from_basis(rr, basis)) - basis).max() < 1e-9


def test_bad_input_is_rejected_with_clear_errors():
    rr, rm = tpose_rig()
    with pytest.raises(InputError, match="Hand_L"):
        Retargeter(with_bone(rm, "Hand_L", None), rr)
    with pytest.raises(InputError, match="does not have"):
        Retargeter(with_bone(rm, "Head", "NoSuchBone"), rr)
    with pytest.raises(InputError, match="more than one"):
        Retargeter(with_bone(rm, "Head", rm.bones["Neck"]), rr)
    rt = Retargeter(rm, rr)
    with pytest.raises(InputError, match=r"\(F, 28, 4, 4\)"):
        rt.to_canonical(np.zeros((2, 3, 4, 4)))
    pose = random_pose(rr, np.random.default_rng(0), frames=2)
    pose[1, rt.bone_of_joint[3], 0, 0] = np.nan
    with pytest.raises(InputError, match="NaN"):
        rt.to_canonical(pose)
    with pytest.raises(InputError, match="reference pose"):
        rt.from_canonical(quat.identity((2, SKELETON.n_joints)), np.zeros((2, 3)), np.zeros((5, 4, 4)))
    with pytest.raises(InputError, match="degenerate"):
        RigRest(rr.bone_names, rr.parents, rr.rest_matrices, np.zeros((4, 4)))
