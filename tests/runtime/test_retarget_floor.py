"""The rig's floor is the model's: a rig standing in its rest pose reaches the model with its ankles where the
training skeleton's planted ankles are, and planted canonical feet land on the rig's rest ankle height, for
any proportions (legs 0.8x-1.25x, raised ankles, a Hips bone above the hip joints), A-pose, bone rolls and a
Y-up armature under a rotated object."""
from __future__ import annotations

import numpy as np
import pytest

from model_runtime import motion, quat, rigs
from model_runtime.floor import (STANCE_ANKLE_HEIGHT, STANCE_TOE_HEIGHT, TOE_FORWARD_LOCAL, foot_clearance,
                                 keys_floor)
from model_runtime.retarget import Retargeter, RigRest
from model_runtime.rigs import RigGeometry
from model_runtime.skeleton import SKELETON
from training import bvh
from tests.runtime.humanoid_rigs import humanoid
from tests.runtime.rig_fixtures import FIXTURES, MIXAMO_TPOSE, make_rest

TAKES = ("walk.bvh", "run.bvh", "wave.bvh")
FLOOR_TOLERANCE = 0.01    # m on the rig
RIGS = {
    "mixamo": None,
    "training_lengths": {},
    "short_legs": {"leg_scale": 0.8},
    "long_legs": {"leg_scale": 1.25},
    "high_ankles": {"ankle_raise": 0.05},
    "hips_bone_10cm_up": {"hips_raise": 0.10},
    "a_pose": {"arm_down_deg": 45.0},
}
Y_UP_OBJECT = np.array([[1.0, 0, 0, 0], [0, 0, -1.0, 0], [0, 1.0, 0, 0], [0, 0, 0, 1.0]])
"""An FBX import's object matrix: armature data Y up, rotated 90 degrees about X into Blender's Z up."""


def _planted(take):
    m = motion.from_bvh(bvh.read_bvh(FIXTURES / take))
    masks = {s: m.contacts[:, list(SKELETON.contact_joints).index(SKELETON.index(f"Foot_{s}"))] > 0.5 for s in "LR"}
    return m, masks


def test_stance_heights_are_the_training_takes_medians():
    ankles, toes = [], []
    for take in TAKES:
        m, masks = _planted(take)
        ankles += [m.world_pos[c, SKELETON.index(f"Foot_{s}"), 1] for s, c in masks.items()]
        toes += [m.world_pos[c, SKELETON.index(f"Toes_{s}"), 1] for s, c in masks.items()]
    assert np.median(np.concatenate(ankles)) == pytest.approx(STANCE_ANKLE_HEIGHT, abs=0.002)
    assert np.median(np.concatenate(toes)) == pytest.approx(STANCE_TOE_HEIGHT, abs=0.002)


def test_toe_forward_is_the_planted_toes_direction_along_the_floor():
    """floor.TOE_FORWARD_LOCAL: in each Toes joint's frame, the direction of the foot's line projected on the
    floor while the foot is planted (median over the takes' contact frames), within 0.03."""
    for i, s in enumerate("LR"):
        local = []
        for take in TAKES:
            m, masks = _planted(take)
            R = quat.to_matrix(quat.fk(m.local_rot, m.world_pos[:, 0], SKELETON.offsets, SKELETON.parents)[1])
            toe, foot = SKELETON.index(f"Toes_{s}"), SKELETON.index(f"Foot_{s}")
            c = masks[s]
            line = m.world_pos[c, toe] - m.world_pos[c, foot]
            line[:, 1] = 0.0
            line /= np.linalg.norm(line, axis=-1, keepdims=True)
            local.append(np.einsum("fji,fj->fi", R[c, toe], line))
        median = np.median(np.concatenate(local), axis=0)
        np.testing.assert_allclose(median, TOE_FORWARD_LOCAL[i], atol=0.03)
        assert np.linalg.norm(TOE_FORWARD_LOCAL[i]) == pytest.approx(1.0, abs=1e-3)


def test_keys_floor_is_where_standing_keys_stand():
    m, _ = _planted("walk.bvh")
    keys = m.world_pos[[0, 40]]
    floor = keys_floor(keys)
    clear = foot_clearance(keys[:, [SKELETON.index("Foot_L"), SKELETON.index("Foot_R")], 1],
                           keys[:, [SKELETON.index("Toes_L"), SKELETON.index("Toes_R")], 1])
    assert floor == pytest.approx(clear.min(axis=1).min()) and abs(floor) < 0.02
    lifted = keys + np.array([0.0, 0.2, 0.0])            # both keys in the air: no floor to hold the feet on
    assert keys_floor(lifted) is None
    assert keys_floor(keys + np.array([0.0, 0.03, 0.0])) == pytest.approx(floor + 0.03)   # a raised floor


def _rig(kind: str, y_up: bool):
    bones = list(MIXAMO_TPOSE) if RIGS[kind] is None else humanoid("b_lr", **RIGS[kind])[0]
    names = [b[0] for b in bones]
    g = RigGeometry(names, [-1 if b[1] is None else names.index(b[1]) for b in bones],
                    np.array([b[2] for b in bones]), np.array([b[3] for b in bones]))
    rig_map = rigs.detect(names, g)
    assert not rig_map.missing_required
    names, parents, rest = make_rest(bones, np.random.default_rng(len(kind)).uniform(-3, 3, len(bones)))
    obj = np.eye(4)
    if y_up:
        obj = Y_UP_OBJECT
        rest = np.linalg.inv(obj) @ rest
    return RigRest(names, parents, rest, obj), rig_map


@pytest.mark.parametrize("y_up", [False, True], ids=["z_up", "y_up_object"])
@pytest.mark.parametrize("kind", sorted(RIGS))
def test_planted_feet_land_on_the_rigs_floor(kind, y_up):
    rr, rig_map = _rig(kind, y_up)
    rt = Retargeter(rig_map, rr, feet="stance")
    ankles_bones = [rt.bone_of_joint[SKELETON.index(f"Foot_{s}")] for s in "LR"]
    world_rest = rr.object_matrix @ rr.rest_matrices
    rest_ankle_z = world_rest[ankles_bones, 2, 3]
    # the rest pose read: canonical ankles at the planted height
    local, hips = rt.to_canonical(rr.rest_matrices[None])
    wp, _ = quat.fk(local, hips, SKELETON.offsets, SKELETON.parents)
    assert wp[0, SKELETON.indices(("Foot_L", "Foot_R")), 1].mean() == pytest.approx(STANCE_ANKLE_HEIGHT, abs=0.002)
    # planted canonical feet of real takes: on the rig's rest ankle height
    for take in TAKES:
        m, masks = _planted(take)
        pose = rr.object_matrix @ rt.from_canonical(m.local_rot, m.world_pos[:, 0])
        for i, (s, c) in enumerate(masks.items()):
            canon_err = np.median(m.world_pos[c, SKELETON.index(f"Foot_{s}"), 1]) - STANCE_ANKLE_HEIGHT
            rig_err = np.median(pose[c, ankles_bones[i], 2, 3]) - rest_ankle_z[i]
            assert abs(rig_err - canon_err / rt.scale) < FLOOR_TOLERANCE, (take, s, rig_err, canon_err)
