"""Humanoid rigs with the training skeleton's bone lengths, as plain numpy data (no bpy).

:func:`humanoid` builds (name, parent, head, tail) bones in Blender coordinates (Z up, metres, facing -Y,
left on +X): T- or A-pose, legs scaled, ankles raised, with the extra bones real rigs have (a root above
the hips, IK targets and knee poles under the root, an extra spine bone, twist bones, fingers, a tail, eyes,
a head-top end bone, props).  ``NAMINGS`` spells the 21 joints (and the extras) the way rig families do.
"""
from __future__ import annotations

import numpy as np

from model_runtime.skeleton import SKELETON

_L = {n: float(np.linalg.norm(SKELETON.offsets[SKELETON.index(n)])) for n in SKELETON.names}


def _sided(table):
    """{"UpperArm": "b_{s}_uparm"} with s in ("l", "r") given as a pair -> joint -> name."""
    out = {}
    for joint, spell in table.items():
        if isinstance(spell, tuple):                       # (left name, right name)
            out[f"{joint}_L"], out[f"{joint}_R"] = spell
        else:
            out[joint] = spell
    return out


def _pair(fmt, left, right):
    return fmt.format(s=left), fmt.format(s=right)


def _naming(hips, spine, chest, neck, head, fmt: dict, left, right):
    t = {"Hips": hips, "Spine": spine, "Chest": chest, "Neck": neck, "Head": head}
    for joint, f in fmt.items():
        t[joint] = _pair(f, left, right)
    return _sided(t)


NAMINGS = {
    "b_lr": _naming("b_root_hips", "b_spine0", "b_spine2", "b_neck", "b_head", {
        "Shoulder": "b_{s}_shoulder", "UpperArm": "b_{s}_uparm", "LowerArm": "b_{s}_forearm", "Hand": "b_{s}_wrist",
        "UpperLeg": "b_{s}_upleg", "LowerLeg": "b_{s}_leg", "Foot": "b_{s}_foot", "Toes": "b_{s}_toe"}, "l", "r"),
    "prefix_lr": _naming("pelvis", "spine_a", "spine_c", "neck", "head", {
        "Shoulder": "{s}_clav", "UpperArm": "{s}_arm", "LowerArm": "{s}_elbow", "Hand": "{s}_palm",
        "UpperLeg": "{s}_hip", "LowerLeg": "{s}_knee", "Foot": "{s}_ankle", "Toes": "{s}_ball"}, "l", "r"),
    "suffix_lr": _naming("root_x", "torso1", "torso3", "kubi", "atama", {
        "Shoulder": "collar_{s}", "UpperArm": "humerus_{s}", "LowerArm": "ulna_{s}", "Hand": "manus_{s}",
        "UpperLeg": "femur_{s}", "LowerLeg": "tibia_{s}", "Foot": "pes_{s}", "Toes": "digits_{s}"}, "l", "r"),
    "dot_LR": _naming("cog", "back.01", "back.03", "neck.01", "skull", {
        "Shoulder": "clav.{s}", "UpperArm": "arm_up.{s}", "LowerArm": "arm_low.{s}", "Hand": "paw.{s}",
        "UpperLeg": "leg_up.{s}", "LowerLeg": "leg_low.{s}", "Foot": "foot.{s}", "Toes": "toe.{s}"}, "L", "R"),
    "max_biped": _naming("Bip01 Pelvis", "Bip01 Spine", "Bip01 Spine2", "Bip01 Neck", "Bip01 Head", {
        "Shoulder": "Bip01 {s} Clavicle", "UpperArm": "Bip01 {s} UpperArm", "LowerArm": "Bip01 {s} Forearm",
        "Hand": "Bip01 {s} Hand", "UpperLeg": "Bip01 {s} Thigh", "LowerLeg": "Bip01 {s} Calf",
        "Foot": "Bip01 {s} Foot", "Toes": "Bip01 {s} Toe0"}, "L", "R"),
    "character_creator": _naming("CC_Base_Hip", "CC_Base_Waist", "CC_Base_Spine02", "CC_Base_NeckTwist01",
                                 "CC_Base_Head", {
        "Shoulder": "CC_Base_{s}_Clavicle", "UpperArm": "CC_Base_{s}_Upperarm", "LowerArm": "CC_Base_{s}_Forearm",
        "Hand": "CC_Base_{s}_Hand", "UpperLeg": "CC_Base_{s}_Thigh", "LowerLeg": "CC_Base_{s}_Calf",
        "Foot": "CC_Base_{s}_Foot", "Toes": "CC_Base_{s}_ToeBase"}, "L", "R"),
    "vroid": _naming("J_Bip_C_Hips", "J_Bip_C_Spine", "J_Bip_C_UpperChest", "J_Bip_C_Neck", "J_Bip_C_Head", {
        "Shoulder": "J_Bip_{s}_Shoulder", "UpperArm": "J_Bip_{s}_UpperArm", "LowerArm": "J_Bip_{s}_LowerArm",
        "Hand": "J_Bip_{s}_Hand", "UpperLeg": "J_Bip_{s}_UpperLeg", "LowerLeg": "J_Bip_{s}_LowerLeg",
        "Foot": "J_Bip_{s}_Foot", "Toes": "J_Bip_{s}_ToeBase"}, "L", "R"),
    "daz_genesis": _naming("hip", "abdomenLower", "chestUpper", "neckLower", "head", {
        "Shoulder": "{s}Collar", "UpperArm": "{s}ShldrBend", "LowerArm": "{s}ForearmBend", "Hand": "{s}Hand",
        "UpperLeg": "{s}ThighBend", "LowerLeg": "{s}Shin", "Foot": "{s}Foot", "Toes": "{s}Toe"}, "l", "r"),
    "unity_humanoid": _naming("Hips", "Spine", "UpperChest", "Neck", "Head", {
        "Shoulder": "{s}Shoulder", "UpperArm": "{s}UpperArm", "LowerArm": "{s}LowerArm", "Hand": "{s}Hand",
        "UpperLeg": "{s}UpperLeg", "LowerLeg": "{s}LowerLeg", "Foot": "{s}Foot", "Toes": "{s}Toes"},
        "Left", "Right"),
    "japanese": _naming("下半身", "上半身", "上半身2", "首", "頭", {
        "Shoulder": "{s}肩", "UpperArm": "{s}腕", "LowerArm": "{s}ひじ", "Hand": "{s}手首",
        "UpperLeg": "{s}足", "LowerLeg": "{s}ひざ", "Foot": "{s}足首", "Toes": "{s}つま先"}, "左", "右"),
}
"""Rig family -> canonical joint -> bone name.  None of these is matched fully by a name preset."""

NUMBERED = "numbered"
"""A naming where every bone (joints and extras) is ``bone_###`` in a shuffled order."""


def humanoid(naming: str = "b_lr", leg_scale: float = 1.0, arm_down_deg: float = 0.0, ankle_raise: float = 0.0,
             extras: bool = True, seed: int = 0, hips_raise: float = 0.0):
    """-> (bones: list of (name, parent, head (3,), tail (3,)), joint -> bone name).

    leg_scale: thigh and shin lengths times this; arm_down_deg: 0 = T-pose, 45 = A-pose (legs then spread
    5 degrees too); ankle_raise: metres added to the ankle height (longer foot drop to the toes); hips_raise:
    metres the Hips bone's head sits above the training skeleton's (above the hip joints, as in game rigs).
    """
    up, fwd = np.array([0.0, 0.0, 1.0]), np.array([0.0, -1.0, 0.0])
    bones = []

    def add(key, parent, head, tail):
        bones.append([key, parent, np.asarray(head, float), np.asarray(tail, float)])
        return key

    thigh, shin = _L["LowerLeg_L"] * leg_scale, _L["Foot_L"] * leg_scale
    hip_drop, hip_side = 0.0219, 0.0647
    spread = np.radians(5.0 if arm_down_deg else 0.0)
    ankle_z = 0.035 + 0.075 + ankle_raise
    leg_dir = lambda x: np.array([x * np.sin(spread), 0.0, -np.cos(spread)])  # noqa: E731
    hip_drop += hips_raise
    hips_z = ankle_z + hip_drop + (thigh + shin) * np.cos(spread)
    hips = np.array([0.0, 0.0, hips_z])
    add("root", None, [0, 0, 0], [0, 0.25, 0])
    add("Hips", "root", hips, hips + up * 0.1)
    spine_top = hips + up * _L["Spine"]
    add("Spine", "Hips", hips, hips + up * _L["Spine"] * 0.5)
    add("SpineMid", "Spine", hips + up * _L["Spine"] * 0.5, spine_top)
    chest = spine_top
    neck = chest + up * _L["Neck"]
    head = neck + up * _L["Head"]
    add("Chest", "SpineMid", chest, neck)
    add("Neck", "Chest", neck, head)
    add("Head", "Neck", head, head + up * 0.2)
    add("HeadTop", "Head", head + up * 0.2, head + up * 0.23)
    for side, x in (("L", 1.0), ("R", -1.0)):
        shoulder = chest + up * 0.13 + np.array([x * 0.02, 0.0, 0.0])
        arm = shoulder + np.array([x * 0.03 + x * _L["UpperArm_L"], 0.0, 0.0])
        a = np.radians(arm_down_deg)
        along = np.array([x * np.cos(a), 0.0, -np.sin(a)])
        elbow = arm + along * _L["LowerArm_L"]
        wrist = elbow + along * _L["Hand_L"]
        hand_end = wrist + along * 0.09
        add(f"Shoulder_{side}", "Chest", shoulder, arm)
        add(f"UpperArm_{side}", f"Shoulder_{side}", arm, elbow)
        add(f"LowerArm_{side}", f"UpperArm_{side}", elbow, wrist)
        add(f"Hand_{side}", f"LowerArm_{side}", wrist, hand_end)
        hip = hips + np.array([x * hip_side, 0.0, -hip_drop])
        knee = hip + leg_dir(x) * thigh
        ankle = knee + leg_dir(x) * shin
        ball = np.array([ankle[0], -0.11, 0.035])
        add(f"UpperLeg_{side}", "Hips", hip, knee)
        add(f"LowerLeg_{side}", f"UpperLeg_{side}", knee, ankle)
        add(f"Foot_{side}", f"LowerLeg_{side}", ankle, ball)
        add(f"Toes_{side}", f"Foot_{side}", ball, ball + fwd * 0.06)
        if not extras:
            continue
        add(f"ToesEnd_{side}", f"Toes_{side}", ball + fwd * 0.06, ball + fwd * 0.08)
        add(f"UpperArmTwist_{side}", f"UpperArm_{side}", (arm + elbow) / 2, elbow)
        add(f"LowerArmTwist_{side}", f"LowerArm_{side}", (elbow + wrist) / 2, wrist)
        add(f"UpperLegTwist_{side}", f"UpperLeg_{side}", (hip + knee) / 2, knee)
        for f, (dy, length) in enumerate(((-0.035, 0.03), (-0.02, 0.035), (0.0, 0.038), (0.015, 0.036),
                                          (0.03, 0.03))):
            parent, p = f"Hand_{side}", wrist + along * 0.09 + np.array([0.0, dy, 0.0])
            if f == 0:
                p = wrist + along * 0.03 + np.array([0.0, -0.03, -0.01])
            for k in range(3):
                q = p + along * length
                parent = add(f"Finger{f}{k}_{side}", parent, p, q)
                p = q
        add(f"Eye_{side}", "Head", head + np.array([x * 0.03, -0.08, 0.07]), head + np.array([x * 0.03, -0.1, 0.07]))
        add(f"FootIK_{side}", "root", ankle, ankle + fwd * 0.1)
        add(f"KneePole_{side}", "root", knee + fwd * 0.5, knee + fwd * 0.6)
    if extras:
        p = hips + np.array([0.0, 0.08, -0.05])
        parent = "Hips"
        for k in range(5):
            q = p + np.array([0.0, 0.12, -0.1])
            parent = add(f"Tail{k}", parent, p, q)
            p = q
        wrist_r = [b for b in bones if b[0] == "Hand_R"][0][2]
        add("Sword", "Hand_R", wrist_r + np.array([-0.05, 0.0, 0.0]), wrist_r + np.array([-0.05, -0.9, 0.0]))
        add("Crate", None, [0.8, 0.5, 0.0], [0.8, 0.5, 0.4])
    return _rename(bones, naming, seed)


def _rename(bones, naming, seed):
    rng = np.random.default_rng(seed)
    joints = set(SKELETON.names)
    if naming == NUMBERED:
        numbers = rng.permutation(len(bones)) + 1
        table = {b[0]: f"bone_{n:03d}" for b, n in zip(bones, numbers, strict=False)}
    else:
        spell = NAMINGS[naming]
        table = {}
        for key, *_ in bones:
            if key in joints:
                table[key] = spell[key]
            else:                                            # extras: prefixed with the family's hips name
                table[key] = f"{spell['Hips']}_{key}"
    renamed = [(table[n], None if p is None else table[p], h, t) for n, p, h, t in bones]
    order = rng.permutation(len(renamed))
    return [renamed[i] for i in order], {j: table[j] for j in SKELETON.names}
