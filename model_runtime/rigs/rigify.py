"""Rigify: the human meta-rig, and a generated rig's deform (DEF-) or FK control bones.

The DEF- bones carry the deformation and are driven by constraints: read them,
but keys written to them have no effect.  To write animation on a generated rig,
use the FK controls (preset ``rigify_fk``) with the limbs switched to FK.
"""
from .preset import RigPreset, sided

_META = {
    "Hips": ("spine",),
    "Spine": ("spine.001",),
    "Chest": ("spine.003", "spine.002"),
    "Neck": ("spine.004",),
    "Head": ("spine.006", "spine.005"),
    "Shoulder_{s}": ("shoulder.{s}",),
    "UpperArm_{s}": ("upper_arm.{s}",),
    "LowerArm_{s}": ("forearm.{s}",),
    "Hand_{s}": ("hand.{s}",),
    "UpperLeg_{s}": ("thigh.{s}",),
    "LowerLeg_{s}": ("shin.{s}",),
    "Foot_{s}": ("foot.{s}",),
    "Toes_{s}": ("toe.{s}",),
}

META_PRESET = RigPreset(name="rigify_meta", label="Rigify meta-rig", candidates=sided(_META))

DEF_PRESET = RigPreset(
    name="rigify",
    label="Rigify (generated, DEF- bones)",
    candidates=sided({j: tuple("DEF-" + n for n in names) for j, names in _META.items()}),
)

FK_PRESET = RigPreset(
    name="rigify_fk",
    label="Rigify (generated, FK controls)",
    candidates=sided({
        "Hips": ("torso",),
        "Spine": ("spine_fk.001", "spine_fk"),
        "Chest": ("chest", "spine_fk.003", "spine_fk.002"),
        "Neck": ("neck",),
        "Head": ("head",),
        "Shoulder_{s}": ("shoulder.{s}",),
        "UpperArm_{s}": ("upper_arm_fk.{s}",),
        "LowerArm_{s}": ("forearm_fk.{s}",),
        "Hand_{s}": ("hand_fk.{s}",),
        "UpperLeg_{s}": ("thigh_fk.{s}",),
        "LowerLeg_{s}": ("shin_fk.{s}",),
        "Foot_{s}": ("foot_fk.{s}",),
        "Toes_{s}": ("toe_fk.{s}", "toe.{s}"),
    }),
)
