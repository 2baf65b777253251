"""Rig maps: which bone of a user's rig plays each canonical joint, and auto-detection by name.

A :class:`RigMap` maps every canonical joint name (``SKELETON.names``) to a bone
name of the user's armature, or to ``None`` when the rig has no such bone.
Name tables for common rig families are data, one small module each
(:mod:`.canonical`, :mod:`.mixamo`, :mod:`.rigify`, :mod:`.auto_rig_pro`,
:mod:`.unreal`); :mod:`.generic` recognises common words plus a side marker
(``Left``/``Right``, ``.L``/``.R``, ``_L``/``_R``, ``_l``/``_r``, ``L_``...).

    detect(bone_names) -> RigMap          # the best preset for these names
    RigMap.missing_required -> list[str]  # required joints left unmapped
    REQUIRED_JOINTS, OPTIONAL_JOINTS

Required joints must be mapped for retargeting; optional ones (Chest, Neck,
shoulders, toes) may be missing and are then held at their reference pose
relative to their parent (see :mod:`model_runtime.retarget`).  A rig with a
single spine bone maps it to ``Spine``.
"""
from __future__ import annotations

import dataclasses

from ..skeleton import SKELETON
from . import auto_rig_pro, canonical, generic, mixamo, rigify, unreal
from .preset import RigPreset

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

PRESET_NAMES: tuple[str, ...] = tuple(p.name for p in PRESETS) + ("custom",)
"""Valid values of :attr:`RigMap.preset` ("custom" = edited by hand)."""


@dataclasses.dataclass(frozen=True)
class RigMap:
    """Canonical joint name -> user bone name (or None), plus the preset it came from."""

    preset: str
    bones: dict[str, str | None]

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
    def is_complete(self) -> bool:
        return not self.missing_required

    def mapped(self) -> dict[str, str]:
        """Only the mapped joints: canonical joint -> bone name."""
        return {j: b for j, b in self.bones.items() if b}

    def with_bone(self, joint: str, bone: str | None) -> "RigMap":
        """A copy with one joint re-mapped (preset becomes "custom")."""
        bones = dict(self.bones)
        bones[joint] = bone or None
        return RigMap("custom", bones)


def _score(bones: dict[str, str | None]) -> int:
    return sum(2 if j in REQUIRED_JOINTS else 1 for j, b in bones.items() if b)


def map_with_preset(preset_name: str, bone_names) -> RigMap:
    """The rig map a named preset gives for these bone names (joints it cannot find are None)."""
    for p in PRESETS:
        if p.name == preset_name:
            return RigMap(p.name, p.match(list(bone_names)))
    raise ValueError(f"unknown rig preset {preset_name!r}; known: {[p.name for p in PRESETS]}")


def detect(bone_names) -> RigMap:
    """Best preset for these bone names: the one mapping most joints (required count double).

    Missing joints are None; check :attr:`RigMap.missing_required` before retargeting.
    """
    names = list(bone_names)
    best, best_score = None, -1
    for p in PRESETS:
        bones = p.match(names)
        s = _score(bones)
        if s > best_score:
            best, best_score = RigMap(p.name, bones), s
    return best


__all__ = ["RigMap", "RigPreset", "detect", "map_with_preset", "PRESETS", "PRESET_NAMES",
           "REQUIRED_JOINTS", "OPTIONAL_JOINTS"]
