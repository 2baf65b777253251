"""Rigs for retargeting tests, as plain numpy data (no bpy): shared by tests/runtime and tests/blender.

- :data:`MIXAMO_TPOSE`: a Mixamo-named T-pose body (Blender coordinates: Z up, metres, facing -Y),
  with unmapped extra bones (a root, Spine1 between mapped spine bones, head top, fingers, toe ends).
- :func:`bone_frame`: a rest rotation like Blender's (local Y along head -> tail, any roll).
- :func:`make_rest`: bone list + rolls -> (names, parents, rest matrices (B, 4, 4)).
- :func:`imported_bvh_rig` / :func:`imported_bvh_pose`: what Blender's BVH importer builds for a take.
- :func:`with_bone`: a rig map with one joint re-mapped, as a hand edit in the Rig panel makes it.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from model_runtime import quat
from model_runtime.rigs import RigMap
from model_runtime.skeleton import Y_UP_TO_Z_UP, to_blender
from training import bvh as bvh_io

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
RIG_NAMES = Path(__file__).resolve().parent / "data" / "rig_names"


def with_bone(rig_map: RigMap, joint: str, bone: str | None) -> RigMap:
    """A copy of rig_map with one joint mapped to bone (None or "": unmapped); its preset becomes "custom"."""
    return RigMap("custom", {**rig_map.bones, joint: bone})


def rig_names(file_name: str) -> list[str]:
    """A bone-name list from tests/runtime/data/rig_names (one name a line)."""
    return [n for n in (RIG_NAMES / file_name).read_text(encoding="utf-8").split("\n") if n]


def _mixamo_tpose():
    b = [
        ("root", None, (0, 0, 0), (0, 0, 0.2)),
        ("Hips", "root", (0, 0.01, 1.0), (0, 0.01, 1.1)),
        ("Spine", "Hips", (0, 0.01, 1.1), (0, 0.0, 1.22)),
        ("Spine1", "Spine", (0, 0.0, 1.22), (0, 0.0, 1.34)),
        ("Spine2", "Spine1", (0, 0.0, 1.34), (0, 0.01, 1.48)),
        ("Neck", "Spine2", (0, 0.01, 1.48), (0, -0.01, 1.58)),
        ("Head", "Neck", (0, -0.01, 1.58), (0, -0.01, 1.76)),
        ("HeadTop_End", "Head", (0, -0.01, 1.76), (0, -0.01, 1.80)),
    ]
    for side, x in (("Left", 1.0), ("Right", -1.0)):
        b += [
            (f"{side}Shoulder", "Spine2", (0.05 * x, 0.01, 1.44), (0.16 * x, 0.02, 1.45)),
            (f"{side}Arm", f"{side}Shoulder", (0.16 * x, 0.02, 1.45), (0.43 * x, 0.02, 1.45)),
            (f"{side}ForeArm", f"{side}Arm", (0.43 * x, 0.02, 1.45), (0.67 * x, 0.0, 1.45)),
            (f"{side}Hand", f"{side}ForeArm", (0.67 * x, 0.0, 1.45), (0.76 * x, 0.0, 1.45)),
            (f"{side}HandIndex1", f"{side}Hand", (0.76 * x, -0.02, 1.45), (0.80 * x, -0.02, 1.45)),
            (f"{side}UpLeg", "Hips", (0.09 * x, 0.01, 0.95), (0.09 * x, 0.0, 0.52)),
            (f"{side}Leg", f"{side}UpLeg", (0.09 * x, 0.0, 0.52), (0.09 * x, 0.02, 0.09)),
            (f"{side}Foot", f"{side}Leg", (0.09 * x, 0.02, 0.09), (0.09 * x, -0.10, 0.02)),
            (f"{side}ToeBase", f"{side}Foot", (0.09 * x, -0.10, 0.02), (0.09 * x, -0.17, 0.02)),
            (f"{side}Toe_End", f"{side}ToeBase", (0.09 * x, -0.17, 0.02), (0.09 * x, -0.19, 0.02)),
        ]
    return tuple((n, p, np.array(h, float), np.array(t, float)) for n, p, h, t in b)


MIXAMO_TPOSE = _mixamo_tpose()
"""(name, parent, head, tail) per bone, parents first."""


def bone_frame(head, tail, roll: float) -> np.ndarray:
    """(3, 3) rest rotation: local Y along head -> tail, rolled by ``roll`` radians about it."""
    y = np.asarray(tail, float) - np.asarray(head, float)
    y = y / np.linalg.norm(y)
    ref = np.array([0.0, 0.0, 1.0]) if abs(y[2]) < 0.9 else np.array([0.0, -1.0, 0.0])
    x = np.cross(y, ref)
    x /= np.linalg.norm(x)
    z = np.cross(x, y)
    base = np.stack([x, y, z], axis=-1)
    c, s = np.cos(roll), np.sin(roll)
    return base @ np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def make_rest(bones, rolls=None, scale: float = 1.0):
    """bones: (name, parent, head, tail) -> names, parents, (B, 4, 4) armature-space rest matrices."""
    names = tuple(b[0] for b in bones)
    parents = tuple(-1 if b[1] is None else names.index(b[1]) for b in bones)
    rolls = np.zeros(len(bones)) if rolls is None else np.asarray(rolls, float)
    rest = np.tile(np.eye(4), (len(bones), 1, 1))
    for i, (_, _, h, t) in enumerate(bones):
        rest[i, :3, :3] = bone_frame(h, t, rolls[i])
        rest[i, :3, 3] = np.asarray(h, float) * scale
    return names, parents, rest


def random_rotations(rng, shape, max_angle: float) -> np.ndarray:
    """(..., 3, 3) rotations about random axes by up to max_angle radians."""
    axis = rng.normal(size=tuple(shape) + (3,))
    axis /= np.linalg.norm(axis, axis=-1, keepdims=True)
    ang = rng.uniform(0, max_angle, size=tuple(shape))
    return quat.to_matrix(quat.from_axis_angle(axis, ang))


def load_fixture(name: str = "walk.bvh") -> bvh_io.Bvh:
    return bvh_io.read_bvh(FIXTURES / name)


def imported_bvh_rig(b: bvh_io.Bvh, scale: float = 0.01, rolls=None):
    """The armature Blender's importer builds: heads at the BVH rest offsets (Z up), tails at the child heads.

    -> names, parents, rest matrices (B, 4, 4)
    """
    J = len(b.names)
    heads = np.zeros((J, 3))
    for j, p in enumerate(b.parents):
        heads[j] = b.offsets[j] if p < 0 else heads[p] + b.offsets[j]
    heads = to_blender(heads * scale)
    bones = []
    for j in range(J):
        kids = [c for c in range(J) if b.parents[c] == j]
        tail = heads[kids].mean(0) if kids else heads[j] + [0.0, 0.0, 0.1 * scale * 100]
        if np.linalg.norm(tail - heads[j]) < 1e-3 * scale:
            tail = heads[j] + [0.0, 0.0, 0.1 * scale * 100]
        bones.append((b.names[j], None if b.parents[j] < 0 else b.names[b.parents[j]], heads[j], tail))
    names, parents, rest = make_rest(bones, rolls)
    return names, parents, rest


def imported_bvh_pose(b: bvh_io.Bvh, rest: np.ndarray, scale: float = 0.01) -> np.ndarray:
    """Armature-space pose matrices (F, B, 4, 4) the importer's animation gives: world rotation @ rest."""
    wp, wr = b.world()
    R = Y_UP_TO_Z_UP @ quat.to_matrix(wr) @ Y_UP_TO_Z_UP.T
    pose = np.tile(np.eye(4), wr.shape[:2] + (1, 1))
    pose[..., :3, :3] = R @ rest[None, :, :3, :3]
    pose[..., :3, 3] = to_blender(wp * scale)
    return pose
