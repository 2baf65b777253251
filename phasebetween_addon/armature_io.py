"""The action's channels, evaluated from its F-curves: the keyed poses the fill reads and the channels it writes.

    describe_rig(obj) -> Rig                          # bones parent-first, rest (rig_io.read_rig_rest), rotation modes
    fcurve_table, evaluate_channels, armature_pose    # the keyed pose at any frames
    channels_from_canonical                           # canonical frames -> the mapped bones' channels to key
    bone_data_path, rotation_property                 # a bone's F-curve data paths

Which module: this one for the animator's keys (what the fill reads and writes); :mod:`.rig_io` for the rig
(rest, rig map, Retargeter) and for the pose as Blender evaluates it (constraints, drivers, NLA; it sets the frame).

Poses are read by evaluating the action's F-curves (``FCurve.evaluate``, which
includes F-curve modifiers) and doing Blender's forward kinematics in numpy
(rig_math). The scene frame is never changed, so reading is deterministic and
reads exactly the animator's keys; constraints, drivers and NLA strips are not
part of it (bones driven by them are in-betweened from their own keys).

A channel without an F-curve holds the bone's current property value, as in
Blender. Pose matrices are armature space; ``model_runtime.retarget`` maps them
to canonical poses with the object's world matrix (at the current frame).
"""
from __future__ import annotations

import dataclasses

import bpy
import numpy as np

from . import rig_io, rig_math
from .runtime_bridge import retarget, skeleton

EULER_MODES = ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX")


def rotation_property(mode: str) -> tuple[str, int]:
    """Blender rotation mode -> (pose-bone property that holds it, number of channels)."""
    if mode == "QUATERNION":
        return "rotation_quaternion", 4
    if mode == "AXIS_ANGLE":
        return "rotation_axis_angle", 4
    return "rotation_euler", 3


def bone_data_path(bone_name: str, prop: str) -> str:
    return f'pose.bones["{bpy.utils.escape_identifier(bone_name)}"].{prop}'


@dataclasses.dataclass(frozen=True)
class Rig:
    """An armature's bones in parent-first order: their rest, read once (``rig_io.read_rig_rest``), and what
    evaluating their channels needs."""

    rest_data: object         # the runtime's RigRest: names, parents, rest matrices, connected, matrix_world
    rotation_modes: tuple[str, ...]
    static: dict              # (bone, prop) -> current property values (used where no F-curve exists)
    unusual_flags: tuple[str, ...]  # bones whose inherit/local-location flags rig_math does not model

    @property
    def names(self) -> tuple[str, ...]:
        return self.rest_data.bone_names

    @property
    def connected(self) -> np.ndarray:
        """(B,) bool: Bone.use_connect (location channels ignored)."""
        return np.array(self.rest_data.connected, dtype=bool)


def describe_rig(obj) -> Rig:
    """Armature object -> Rig (bones sorted parents first)."""
    pose_bones = list(obj.pose.bones)
    depth = {}
    for pb in pose_bones:
        d, p = 0, pb.parent
        while p is not None:
            d, p = d + 1, p.parent
        depth[pb.name] = d
    pose_bones.sort(key=lambda pb: depth[pb.name])  # stable: keeps Blender's order within a depth
    static = {}
    for pb in pose_bones:
        for prop in ("location", "scale", "rotation_quaternion", "rotation_euler", "rotation_axis_angle"):
            static[(pb.name, prop)] = np.array(getattr(pb, prop), dtype=np.float64)
    unusual = tuple(
        pb.name for pb in pose_bones
        if not pb.bone.use_inherit_rotation or pb.bone.inherit_scale != "FULL" or not pb.bone.use_local_location
    )
    return Rig(
        rest_data=rig_io.read_rig_rest(obj, [pb.name for pb in pose_bones]),
        rotation_modes=tuple(pb.rotation_mode for pb in pose_bones),
        static=static,
        unusual_flags=unusual,
    )


def fcurve_table(channelbag) -> dict:
    """(data_path, array_index) -> FCurve for every curve of the channelbag."""
    return {(fc.data_path, fc.array_index): fc for fc in channelbag.fcurves}


def evaluate_property(fcurves: dict, rig: Rig, bone: int, prop: str, size: int, frames: np.ndarray) -> np.ndarray:
    """One pose-bone property at scene frames (F,) -> (F, size), from its F-curves or its static value."""
    name = rig.names[bone]
    path = bone_data_path(name, prop)
    out = np.repeat(rig.static[(name, prop)][None, :size], len(frames), axis=0)
    for i in range(size):
        fc = fcurves.get((path, i))
        if fc is not None:
            out[:, i] = [fc.evaluate(f) for f in frames]
    return out


@dataclasses.dataclass(frozen=True)
class Channels:
    """Every bone's channels at F frames."""

    frames: np.ndarray      # (F,) scene frames
    location: np.ndarray    # (F, B, 3)
    rotation: list          # B arrays (F, 3|4), in each bone's rotation mode
    scale: np.ndarray       # (F, B, 3)


def evaluate_channels(fcurves: dict, rig: Rig, frames, skip_rotation=()) -> Channels:
    """Every bone's channels at scene frames (F,); bones in ``skip_rotation`` get their static rotation
    instead (cheaper, for rotations about to be replaced)."""
    frames = np.asarray(frames, dtype=np.float64)
    n_bones = len(rig.names)
    location = np.stack([evaluate_property(fcurves, rig, b, "location", 3, frames) for b in range(n_bones)], 1)
    scale = np.stack([evaluate_property(fcurves, rig, b, "scale", 3, frames) for b in range(n_bones)], 1)
    rotation = []
    for b in range(n_bones):
        prop, size = rotation_property(rig.rotation_modes[b])
        if b in skip_rotation:
            rotation.append(np.repeat(rig.static[(rig.names[b], prop)][None, :size], len(frames), axis=0))
        else:
            rotation.append(evaluate_property(fcurves, rig, b, prop, size, frames))
    return Channels(frames, location, rotation, scale)


def basis_matrices(rig: Rig, channels: Channels) -> np.ndarray:
    """Channels -> basis matrices (F, B, 4, 4); connected bones ignore their location, as in Blender."""
    rot = np.stack([rig_math.rotation_matrix(r, m)
                    for r, m in zip(channels.rotation, rig.rotation_modes, strict=False)], 1)
    location = np.where(rig.connected[None, :, None], 0.0, channels.location)
    return rig_math.compose_basis(location, rot, channels.scale)


def armature_pose(rig: Rig, channels: Channels) -> np.ndarray:
    """Channels -> armature-space pose matrices (F, B, 4, 4) (what PoseBone.matrix shows without constraints)."""
    return retarget.pose_from_basis(rig.rest_data, basis_matrices(rig, channels))


def channels_from_canonical(fcurves: dict, rig: Rig, retargeter, frames, local_rot, hips_pos):
    """Canonical frames -> the mapped bones' new channels at scene frames (F,).

    Every other channel keeps what the action evaluates to there (the reference pose).
    Returns basis rotations (F, B, 3, 3) and locations (F, B, 3) of all bones.
    """
    reference = armature_pose(rig, evaluate_channels(fcurves, rig, frames, skip_rotation=set(retargeter.mapped_bones)))
    target = retargeter.from_canonical(local_rot, hips_pos, reference)
    basis = retarget.basis_from_pose(rig.rest_data, target)
    rot = basis[..., :3, :3] / np.maximum(np.linalg.norm(basis[..., :3, :3], axis=-2, keepdims=True), 1e-12)
    return retarget.orthonormal(rot), basis[..., :3, 3]


def hips_bone(retargeter) -> int:
    return int(retargeter.bone_of_joint[skeleton.HIPS])
