"""Mixamo rigs (FBX from mixamo.com), with or without the ``mixamorig:`` namespace."""
from .preset import RigPreset, sided

PRESET = RigPreset(
    name="mixamo",
    label="Mixamo",
    candidates=sided({
        "Hips": ("Hips",),
        "Spine": ("Spine",),
        "Chest": ("Spine2", "Spine1"),
        "Neck": ("Neck",),
        "Head": ("Head",),
        "Shoulder_{s}": ("{s}Shoulder",),
        "UpperArm_{s}": ("{s}Arm",),
        "LowerArm_{s}": ("{s}ForeArm",),
        "Hand_{s}": ("{s}Hand",),
        "UpperLeg_{s}": ("{s}UpLeg",),
        "LowerLeg_{s}": ("{s}Leg",),
        "Foot_{s}": ("{s}Foot",),
        "Toes_{s}": ("{s}ToeBase",),
    }, left="Left", right="Right"),
    # "mixamorig:" is a namespace (always stripped); Blender FBX imports of some exports turn it into "mixamorig_"
    prefixes=(r"^mixamorig\d*_",),
)
