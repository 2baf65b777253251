"""Canonical motion of one take: world pose, character root, contacts; mirroring.

All arrays are in the internal frame (Y up, metres) at the take's frame rate
(30 Hz for the training data):

  world_pos (F, J, 3), world_rot (F, J, 4), world_vel (F, J, 3) m/s
  local_rot (F, J, 4)        parent-local rotations of SKELETON
  root_pos (F, 3)            hips projected on the ground (y = 0)
  root_rot (F, 4)            yaw-only, smoothed facing; local +Z = forward
  root_vel (F, 3)            backward difference of root_pos (m/s)
  contacts (F, 5)            0/1 labels for SKELETON.contact_joints
"""
from __future__ import annotations

import dataclasses

import numpy as np

from . import quat
from .skeleton import FACING_JOINTS, HIPS, SKELETON

CONTACT_HEIGHT = 0.15   # m, sphere radius against the ground (docs/features.md §Contacts)
CONTACT_SPEED = 1.0     # m/s
FACING_WINDOW = 30      # frames each side (±1 s at 30 Hz)

# Mirror across the world YZ plane (x -> -x).  A joint's mirrored world rotation is
# S @ R @ L where L flips local axes so the result is a proper rotation that is consistent
# with FK of the skeleton's rest offsets (found from the offsets and, where they leave a
# choice, from symmetric mocap: see tests/runtime/test_motion.py).
MIRROR_S = np.diag([-1.0, 1.0, 1.0])
_LOCAL_FLIPS = {
    "Hips": (1, -1, 1), "Spine": (1, 1, -1), "Chest": (1, 1, -1), "Neck": (1, 1, -1), "Head": (1, 1, -1),
}
_LIMB_FLIP = (-1, -1, -1)


def local_flip(name: str) -> np.ndarray:
    return np.diag(np.array(_LOCAL_FLIPS.get(name, _LIMB_FLIP), dtype=np.float64))


MIRROR_L = np.stack([local_flip(n) for n in SKELETON.names])   # (J, 3, 3)


@dataclasses.dataclass
class Motion:
    world_pos: np.ndarray
    world_rot: np.ndarray
    world_vel: np.ndarray
    local_rot: np.ndarray
    root_pos: np.ndarray
    root_rot: np.ndarray
    root_vel: np.ndarray
    contacts: np.ndarray
    fps: float = 30.0

    @property
    def n_frames(self) -> int:
        return self.world_pos.shape[0]

    def arrays(self) -> dict[str, np.ndarray]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.name != "fps"}


def velocity(x: np.ndarray, fps: float) -> np.ndarray:
    """Backward difference along axis 0 times fps; the first frame uses a forward difference."""
    v = np.empty_like(x)
    if len(x) < 2:
        v[:] = 0.0
        return v
    v[1:] = (x[1:] - x[:-1]) * fps
    v[0] = v[1]
    return v


def raw_facing(world_pos: np.ndarray) -> np.ndarray:
    """(F, J, 3) -> (F, 3) horizontal unit forward from hip and shoulder across-vectors.

    docs/features.md §Character root and facing.
    """
    def across(pair):
        left, right = pair
        v = world_pos[:, left] - world_pos[:, right]
        v[:, 1] = 0.0
        return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-8)

    v = across(FACING_JOINTS["hips"]) + across(FACING_JOINTS["shoulders"])
    v = v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-8)
    f = np.cross(v, np.array([0.0, 1.0, 0.0]))
    n = np.linalg.norm(f, axis=-1, keepdims=True)
    return np.where(n > 1e-6, f / np.maximum(n, 1e-8), np.array([0.0, 0.0, 1.0]))


def _reflect_index(idx: np.ndarray, n: int) -> np.ndarray:
    """Mirror out-of-range frame indices about the clip boundaries."""
    idx = np.where(idx < 0, -idx, idx)
    idx = np.where(idx > n - 1, 2 * (n - 1) - idx, idx)
    return np.clip(idx, 0, n - 1)


def smooth_facing(facing: np.ndarray, fps: float = 30.0, window: int = FACING_WINDOW) -> np.ndarray:
    """Adaptive Gaussian smoothing of a forward direction (F, 3): faster turns are smoothed less.

    docs/features.md §Character root and facing.
    """
    F = len(facing)
    offs = np.arange(-window, window + 1)
    idx = _reflect_index(np.arange(F)[:, None] + offs[None, :], F)
    fw = facing[idx]                                     # (F, 61, 3)
    ang = np.arctan2(fw[..., 0], fw[..., 2])
    d = np.angle(np.exp(1j * (ang[:, 1:] - ang[:, :-1])))  # (F, 60) wrapped
    rate = np.degrees(d) * fps                           # deg/s
    n = rate.shape[1]
    c = (n - 1) / 2.0
    g = np.exp(-((np.arange(n) - c) ** 2) / (0.5 * c) ** 2)
    p = np.abs((rate * g).sum(1) / g.sum()) * np.pi / 180.0   # rad/s
    w = np.exp(-(offs.astype(np.float64) ** 2) / 15.0 ** 2)    # (61,)
    wp = w[None, :] ** p[:, None]
    s = (wp[..., None] * fw).sum(1)
    s[:, 1] = 0.0
    n2 = np.linalg.norm(s, axis=-1, keepdims=True)
    return np.where(n2 > 1e-6, s / np.maximum(n2, 1e-8), facing)


def contact_labels(world_pos: np.ndarray, world_vel: np.ndarray, ground: float = 0.0) -> np.ndarray:
    """(F, J, 3) positions and velocities -> (F, 5) 0/1 contacts for SKELETON.contact_joints."""
    cj = list(SKELETON.contact_joints)
    h = world_pos[:, cj, 1] - ground
    s = np.linalg.norm(world_vel[:, cj], axis=-1)
    return ((h < CONTACT_HEIGHT) & (s <= CONTACT_SPEED)).astype(np.float32)


def from_world(world_pos: np.ndarray, world_rot: np.ndarray, fps: float = 30.0) -> Motion:
    """Build a Motion from canonical world positions (F,J,3) m and rotations (F,J,4)."""
    world_rot = quat.unroll(quat.normalize(world_rot), axis=0)
    world_vel = velocity(world_pos, fps)
    root_pos = world_pos[:, HIPS].copy()
    root_pos[:, 1] = 0.0
    root_rot = quat.yaw_from_forward(smooth_facing(raw_facing(world_pos), fps))
    root_rot = quat.unroll(root_rot, axis=0)
    local = quat.unroll(quat.ik_local(world_rot, SKELETON.parents), axis=0)
    return Motion(world_pos, world_rot, world_vel, local, root_pos, root_rot, velocity(root_pos, fps),
                  contact_labels(world_pos, world_vel), fps)


def from_bvh(b, scale: float = 0.01) -> Motion:
    """A parsed :class:`~training.bvh.Bvh` with the canonical joint names -> Motion.

    ``scale`` converts file units to metres (the training data is in cm). Extra joints are
    ignored; their transforms still feed the FK of their children.
    """
    missing = [n for n in SKELETON.names if n not in b.names]
    if missing:
        raise ValueError(f"BVH lacks canonical joints {missing}")
    wp, wr = b.world()
    idx = [b.names.index(n) for n in SKELETON.names]
    return from_world(wp[:, idx] * scale, wr[:, idx], b.fps)


def from_local(local_rot: np.ndarray, hips_pos: np.ndarray, fps: float = 30.0) -> Motion:
    """Canonical local rotations (F,J,4) and hips positions (F,3) -> Motion (FK with SKELETON.offsets)."""
    wp, wr = quat.fk(local_rot, hips_pos, SKELETON.offsets, SKELETON.parents)
    return from_world(wp, wr, fps)


def mirror_world(world_pos: np.ndarray, world_rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mirror a canonical world pose (..., J, 3)/(..., J, 4) across the YZ plane, swapping left and right."""
    m = list(SKELETON.mirror)
    pos = world_pos[..., m, :] * np.array([-1.0, 1.0, 1.0])
    R = quat.to_matrix(world_rot[..., m, :])
    R = MIRROR_S @ R @ MIRROR_L                          # L of the target joint (pairs share L)
    return pos, quat.from_matrix(R)


def mirror(motion: Motion) -> Motion:
    """The mirrored take (contacts swapped left/right), recomputed consistently."""
    pos, rot = mirror_world(motion.world_pos, motion.world_rot)
    out = from_world(pos, rot, motion.fps)
    cm = [SKELETON.contact_joints.index(SKELETON.mirror[j]) for j in SKELETON.contact_joints]
    out.contacts = motion.contacts[:, cm].copy()
    return out
