"""THE feature layouts of the in-betweener and the functions that fill them (the readable reference
decoders are tests/reference_decoding.py; the runtime reads them with :mod:`.codec`).

Adapted from the layout of Starke et al. 2023 (§4.2) and its reference code
with the changes of docs/features.md §Adaptations to hand-made keys: the target
block has no velocities, style is one vector per sample, and the trajectory
window is centred on frame i+1.

Frames (all yaw-only, on the ground; local +Z is forward):
  E = R_i   the character root at the frame being fed (i)
  N = R_i+1 the next root
  G         the root of the target frame
  H_b       "semi-joint" frame: at target joint b's position, rotated like G

Every function is batched over a leading axis B; positions, directions and
velocities are world-space (internal frame: Y up, metres) unless stated.
"""
from __future__ import annotations

import hashlib
import json

import numpy as np

from . import quat
from .layout import Layout, Slot
from .skeleton import FPS, SKELETON
from .styles import STYLES

J = SKELETON.n_joints
N_CONTACTS = len(SKELETON.contact_joints)
PHASE_CHANNELS = 5
TRAJ_KEYS = 13                 # -1 s .. +1 s around frame i+1
KEY_STEP = 5                   # frames between keys
PAST_KEYS = TRAJ_KEYS // 2 + 1  # 7 keys -1 s .. 0 s (contacts, and the phase output keys 0 s .. +1 s)
FUTURE_KEYS = TRAJ_KEYS // 2   # 6 keys after the pivot
KEY_TIMES = (np.arange(TRAJ_KEYS) - TRAJ_KEYS // 2) * KEY_STEP / FPS   # (13,) seconds
MAX_TARGET_FRAMES = 60         # training target offsets 1..60 frames
FEATURE_VERSION = 1

INPUT = Layout("input", (
    Slot("traj.pos", TRAJ_KEYS, 2, "G xz", "keys of i+1"),
    Slot("traj.dir", TRAJ_KEYS, 2, "G xz", "keys of i+1"),
    Slot("traj.vel", TRAJ_KEYS, 2, "G xz m/s", "keys of i+1"),
    Slot("traj.time", TRAJ_KEYS, 1, "seconds to target minus key time", "keys of i+1"),
    Slot("style", 1, len(STYLES), "one-hot, zeros = Auto"),
    Slot("state.pos", J, 3, "E", "joints"),
    Slot("state.fwd", J, 3, "E", "joints"),
    Slot("state.up", J, 3, "E", "joints"),
    Slot("state.vel", J, 3, "E m/s", "joints"),
    Slot("target.pos", J, 3, "E", "joints"),
    Slot("target.fwd", J, 3, "E", "joints"),
    Slot("target.up", J, 3, "E", "joints"),
    Slot("contacts", PAST_KEYS, N_CONTACTS, "0..1", "keys -1 s..0 s of i"),
    Slot("phase", TRAJ_KEYS * PHASE_CHANNELS, 2, "A*(sin, cos) of 2*pi*phi", "keys of i x channels"),
))

OUTPUT = Layout("output", (
    Slot("root.ego", 1, 6, "E xz: pos, fwd, vel"),
    Slot("root.goal", 1, 6, "G xz: pos, fwd, vel"),
    Slot("traj.ego", FUTURE_KEYS, 6, "N xz: pos, fwd, vel", "keys +1/6..+1 s of i+1"),
    Slot("traj.goal", FUTURE_KEYS, 6, "G xz: pos, fwd, vel", "keys +1/6..+1 s of i+1"),
    Slot("pose.ego.pos", J, 3, "N", "joints"),
    Slot("pose.ego.fwd", J, 3, "N", "joints"),
    Slot("pose.ego.up", J, 3, "N", "joints"),
    Slot("pose.ego.vel", J, 3, "N m/s", "joints"),
    Slot("pose.goal.pos", J, 3, "H_b", "joints"),
    Slot("pose.goal.fwd", J, 3, "H_b", "joints"),
    Slot("pose.goal.up", J, 3, "H_b", "joints"),
    Slot("pose.goal.vel", J, 3, "H_b m/s", "joints"),
    Slot("contacts", 1, N_CONTACTS, "0..1"),
    Slot("phase", PAST_KEYS * PHASE_CHANNELS, 4, "A sin, A cos, A, f (Hz)", "keys 0..+1 s of i+1 x channels"),
))

GATING = INPUT.slice("phase")
"""Slice of the input that feeds the gating network."""
MAIN = slice(0, GATING.start)
"""Slice of the input that feeds the experts (everything before the phase block)."""
assert GATING.stop == INPUT.size, "the gating block must be last"


def contract() -> dict:
    """Skeleton + layouts + fps + styles: what a model must have been trained with."""
    return {
        "feature_version": FEATURE_VERSION,
        "fps": FPS,
        "skeleton": SKELETON.as_dict(),
        "styles": list(STYLES),
        "phase_channels": PHASE_CHANNELS,
        "input": INPUT.as_dict(),
        "output": OUTPUT.as_dict(),
    }


def fingerprint(c: dict | None = None) -> str:
    c = contract() if c is None else c
    return hashlib.sha256(json.dumps(c, sort_keys=True).encode()).hexdigest()[:16]


# ---------------------------------------------------------------- frame helpers
X_AXIS = np.array([1.0, 0.0, 0.0])
Y_AXIS = np.array([0.0, 1.0, 0.0])
Z_AXIS = np.array([0.0, 0.0, 1.0])


def axes(rot: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World rotations (..., 4) -> forward (local +Z) and up (local +Y) axes (..., 3)."""
    shape = rot.shape[:-1] + (3,)
    return (quat.rotate(rot, np.broadcast_to(Z_AXIS.astype(rot.dtype), shape)),
            quat.rotate(rot, np.broadcast_to(Y_AXIS.astype(rot.dtype), shape)))


def to_local_pt(frame_pos, frame_rot, p):
    """World points p (..., 3) into the frame (frame_pos (..., 3), frame_rot (..., 4)), broadcasting."""
    return quat.inv_rotate(frame_rot, p - frame_pos)


def to_local_dir(frame_rot, d):
    return quat.inv_rotate(frame_rot, d)


def xz(v):
    return v[..., [0, 2]]


def _b(frame):
    """Frame arrays (B, k) -> (B, 1, k) for broadcasting over joints/keys."""
    return frame[:, None, :]


# ---------------------------------------------------------------- input
def encode_input(*, root_pos, root_rot, goal_pos, goal_rot,
                 traj_pos, traj_fwd, traj_vel, time_to_target, style,
                 pos, rot, vel, target_pos, target_rot, contacts, phase) -> np.ndarray:
    """Pack the network input.

    root_pos/root_rot (B,3)/(B,4): E; goal_pos/goal_rot: G.
    traj_pos/traj_fwd/traj_vel (B,13,3): root keys of frame i+1 (world).
    time_to_target (B,): seconds from frame i to the target.
    style (B,S); pos/vel (B,J,3), rot (B,J,4): state at i; target_pos (B,J,3), target_rot (B,J,4).
    contacts (B,7,5); phase (B,13,C,2) = A*(sin, cos).
    Returns X (B, INPUT.size) float32.
    """
    B = root_pos.shape[0]
    gp, gr = _b(goal_pos), _b(goal_rot)
    ep, er = _b(root_pos), _b(root_rot)
    f, u = axes(rot)
    tf, tu = axes(target_rot)
    values = {
        "traj.pos": xz(to_local_pt(gp, gr, traj_pos)),
        "traj.dir": xz(to_local_dir(gr, traj_fwd)),
        "traj.vel": xz(to_local_dir(gr, traj_vel)),
        "traj.time": (np.asarray(time_to_target)[:, None] - KEY_TIMES[None, :])[..., None],
        "style": np.asarray(style).reshape(B, 1, -1),
        "state.pos": to_local_pt(ep, er, pos),
        "state.fwd": to_local_dir(er, f),
        "state.up": to_local_dir(er, u),
        "state.vel": to_local_dir(er, vel),
        "target.pos": to_local_pt(ep, er, target_pos),
        "target.fwd": to_local_dir(er, tf),
        "target.up": to_local_dir(er, tu),
        "contacts": contacts,
        "phase": np.asarray(phase).reshape(B, -1, 2),
    }
    return INPUT.pack(values)


# ---------------------------------------------------------------- output (training targets)
def _root6(frame_pos, frame_rot, p, fwd, vel):
    """Root (B,K,3) pos/fwd/vel into a frame (B,1,k) -> (B,K,6)."""
    return np.concatenate([xz(to_local_pt(frame_pos, frame_rot, p)), xz(to_local_dir(frame_rot, fwd)),
                           xz(to_local_dir(frame_rot, vel))], axis=-1)


def encode_output(*, root_pos, root_rot, goal_pos, goal_rot,
                  next_root_pos, next_root_rot, next_root_vel,
                  future_pos, future_fwd, future_vel,
                  next_pos, next_rot, next_vel, target_pos,
                  next_contacts, phase_out) -> np.ndarray:
    """Pack the training target.

    root_* (B,3)/(B,4): E; goal_*: G; next_root_* (B,3)/(B,4)/(B,3): N and its velocity.
    future_* (B,6,3): root keys +1/6..+1 s after frame i+1.
    next_pos/next_vel (B,J,3), next_rot (B,J,4): pose at i+1; target_pos (B,J,3) target joint positions.
    next_contacts (B,5); phase_out (B,7,C,4) = (A sin, A cos, A, f) at keys 0..+1 s of i+1.
    Returns Y (B, OUTPUT.size) float32.
    """
    B = root_pos.shape[0]
    ep, er, gp, gr = _b(root_pos), _b(root_rot), _b(goal_pos), _b(goal_rot)
    nfwd = quat.rotate(next_root_rot, np.broadcast_to(Z_AXIS, next_root_pos.shape))
    nxt = (next_root_pos[:, None], nfwd[:, None], next_root_vel[:, None])
    np_, nr = _b(next_root_pos), _b(next_root_rot)
    f, u = axes(next_rot)
    values = {
        "root.ego": _root6(ep, er, *nxt),
        "root.goal": _root6(gp, gr, *nxt),
        "traj.ego": _root6(np_, nr, future_pos, future_fwd, future_vel),
        "traj.goal": _root6(gp, gr, future_pos, future_fwd, future_vel),
        "pose.ego.pos": to_local_pt(np_, nr, next_pos),
        "pose.ego.fwd": to_local_dir(nr, f),
        "pose.ego.up": to_local_dir(nr, u),
        "pose.ego.vel": to_local_dir(nr, next_vel),
        "pose.goal.pos": to_local_pt(target_pos, gr, next_pos),
        "pose.goal.fwd": to_local_dir(gr, f),
        "pose.goal.up": to_local_dir(gr, u),
        "pose.goal.vel": to_local_dir(gr, next_vel),
        "contacts": np.asarray(next_contacts).reshape(B, 1, -1),
        "phase": np.asarray(phase_out).reshape(B, -1, 4),
    }
    return OUTPUT.pack(values)
