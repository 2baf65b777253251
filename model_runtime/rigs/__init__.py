"""Rig maps: which bone of a user's rig plays each canonical joint, and auto-detection by name.

A :class:`RigMap` maps every canonical joint name (``SKELETON.names``) to a bone
name of the user's armature, or to ``None`` when the rig has no such bone.
Name tables for common rig families are data, one small module each
(:mod:`.canonical`, :mod:`.mixamo`, :mod:`.rigify`, :mod:`.auto_rig_pro`,
:mod:`.unreal`); :mod:`.generic` recognises common words plus a side marker
(``Left``/``Right``, ``.L``/``.R``, ``_L``/``_R``, ``_l``/``_r``, ``L_``...).

    detect(bone_names, geometry=None) -> RigMap   # the best preset; by structure where none fits
    RigMap.missing_required -> list[str]  # required joints left unmapped
    REQUIRED_JOINTS, OPTIONAL_JOINTS

Required joints must be mapped for retargeting; optional ones (Chest, Neck,
shoulders, toes) may be missing and are then held at their reference pose
relative to their parent (see :mod:`model_runtime.retarget`).  A rig with a
single spine bone maps it to ``Spine``.

With a :class:`~.structure.RigGeometry` (hierarchy and rest heads/tails), a preset still wins when it
maps every required joint; otherwise :mod:`.structure` finds the humanoid from the geometry (preset
``"structure"``, with a confidence per joint).
"""
from __future__ import annotations

import dataclasses

from ..skeleton import SKELETON
from . import auto_rig_pro, canonical, generic, mixamo, rigify, unreal
from .preset import RigPreset
from .structure import RigGeometry, StructureMatch, detect_structure

OPTIONAL_JOINTS: tuple[str, ...] = ("Chest", "Neck", "Shoulder_L", "Shoulder_R", "Toes_L", "Toes_R")
"""Canonical joints a rig may lack; they are derived (held relative to their parent)."""

REQUIRED_JOINTS: tuple[str, ...] = tuple(n for n in SKELETON.names if n not in OPTIONAL_JOINTS)
"""Canonical joints every rig map must name a bone for (Hips, Spine, Head, arms to Hand, legs to Foot)."""

PRESETS: tuple[RigPreset, ...] = (
    canonical.PRESET,
    mixamo.PRESET,
    rigify.META_PRESET,
    rigify.DEF_PRESET,
    rigify.FK_PRESET,
    auto_rig_pro.PRESET,
    auto_rig_pro.FK_PRESET,
    unreal.PRESET,
    generic.PRESET,
)
"""Known rig families, most specific first (ties in :func:`detect` go to the earlier one)."""

STRUCTURE = "structure"
""":attr:`RigMap.preset` of a map found from the rig's hierarchy and rest geometry."""

PRESET_NAMES: tuple[str, ...] = tuple(p.name for p in PRESETS) + (STRUCTURE, "custom")
"""Valid values of :attr:`RigMap.preset` ("custom" = edited by hand)."""

CONFIDENCE_LABELS = ((0.8, "high"), (0.5, "medium"), (0.0, "low"))
"""Lowest confidence -> word shown to the user."""


@dataclasses.dataclass(frozen=True)
class RigMap:
    """Canonical joint name -> user bone name (or None), plus the preset it came from."""

    preset: str
    bones: dict[str, str | None]
    confidence: dict[str, float] | None = dataclasses.field(default=None, compare=False)
    """Joint -> 0..1 for maps found by structure; None for name presets and edited maps."""

    def __post_init__(self):
        unknown = sorted(set(self.bones) - set(SKELETON.names))
        if unknown:
            raise ValueError(f"rig map names unknown canonical joints {unknown}; valid: {list(SKELETON.names)}")
        full = {n: self.bones.get(n) or None for n in SKELETON.names}
        object.__setattr__(self, "bones", full)

    @property
    def missing_required(self) -> list[str]:
        """Required canonical joints without a bone, in skeleton order."""
        return [n for n in REQUIRED_JOINTS if not self.bones[n]]

    @property
    def missing_optional(self) -> list[str]:
        return [n for n in OPTIONAL_JOINTS if not self.bones[n]]

    @property
    def confidence_label(self) -> str | None:
        """"high" / "medium" / "low" from the lowest confidence of a mapped joint; None without confidences."""
        if not self.confidence:
            return None
        low = min(self.confidence.values())
        return next(word for floor, word in CONFIDENCE_LABELS if low >= floor)

    def summary(self) -> str:
        """One line for the UI, e.g. "Detected by structure: 21/21 joints, confidence high"."""
        n = len(self.mapped())
        if self.preset == STRUCTURE:
            return f"Detected by structure: {n}/{len(SKELETON.names)} joints, confidence {self.confidence_label}"
        return f"Preset {self.preset}: {n}/{len(SKELETON.names)} joints"

    def mapped(self) -> dict[str, str]:
        """Only the mapped joints: canonical joint -> bone name."""
        return {j: b for j, b in self.bones.items() if b}


def _score(bones: dict[str, str | None]) -> int:
    return sum(2 if j in REQUIRED_JOINTS else 1 for j, b in bones.items() if b)


def map_with_preset(preset_name: str, bone_names) -> RigMap:
    """The rig map a named preset gives for these bone names (joints it cannot find are None)."""
    for p in PRESETS:
        if p.name == preset_name:
            return RigMap(p.name, p.match(list(bone_names)))
    raise ValueError(f"unknown rig preset {preset_name!r}; known: {[p.name for p in PRESETS]}")


def _best_preset(names) -> RigMap:
    best, best_score = None, -1
    for p in PRESETS:
        bones = p.match(names)
        s = _score(bones)
        if s > best_score:
            best, best_score = RigMap(p.name, bones), s
    return best


def detect(bone_names, geometry: RigGeometry | None = None) -> RigMap:
    """Best preset for these bone names: the one mapping most joints (required count double).

    geometry (same bones): a preset that maps every required joint wins, its missing optional joints
    filled from the structure where that agrees with it; otherwise the structural map, when it maps
    more required joints.  Missing joints are None; check :attr:`RigMap.missing_required`.
    """
    names = list(bone_names)
    best = _best_preset(names)
    if geometry is None:
        return best
    found = detect_structure(geometry)
    if best.missing_required:
        by_structure = RigMap(STRUCTURE, found.bones, dict(found.confidence))
        if len(by_structure.missing_required) < len(best.missing_required):
            return by_structure
        return best
    return _fill_optional(best, found)


def _fill_optional(preset_map: RigMap, found: StructureMatch) -> RigMap:
    """Optional joints the preset left empty, from the structure where it maps their parent joint alike."""
    bones = dict(preset_map.bones)
    used = set(preset_map.mapped().values())
    for joint in preset_map.missing_optional:
        parent = SKELETON.names[SKELETON.parents[SKELETON.index(joint)]]
        child = next((SKELETON.names[c] for c in SKELETON.children(SKELETON.index(joint))), None)
        agree = found.bones.get(parent) == bones[parent] and (child is None or found.bones.get(child) == bones[child])
        bone = found.bones.get(joint)
        if agree and bone and bone not in used:
            bones[joint] = bone
            used.add(bone)
    return RigMap(preset_map.preset, bones)


__all__ = ["RigMap", "RigPreset", "RigGeometry", "StructureMatch", "detect", "detect_structure", "STRUCTURE",
           "map_with_preset", "PRESETS", "PRESET_NAMES", "REQUIRED_JOINTS", "OPTIONAL_JOINTS"]
