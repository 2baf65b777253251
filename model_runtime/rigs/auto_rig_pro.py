"""Auto-Rig Pro: deform bones (``root.x``, ``arm_stretch.l`` ...) or FK controls (``c_arm_fk.l`` ...).

As with Rigify, the deform bones follow the controls through constraints; write
animation through the FK controls (preset ``auto_rig_pro_fk``).
"""
from .preset import RigPreset, sided

PRESET = RigPreset(
    name="auto_rig_pro",
    label="Auto-Rig Pro (deform bones)",
    candidates=sided({
        "Hips": ("root.x",),
        "Spine": ("spine_01.x",),
        "Chest": ("spine_03.x", "spine_02.x"),
        "Neck": ("neck.x",),
        "Head": ("head.x",),
        "Shoulder_{s}": ("shoulder.{s}",),
        "UpperArm_{s}": ("arm_stretch.{s}",),
        "LowerArm_{s}": ("forearm_stretch.{s}",),
        "Hand_{s}": ("hand.{s}",),
        "UpperLeg_{s}": ("thigh_stretch.{s}",),
        "LowerLeg_{s}": ("leg_stretch.{s}",),
        "Foot_{s}": ("foot.{s}",),
        "Toes_{s}": ("toes_01.{s}",),
    }, left="l", right="r"),
)

FK_PRESET = RigPreset(
    name="auto_rig_pro_fk",
    label="Auto-Rig Pro (FK controls)",
    candidates=sided({
        "Hips": ("c_root.x",),
        "Spine": ("c_spine_01.x",),
        "Chest": ("c_spine_03.x", "c_spine_02.x"),
        "Neck": ("c_neck.x",),
        "Head": ("c_head.x",),
        "Shoulder_{s}": ("c_shoulder.{s}",),
        "UpperArm_{s}": ("c_arm_fk.{s}",),
        "LowerArm_{s}": ("c_forearm_fk.{s}",),
        "Hand_{s}": ("c_hand_fk.{s}",),
        "UpperLeg_{s}": ("c_thigh_fk.{s}",),
        "LowerLeg_{s}": ("c_leg_fk.{s}",),
        "Foot_{s}": ("c_foot_fk.{s}",),
        "Toes_{s}": ("c_toes_fk.{s}",),
    }, left="l", right="r"),
)
