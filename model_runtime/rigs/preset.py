"""A rig family's name table and how it is matched against a rig's bone names."""
from __future__ import annotations

import dataclasses
import re
from typing import Callable

NAMESPACE = re.compile(r"^.*[:|]")
"""A namespace prefix as FBX/Maya exports write it (``mixamorig:``, ``Character1|``)."""


@dataclasses.dataclass(frozen=True)
class RigPreset:
    """name: id stored on the armature; label: for the UI.

    candidates: canonical joint -> bone names to look for, best first.  A bone
    name matches exactly, then after removing a namespace prefix or one of
    ``prefixes`` (regular expressions), then case-insensitively.
    matcher: alternative to ``candidates`` (bone names -> joint -> bone or None).
    """

    name: str
    label: str
    candidates: dict[str, tuple[str, ...]] = dataclasses.field(default_factory=dict)
    prefixes: tuple[str, ...] = ()
    matcher: Callable[[list[str]], dict[str, str | None]] | None = None

    def match(self, bone_names: list[str]) -> dict[str, str | None]:
        if self.matcher is not None:
            return self.matcher(bone_names)
        exact, stripped, lower = {}, {}, {}
        pats = [NAMESPACE] + [re.compile(p) for p in self.prefixes]
        for b in bone_names:
            exact.setdefault(b, b)
            s = b
            for p in pats:
                s = p.sub("", s, count=1)
            stripped.setdefault(s, b)
            lower.setdefault(s.lower(), b)
        out: dict[str, str | None] = {}
        used: set[str] = set()
        for joint, names in self.candidates.items():
            out[joint] = None
            for table in (exact, stripped):
                hit = next((table[n] for n in names if n in table and table[n] not in used), None)
                if hit:
                    break
            else:
                hit = next((lower[n.lower()] for n in names if n.lower() in lower and lower[n.lower()] not in used),
                           None)
            if hit:
                out[joint] = hit
                used.add(hit)
        return out


def sided(table: dict[str, tuple[str, ...]], left: str = "L", right: str = "R") -> dict[str, tuple[str, ...]]:
    """Expand ``{"UpperArm_{s}": ("upper_arm.{s}",)}`` into both sides with the rig's side spelling."""
    out: dict[str, tuple[str, ...]] = {}
    for joint, names in table.items():
        if "{s}" in joint:
            for canon, mark in (("L", left), ("R", right)):
                out[joint.format(s=canon)] = tuple(n.format(s=mark) for n in names)
        else:
            out[joint] = names
    return out
