"""Any rig with common bone words and a side marker.

A name is split into a side (``Left``/``Right``, ``L``/``R``, ``l``/``r`` as a
prefix or suffix with ``.``, ``_``, ``-`` or a space, or ``Left``/``Right``
glued on: ``LeftArm``, ``ArmLeft``) and a core word, compared without case,
separators or digits where noted.  Namespaces (``rig:``) and 3ds Max biped
prefixes (``Bip01 ``) are ignored.  Twist/segment bones such as
``upper_arm.L.001`` do not match.
"""
from __future__ import annotations

import re

from .preset import NAMESPACE, RigPreset

_SIDE_PATTERNS = (
    re.compile(r"^(?P<core>.+?)[\s._\-]+(?P<side>left|right|l|r)$", re.I),
    re.compile(r"^(?P<side>left|right|l|r)[\s._\-]+(?P<core>.+)$", re.I),
    re.compile(r"^(?P<core>.+?)(?P<side>Left|Right)$"),
    re.compile(r"^(?P<side>Left|Right|left|right)(?P<core>[A-Za-z].*)$"),
)
_PREFIX = re.compile(r"^(bip0*1|biped|bip)[\s_]+", re.I)

# core word patterns (matched against the lower-case name without separators), best first
_SIDED = {
    "Shoulder": (r"shoulder", r"clavicle", r"collar(bone)?", r"clav"),
    "UpperArm": (r"upperarm", r"uparm", r"arm", r"humerus"),
    "LowerArm": (r"lowerarm", r"forearm", r"loarm", r"lowarm", r"elbow"),
    "Hand": (r"hand", r"wrist"),
    "UpperLeg": (r"upperleg", r"upleg", r"thigh", r"femur", r"hip"),
    "LowerLeg": (r"lowerleg", r"loleg", r"lowleg", r"shin", r"calf", r"knee", r"leg", r"crus"),
    "Foot": (r"foot", r"ankle"),
    "Toes": (r"toes?\d*", r"toebase", r"ball"),
}
_UNSIDED = {
    "Hips": (r"hips?", r"pelvis"),
    "Neck": (r"neck0*1?",),
    "Head": (r"head",),
}
_CHEST = (r"upperchest", r"chest", r"thorax", r"ribcage")
_SPINE = re.compile(r"^(spine|abdomen|abs|waist)(\d*)$")


def split_side(name: str) -> tuple[str, str | None]:
    """Bone name -> (core key: lower case, letters and digits only, side "L"/"R"/None)."""
    s = NAMESPACE.sub("", name, count=1)
    s = _PREFIX.sub("", s, count=1)
    for pat in _SIDE_PATTERNS:
        m = pat.match(s)
        if m:
            side = m.group("side")[0].upper()
            return _key(m.group("core")), side
    return _key(s), None


def _key(s: str) -> str:
    return re.sub(r"[^a-z0-9]", "", s.lower())


def _first(parsed, side, patterns, used) -> str | None:
    for p in patterns:
        rx = re.compile(rf"^{p}$")
        for bone, (core, sd) in parsed:
            if sd == side and bone not in used and rx.match(core):
                return bone
    return None


def match(bone_names: list[str]) -> dict[str, str | None]:
    parsed = [(b, split_side(b)) for b in bone_names]
    out: dict[str, str | None] = {}
    used: set[str] = set()

    def put(joint, bone):
        out[joint] = bone
        if bone:
            used.add(bone)

    for joint, pats in _UNSIDED.items():
        put(joint, _first(parsed, None, pats, used))
    spines = sorted(
        ((int(m.group(2) or 0), i, b) for i, (b, (core, sd)) in enumerate(parsed)
         if sd is None and b not in used and (m := _SPINE.match(core))),
    )
    chest = _first(parsed, None, _CHEST, used)
    put("Spine", spines[0][2] if spines else None)
    if chest is None and len(spines) >= 2:
        chest = spines[-1][2]
    put("Chest", chest)
    for word, pats in _SIDED.items():
        for side in ("L", "R"):
            put(f"{word}_{side}", _first(parsed, side, pats, used))
    return out


PRESET = RigPreset(name="generic", label="Generic names (Left/Right, .L/.R, _l/_r)", matcher=match)
