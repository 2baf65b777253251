"""Rig maps: auto-detection from bone names (lists in tests/runtime/data/rig_names) and missing joints."""
from __future__ import annotations

import pytest

from model_runtime import rigs
from model_runtime.rigs import OPTIONAL_JOINTS, REQUIRED_JOINTS, RigMap, detect, map_with_preset
from model_runtime.rigs.generic import split_side
from model_runtime.skeleton import SKELETON
from tests.runtime.rig_fixtures import RIG_NAMES, rig_names, with_bone

# file -> (preset, a few joints and the bone they must get)
EXPECTED = {
    "training_bvh.txt": ("canonical", {"Hips": "Hips", "LowerArm_R": "LowerArm_R", "Toes_L": "Toes_L"}),
    "mixamo.txt": ("mixamo", {"Hips": "mixamorig:Hips", "Chest": "mixamorig:Spine2", "LowerLeg_L": "mixamorig:LeftLeg",
                              "UpperLeg_L": "mixamorig:LeftUpLeg", "Hand_R": "mixamorig:RightHand",
                              "Toes_R": "mixamorig:RightToeBase"}),
    "mixamo_no_prefix.txt": ("mixamo", {"Spine": "Spine", "Chest": "Spine2", "UpperArm_L": "LeftArm",
                                        "LowerArm_L": "LeftForeArm", "Shoulder_R": "RightShoulder"}),
    "mixamo_numbered_prefix.txt": ("mixamo", {"Head": "mixamorig1:Head", "Foot_L": "mixamorig1:LeftFoot"}),
    "rigify_metarig.txt": ("rigify_meta", {"Hips": "spine", "Spine": "spine.001", "Chest": "spine.003",
                                           "Neck": "spine.004", "Head": "spine.006", "UpperArm_L": "upper_arm.L",
                                           "LowerLeg_R": "shin.R", "Toes_L": "toe.L"}),
    "rigify_generated.txt": ("rigify", {"Hips": "DEF-spine", "Head": "DEF-spine.006", "UpperArm_L": "DEF-upper_arm.L",
                                        "LowerArm_R": "DEF-forearm.R", "UpperLeg_L": "DEF-thigh.L",
                                        "LowerLeg_L": "DEF-shin.L", "Toes_R": "DEF-toe.R"}),
    "auto_rig_pro.txt": ("auto_rig_pro", {"Hips": "root.x", "Chest": "spine_03.x", "UpperArm_L": "arm_stretch.l",
                                          "LowerArm_L": "forearm_stretch.l", "UpperLeg_R": "thigh_stretch.r",
                                          "LowerLeg_R": "leg_stretch.r", "Toes_L": "toes_01.l"}),
    "unreal_ue4_mannequin.txt": ("unreal", {"Hips": "pelvis", "Spine": "spine_01", "Chest": "spine_03",
                                            "Neck": "neck_01", "Shoulder_L": "clavicle_l", "LowerArm_L": "lowerarm_l",
                                            "LowerLeg_R": "calf_r", "Toes_R": "ball_r"}),
    "unreal_ue5_manny.txt": ("unreal", {"Chest": "spine_05", "UpperArm_R": "upperarm_r", "UpperLeg_L": "thigh_l"}),
    "generic_dot_LR.txt": ("generic", {"UpperArm_L": "UpperArm.L", "LowerArm_R": "ForeArm.R", "UpperLeg_R": "Thigh.R",
                                       "LowerLeg_L": "Shin.L", "Toes_L": "Toe.L", "Hips": "Hips"}),
    "generic_underscore_LR.txt": ("generic", {"UpperArm_L": "UpperArm_L", "Hand_R": "Hand_R", "Foot_L": "Foot_L"}),
    "generic_underscore_lr.txt": ("generic", {"UpperArm_L": "upperarm_l", "Hand_R": "hand_r", "Chest": "chest"}),
    "generic_left_right.txt": ("generic", {"UpperArm_L": "LeftUpperArm", "LowerLeg_R": "RightShin",
                                           "Shoulder_L": "LeftShoulder"}),
    "generic_prefix_L_R.txt": ("generic", {"UpperArm_R": "R_UpperArm", "Foot_L": "L_Foot"}),
    "max_biped.txt": ("generic", {"Hips": "Bip01 Pelvis", "Chest": "Bip01 Spine2", "Shoulder_L": "Bip01 L Clavicle",
                                  "LowerLeg_R": "Bip01 R Calf", "Toes_L": "Bip01 L Toe0"}),
}


def test_every_name_list_has_an_expectation():
    assert sorted(p.name for p in RIG_NAMES.glob("*.txt")) == sorted(list(EXPECTED) + ["incomplete_no_hands_feet.txt"])


@pytest.mark.parametrize("file_name", sorted(EXPECTED))
def test_detects_rig_family(file_name):
    preset, spot = EXPECTED[file_name]
    names = rig_names(file_name)
    m = detect(names)
    assert m.preset == preset
    assert m.missing_required == []
    for joint, bone in spot.items():
        assert m.bones[joint] == bone, joint
    mapped = list(m.mapped().values())
    assert len(mapped) == len(set(mapped)) and set(mapped) <= set(names)
    # left joints get left bones and right joints right bones
    for j, b in m.mapped().items():
        if j.endswith(("_L", "_R")) and preset not in ("canonical",):
            other = j[:-1] + ("R" if j.endswith("L") else "L")
            assert m.bones[other] != b


def test_missing_required_joints_are_listed():
    m = detect(rig_names("incomplete_no_hands_feet.txt"))
    assert m.missing_required == ["Hand_L", "Hand_R", "Foot_L", "Foot_R"]
    names = [n for n in rig_names("mixamo.txt") if n not in ("mixamorig:LeftHand", "mixamorig:Head")]
    m = detect(names)
    assert m.preset == "mixamo" and m.missing_required == ["Head", "Hand_L"]
    assert detect(["Armature", "Bone", "Bone.001"]).missing_required == list(REQUIRED_JOINTS)


def test_optional_joints_may_be_missing():
    names = [n for n in rig_names("mixamo_no_prefix.txt") if n not in ("LeftShoulder", "RightToeBase", "Neck")]
    m = detect(names)
    assert m.missing_required == [] and m.missing_optional == ["Neck", "Shoulder_L", "Toes_R"]
    assert set(REQUIRED_JOINTS) | set(OPTIONAL_JOINTS) == set(SKELETON.names)
    assert not set(REQUIRED_JOINTS) & set(OPTIONAL_JOINTS)


def test_single_spine_bone_plays_spine():
    names = ["pelvis", "spine", "neck", "head"] + [f"{w}.{s}" for s in "LR" for w in
                                                    ("upper_arm", "forearm", "hand", "thigh", "shin", "foot")]
    m = detect(names)
    assert m.bones["Spine"] == "spine" and m.bones["Chest"] is None and m.missing_required == []


def test_twist_segments_and_fingers_are_not_mapped():
    names = rig_names("rigify_generated.txt")
    m = detect(names)
    assert not any(b.endswith(".001") and "spine" not in b for b in m.mapped().values())
    m = detect(rig_names("mixamo.txt"))
    assert "Index" not in "".join(m.mapped().values()) and "_End" not in "".join(m.mapped().values())


@pytest.mark.parametrize("name, expected", [
    ("UpperArm.L", ("upperarm", "L")), ("thigh_r", ("thigh", "R")), ("LeftForeArm", ("forearm", "L")),
    ("ArmRight", ("arm", "R")), ("R_Hand", ("hand", "R")), ("left-foot", ("foot", "L")),
    ("rig:Hips", ("hips", None)), ("Bip01 L Calf", ("calf", "L")), ("Ribs", ("ribs", None)),
    ("upper_arm.L.001", ("upperarml001", None)), ("Spine2", ("spine2", None)),
])
def test_split_side(name, expected):
    assert split_side(name) == expected


def test_rig_map_validation_and_editing():
    with pytest.raises(ValueError, match="Elbow"):
        RigMap("custom", {"Elbow": "x"})
    m = detect(rig_names("mixamo_no_prefix.txt"))
    assert set(m.bones) == set(SKELETON.names)
    e = with_bone(m, "Chest", "Spine1")
    assert e.preset == "custom" and e.bones["Chest"] == "Spine1" and m.bones["Chest"] == "Spine2"
    assert with_bone(m, "Hand_L", "").missing_required == ["Hand_L"]


def test_presets_by_name():
    names = rig_names("rigify_generated.txt")
    fk = map_with_preset("rigify_fk", names)
    assert fk.missing_required == [] and fk.bones["UpperArm_L"] == "upper_arm_fk.L" and fk.bones["Toes_R"] == "toe_fk.R"
    assert map_with_preset("auto_rig_pro_fk", rig_names("auto_rig_pro.txt")).bones["LowerLeg_L"] == "c_leg_fk.l"
    with pytest.raises(ValueError, match="unknown rig preset"):
        map_with_preset("nope", names)
    assert set(p.name for p in rigs.PRESETS) < set(rigs.PRESET_NAMES)
