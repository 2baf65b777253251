"""The canonical skeleton: the 21 joints of the training data (the docs say 20; the BVH has 21 below the static
joint_Root), as data.

Internal frame: right-handed, Y up, metres, 30 Hz, quaternions w-first.
The rest pose of the training skeleton is not a T-pose: every bone offset lies
on its parent's local +X axis; world poses only make sense after FK over the
motion's rotations.

Everything that needs joint indices, parents, mirror pairs or contact joints
derives them from :data:`SKELETON`; no other module lists joint names.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json

import numpy as np

FPS = 30
"""Frame rate the model runs at (Hz)."""

# (joint, parent) in the order of the training BVH, without the static joint_Root.
_JOINTS: tuple[tuple[str, str | None], ...] = (
    ("Hips", None),
    ("Spine", "Hips"),
    ("Chest", "Spine"),
    ("Neck", "Chest"),
    ("Head", "Neck"),
    ("Shoulder_L", "Chest"),
    ("UpperArm_L", "Shoulder_L"),
    ("LowerArm_L", "UpperArm_L"),
    ("Hand_L", "LowerArm_L"),
    ("Shoulder_R", "Chest"),
    ("UpperArm_R", "Shoulder_R"),
    ("LowerArm_R", "UpperArm_R"),
    ("Hand_R", "LowerArm_R"),
    ("UpperLeg_L", "Hips"),
    ("LowerLeg_L", "UpperLeg_L"),
    ("Foot_L", "LowerLeg_L"),
    ("Toes_L", "Foot_L"),
    ("UpperLeg_R", "Hips"),
    ("LowerLeg_R", "UpperLeg_R"),
    ("Foot_R", "LowerLeg_R"),
    ("Toes_R", "Foot_R"),
)

CONTACT_JOINTS = ("Hips", "Hand_L", "Hand_R", "Foot_L", "Foot_R")
"""Joints with a contact label, in feature order."""

# Rest offsets (metres, parent-local) of the training skeleton; the reference
# proportions for retargeting and the skeleton of exported BVH files.
_OFFSETS_CM = {
    "Hips": (0.0, 93.3139, 0.0),
    "Spine": (15.7357, 0.0, 0.0),
    "Chest": (8.98455, -0.406207, 0.0),
    "Neck": (16.3773, 0.0, 0.0),
    "Head": (6.45672, 0.0, 0.0),
    "Shoulder_L": (12.9942, -0.242716, 4.98039),
    "UpperArm_L": (5.34809, 0.0, 0.0),
    "LowerArm_L": (24.3286, 0.0, 0.0),
    "Hand_L": (22.2916, 0.0, 0.0),
    "Shoulder_R": (12.9945, -0.242716, -4.98039),
    "UpperArm_R": (-5.34813, 0.0, 0.0),
    "LowerArm_R": (-24.3289, 0.0, 0.0),
    "Hand_R": (-22.2915, 0.0, 0.0),
    "UpperLeg_L": (-2.19248, -6.46944, 0.0),
    "LowerLeg_L": (39.0811, 0.0, 0.0),
    "Foot_L": (40.9854, 0.0, 0.0),
    "Toes_L": (11.7543, 0.0, 0.0),
    "UpperLeg_R": (-2.19251, 6.46944, 0.0),
    "LowerLeg_R": (-39.0811, 0.0, 0.0),
    "Foot_R": (-40.9854, 0.0, 0.0),
    "Toes_R": (-11.7543, 0.0, 0.0),
}


def _mirror_name(name: str) -> str:
    if name.endswith("_L"):
        return name[:-2] + "_R"
    if name.endswith("_R"):
        return name[:-2] + "_L"
    return name


@dataclasses.dataclass(frozen=True)
class Skeleton:
    """Joint names, parent indices, mirror map, contact joints and rest offsets."""

    names: tuple[str, ...]
    parents: tuple[int, ...]
    mirror: tuple[int, ...]
    contact_joints: tuple[int, ...]
    offsets: np.ndarray  # (J, 3) metres, parent-local

    @property
    def n_joints(self) -> int:
        return len(self.names)

    def index(self, name: str) -> int:
        return self.names.index(name)

    def indices(self, names) -> list[int]:
        return [self.names.index(n) for n in names]

    def children(self, j: int) -> list[int]:
        return [i for i, p in enumerate(self.parents) if p == j]

    def as_dict(self) -> dict:
        """JSON-able description (names, parents, contacts) used in fingerprints."""
        return {
            "names": list(self.names),
            "parents": list(self.parents),
            "mirror": list(self.mirror),
            "contact_joints": [self.names[j] for j in self.contact_joints],
        }

    def fingerprint(self) -> str:
        blob = json.dumps(self.as_dict(), sort_keys=True).encode()
        return hashlib.sha256(blob).hexdigest()[:16]


def _build() -> Skeleton:
    names = tuple(n for n, _ in _JOINTS)
    parents = tuple(-1 if p is None else names.index(p) for _, p in _JOINTS)
    for j, p in enumerate(parents):
        assert p < j, "joints must be listed parents first"
    mirror = tuple(names.index(_mirror_name(n)) for n in names)
    contacts = tuple(names.index(n) for n in CONTACT_JOINTS)
    offsets = np.array([_OFFSETS_CM[n] for n in names], dtype=np.float64) / 100.0
    offsets.setflags(write=False)
    return Skeleton(names, parents, mirror, contacts, offsets)


SKELETON = _build()
"""The one canonical skeleton."""

# Handy named indices (derived, never typed as numbers elsewhere).
HIPS = SKELETON.index("Hips")
FOOT_JOINTS = tuple(SKELETON.indices(("Foot_L", "Foot_R")))
TOE_JOINTS = tuple(SKELETON.indices(("Toes_L", "Toes_R")))
LEG_CHAINS = tuple(
    tuple(SKELETON.indices((f"UpperLeg_{s}", f"LowerLeg_{s}", f"Foot_{s}"))) for s in ("L", "R")
)
"""(hip, knee, ankle) joint indices per side, for two-bone leg IK."""
FACING_JOINTS = {
    "hips": tuple(SKELETON.indices(("UpperLeg_L", "UpperLeg_R"))),
    "shoulders": tuple(SKELETON.indices(("UpperArm_L", "UpperArm_R"))),
}
"""Left/right joint pairs whose across-vectors define the facing direction."""

# Blender is Z up; the internal frame is Y up. Internal (x, y, z) -> Blender (x, -z, y).
Y_UP_TO_Z_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0]])
Z_UP_TO_Y_UP = Y_UP_TO_Z_UP.T


def to_blender(vec: np.ndarray) -> np.ndarray:
    """(..., 3) internal Y-up vectors -> Blender Z-up vectors (same units)."""
    return vec @ Y_UP_TO_Z_UP.T


def from_blender(vec: np.ndarray) -> np.ndarray:
    """(..., 3) Blender Z-up vectors -> internal Y-up vectors (same units)."""
    return vec @ Z_UP_TO_Y_UP.T
