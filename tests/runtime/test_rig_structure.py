"""Rig detection by structure (model_runtime.rigs.structure): every joint of humanoids built with the training
skeleton's bone lengths, named the ways no preset lists, with extra bones; left/right from geometry."""
from __future__ import annotations

import numpy as np
import pytest

from model_runtime import rigs
from model_runtime.rigs import RigGeometry, detect, detect_structure
from model_runtime.skeleton import SKELETON
from tests.runtime.humanoid_rigs import NAMINGS, NUMBERED, humanoid
from tests.runtime.rig_fixtures import MIXAMO_TPOSE

POSES = {
    "t_pose": {},
    "a_pose": {"arm_down_deg": 45.0},
    "short_legs": {"leg_scale": 0.8},
    "long_legs_high_ankles": {"leg_scale": 1.25, "ankle_raise": 0.05},
    "bare": {"extras": False},
}

NAME_PRESET_FITS = {"max_biped": "generic", "unity_humanoid": "generic"}
"""Namings the generic name preset already maps fully (the structure must agree with it)."""


def geometry(bones, rotation=None, up=(0.0, 0.0, 1.0)) -> RigGeometry:
    rotation = np.eye(3) if rotation is None else rotation
    names = [b[0] for b in bones]
    parents = [-1 if b[1] is None else names.index(b[1]) for b in bones]
    heads = np.array([b[2] for b in bones]) @ rotation.T
    tails = np.array([b[3] for b in bones]) @ rotation.T
    return RigGeometry(names, parents, heads, tails, np.asarray(up))


def _rot_z(deg):
    a = np.radians(deg)
    return np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1.0]])


@pytest.mark.parametrize("pose", sorted(POSES))
@pytest.mark.parametrize("naming", sorted(NAMINGS) + [NUMBERED])
def test_every_joint_by_structure(naming, pose):
    bones, expected = humanoid(naming, seed=len(naming), **POSES[pose])
    names = [b[0] for b in bones]
    found = detect_structure(geometry(bones))
    assert found.bones == expected
    m = detect(names, geometry(bones))
    assert m.bones == expected
    if naming in NAME_PRESET_FITS:                          # a name preset fits and wins
        assert m.preset == NAME_PRESET_FITS[naming] and not rigs._best_preset(names).missing_required
        return
    assert rigs._best_preset(names).missing_required, "a name preset already maps this rig"
    assert m.preset == "structure"
    assert m.confidence_label == "high" and set(m.confidence) == set(SKELETON.names)
    assert m.summary() == "Detected by structure: 21/21 joints, confidence high"


@pytest.mark.parametrize("turn", [0.0, 90.0, 180.0, -35.0])
def test_left_and_right_come_from_the_facing(turn):
    """The rig turned about the vertical: the same bones play the same joints (facing from the toes)."""
    bones, expected = humanoid(NUMBERED, seed=3)
    assert detect_structure(geometry(bones, _rot_z(turn))).bones == expected


def test_y_up_armature_space():
    """Positions in a Y-up space (an FBX armature before its object rotation) with up = +Y."""
    bones, expected = humanoid("b_lr")
    z_to_y = np.array([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])
    assert detect_structure(geometry(bones, z_to_y, up=(0.0, 1.0, 0.0))).bones == expected


def test_mirrored_names_keep_geometric_sides_and_lower_the_confidence():
    """Left bones named right and vice versa: the map follows the geometry and says it is unsure."""
    bones, expected = humanoid("b_lr")
    swap = {n: n.replace("b_l_", "b_tmp_").replace("b_r_", "b_l_").replace("b_tmp_", "b_r_") for n, *_ in bones}
    renamed = [(swap[n], None if p is None else swap[p], h, t) for n, p, h, t in bones]
    found = detect_structure(geometry(renamed))
    assert found.bones == {j: swap[b] for j, b in expected.items()}
    assert found.confidence["UpperLeg_L"] < 0.5 and found.confidence["Hips"] == 1.0
    assert any("other side" in note for note in found.notes)
    m = detect([b[0] for b in renamed], geometry(renamed))
    assert m.confidence_label == "low"


def test_structure_agrees_with_the_presets_on_a_mixamo_rig():
    names = [b[0] for b in MIXAMO_TPOSE]
    g = geometry(MIXAMO_TPOSE)
    by_names = detect(names)
    assert by_names.preset == "mixamo"
    assert detect_structure(g).bones == by_names.bones
    assert detect(names, g) == by_names                       # a preset that fits wins


def test_preset_missing_optional_joints_are_filled_from_the_structure():
    bones = [(n.replace("ToeBase", "Digits"), p and p.replace("ToeBase", "Digits"), h, t)
             for n, p, h, t in MIXAMO_TPOSE]
    names = [b[0] for b in bones]
    assert detect(names).bones["Toes_L"] is None
    m = detect(names, geometry(bones))
    assert m.preset == "mixamo" and (m.bones["Toes_L"], m.bones["Toes_R"]) == ("LeftDigits", "RightDigits")


def test_not_a_humanoid_maps_nothing():
    chain = [("Bone", None, np.zeros(3), np.array([0, 0, 1.0]))] + [
        (f"Bone.{i:03d}", "Bone" if i == 1 else f"Bone.{i - 1:03d}", np.array([0, 0, i]), np.array([0, 0, i + 1.0]))
        for i in range(1, 9)]
    found = detect_structure(geometry(chain))
    assert all(b is None for b in found.bones.values()) and found.confidence == {}
    m = detect([b[0] for b in chain], geometry(chain))
    assert m.missing_required == list(rigs.REQUIRED_JOINTS)


def test_one_leg_missing_is_not_a_humanoid():
    bones, _ = humanoid("b_lr", extras=False)
    kept = [b for b in bones if not b[0].startswith("b_r_") or "leg" not in b[0] and "foot" not in b[0]
            and "toe" not in b[0]]
    kept = [b for b in kept if b[1] is None or b[1] in {k[0] for k in kept}]
    assert detect_structure(geometry(kept)).bones["Hips"] is None
