"""The Unreal Engine mannequin skeleton: UE4 (``spine_01..03``) and UE5 Manny/Quinn (``spine_01..05``)."""
from .preset import RigPreset, sided

PRESET = RigPreset(
    name="unreal",
    label="Unreal mannequin (UE4 / UE5)",
    candidates=sided({
        "Hips": ("pelvis",),
        "Spine": ("spine_01",),
        "Chest": ("spine_05", "spine_03"),
        "Neck": ("neck_01",),
        "Head": ("head",),
        "Shoulder_{s}": ("clavicle_{s}",),
        "UpperArm_{s}": ("upperarm_{s}",),
        "LowerArm_{s}": ("lowerarm_{s}",),
        "Hand_{s}": ("hand_{s}",),
        "UpperLeg_{s}": ("thigh_{s}",),
        "LowerLeg_{s}": ("calf_{s}",),
        "Foot_{s}": ("foot_{s}",),
        "Toes_{s}": ("ball_{s}",),
    }, left="l", right="r"),
)
