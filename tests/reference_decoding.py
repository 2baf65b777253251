"""The slow, readable decoders of the network's output, one slot at a time: the reference that
model_runtime/codec.py's fast block decoders are tested against (tests/runtime/test_codec.py) and the inverse
of ``features.encode_output`` in the training tests (tests/training/test_features.py).

Moved unchanged out of model_runtime/features.py, which keeps the layouts and the encoders.
"""
from __future__ import annotations

import numpy as np

from model_runtime import quat
from model_runtime.features import OUTPUT


def from_local_pt(frame_pos, frame_rot, p):
    return quat.rotate(frame_rot, p) + frame_pos


def from_local_dir(frame_rot, d):
    return quat.rotate(frame_rot, d)


def from_xz(v2):
    z = np.zeros(v2.shape[:-1] + (1,), dtype=np.float64)
    return np.concatenate([v2[..., :1], z, v2[..., 1:2]], axis=-1)


def _b(frame):
    """Frame arrays (B, k) -> (B, 1, k) for broadcasting over joints/keys."""
    return frame[:, None, :]


def decode_root(Y, *, root_pos, root_rot, goal_pos, goal_rot):
    """Next-root predictions in world space.

    Returns dict ego/goal -> (pos (B,3), rot (B,4), vel (B,3)).
    """
    out = {}
    for key, (fp, fr) in (("ego", (root_pos, root_rot)), ("goal", (goal_pos, goal_rot))):
        r = OUTPUT.get(Y, f"root.{key}")[:, 0].astype(np.float64)
        p = from_local_pt(fp, fr, from_xz(r[..., 0:2]))
        p[..., 1] = 0.0
        d = from_local_dir(fr, from_xz(r[..., 2:4]))
        v = from_local_dir(fr, from_xz(r[..., 4:6]))
        out[key] = (p, quat.yaw_from_forward(d), v)
    return out


def decode_traj(Y, *, next_root_pos, next_root_rot, goal_pos, goal_rot):
    """Future root keys in world space: dict ego/goal -> (pos (B,6,3), fwd (B,6,3), vel (B,6,3))."""
    out = {}
    for key, (fp, fr) in (("ego", (next_root_pos, next_root_rot)), ("goal", (goal_pos, goal_rot))):
        r = OUTPUT.get(Y, f"traj.{key}").astype(np.float64)
        fp_, fr_ = _b(fp), _b(fr)
        p = from_local_pt(fp_, fr_, from_xz(r[..., 0:2]))
        p[..., 1] = 0.0
        d = from_local_dir(fr_, from_xz(r[..., 2:4]))
        d = d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-8)
        v = from_local_dir(fr_, from_xz(r[..., 4:6]))
        out[key] = (p, d, v)
    return out


def decode_pose(Y, *, next_root_pos, next_root_rot, goal_rot, target_pos):
    """Next pose in world space: dict ego/goal -> (pos (B,J,3), fwd (B,J,3), up (B,J,3), vel (B,J,3)).

    fwd/up are normalised; ego is decoded in N, goal in the semi-joint frames H_b.
    """
    def unit(v):
        return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-8)

    np_, nr, gr = _b(next_root_pos), _b(next_root_rot), _b(goal_rot)
    g = {k: OUTPUT.get(Y, f"pose.ego.{k}").astype(np.float64) for k in ("pos", "fwd", "up", "vel")}
    ego = (from_local_pt(np_, nr, g["pos"]), unit(from_local_dir(nr, g["fwd"])),
           unit(from_local_dir(nr, g["up"])), from_local_dir(nr, g["vel"]))
    h = {k: OUTPUT.get(Y, f"pose.goal.{k}").astype(np.float64) for k in ("pos", "fwd", "up", "vel")}
    goal = (from_local_pt(target_pos, gr, h["pos"]), unit(from_local_dir(gr, h["fwd"])),
            unit(from_local_dir(gr, h["up"])), from_local_dir(gr, h["vel"]))
    return {"ego": ego, "goal": goal}


def decode_contacts(Y) -> np.ndarray:
    """(B, 5) raw predicted contacts (not yet clamped or smoothed)."""
    return OUTPUT.get(Y, "contacts")[:, 0].astype(np.float64)
