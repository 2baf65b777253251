"""Fast runtime versions of ``features.encode_input`` and ``features.decode_*``.

Same layouts and the same numbers as :mod:`.features` (tests/runtime/test_codec.py
proves it), built for the per-step hot path: yaw frames are matrices ``M (B, 3, 3)``
(columns = the frame's local axes in world space, see :func:`yaw_matrix`), joint
rotations are matrices, the input is written in place into a reused buffer, and
adjacent slots of equal shape are transformed as one block. Vectors are rows:
world -> local is ``v @ M``, local -> world is ``v @ M^T``. B = batch.
"""
from __future__ import annotations

import numpy as np

from .features import INPUT, KEY_TIMES, OUTPUT
from .kinematics import unit


def block(layout, names: tuple[str, ...]) -> slice:
    """Slice covering adjacent slots ``names`` (in this order, all of the same count x width)."""
    slots = [layout.slot(n) for n in names]
    for a, b in zip(names, names[1:]):
        if layout.offset(b) != layout.offset(a) + layout.slot(a).size:
            raise ValueError(f"{layout.name}: slots {a} and {b} are not adjacent")
    if len({(s.count, s.width) for s in slots}) != 1:
        raise ValueError(f"{layout.name}: slots {names} differ in shape")
    return slice(layout.offset(names[0]), layout.offset(names[-1]) + slots[-1].size)


TRAJ_IN = ("traj.pos", "traj.dir", "traj.vel")
STATE_IN = ("state.pos", "state.fwd", "state.up", "state.vel", "target.pos", "target.fwd", "target.up")
POSE_EGO = ("pose.ego.pos", "pose.ego.fwd", "pose.ego.up", "pose.ego.vel")
POSE_GOAL = ("pose.goal.pos", "pose.goal.fwd", "pose.goal.up", "pose.goal.vel")
_TRAJ_IN, _STATE_IN = block(INPUT, TRAJ_IN), block(INPUT, STATE_IN)
_POSE_EGO, _POSE_GOAL = block(OUTPUT, POSE_EGO), block(OUTPUT, POSE_GOAL)
_J = INPUT.slot("state.pos").count
_TK = INPUT.slot("traj.pos").count


def _out(name):
    s = OUTPUT.slot(name)
    return slice(OUTPUT.offset(name), OUTPUT.offset(name) + s.size), s.count


_ROOT_EGO, _ROOT_GOAL = _out("root.ego")[0], _out("root.goal")[0]
(_TRAJ_EGO, _FK), _TRAJ_GOAL = _out("traj.ego"), _out("traj.goal")[0]
CONTACTS_OUT = _out("contacts")[0]
PHASE_OUT = _out("phase")[0]


def yaw_matrix(f: np.ndarray) -> np.ndarray:
    """Forward vectors (B, 3) (horizontal, unit) -> yaw rotation matrices (B, 3, 3) (== quat.yaw_from_forward)."""
    M = np.zeros(f.shape[:-1] + (3, 3))
    M[..., 0, 0] = M[..., 2, 2] = f[..., 2]
    M[..., 0, 2] = f[..., 0]
    M[..., 2, 0] = -f[..., 0]
    M[..., 1, 1] = 1.0
    return M


class InputWriter:
    """Writes network inputs into a (capacity, INPUT.size) float32 buffer; ``encode`` returns the first B rows."""

    def __init__(self, capacity: int):
        self.X = np.zeros((capacity, INPUT.size), np.float32)
        self.views = {s.name: INPUT.get(self.X, s.name) for s in INPUT.slots}
        self.traj = self.X[:, _TRAJ_IN].reshape(capacity, len(TRAJ_IN), _TK, 2)
        self.state = self.X[:, _STATE_IN].reshape(capacity, len(STATE_IN), _J, 3)

    def encode(self, B, *, root_pos, M_root, goal_pos, M_goal, traj, time_to_target, style, pos, R, vel,
               target_pos, target_fwd, target_up, contacts, phase):
        """root_pos (B,3), M_root (B,3,3): E; goal_pos, M_goal: G; traj (B,13,9) root keys of frame i+1
        (pos, fwd, vel); time_to_target (B,) s from frame i; style (B,S); pos/vel (B,J,3), R (B,J,3,3) state at i;
        target_pos/target_fwd/target_up (B,J,3); contacts (B,7,5); phase (B,13,C,2) = A*(sin, cos).
        Returns X[:B] (a view, valid until the next call)."""
        t = np.array(traj, dtype=np.float64).reshape(B, _TK, 3, 3)
        t[:, :, 0] -= goal_pos[:, None]
        loc = t.reshape(B, _TK * 3, 3) @ M_goal                          # (B, 39, 3)
        self.traj[:B] = loc.reshape(B, _TK, 3, 3)[..., [0, 2]].transpose(0, 2, 1, 3)
        self.views["traj.time"][:B, :, 0] = time_to_target[:, None] - KEY_TIMES[None, :]
        self.views["style"][:B, 0] = style
        ep = root_pos[:, None]
        src = np.stack([pos - ep, R[..., :, 2], R[..., :, 1], vel, target_pos - ep, target_fwd, target_up], 1)
        self.state[:B] = (src.reshape(B, -1, 3) @ M_root).reshape(B, len(STATE_IN), _J, 3)
        self.views["contacts"][:B] = contacts
        self.views["phase"][:B] = phase.reshape(B, -1, 2)
        return self.X[:B]


def _xz_rows(y, count):
    """(B, count*6) xz (pos, fwd, vel) -> (B, count, 3, 3) with y = 0."""
    B = y.shape[0]
    out = np.zeros((B, count, 3, 3))
    r = y.reshape(B, count, 3, 2)
    out[..., 0] = r[..., 0]
    out[..., 2] = r[..., 1]
    return out


def _roots_to_world(rows, frame_pos, M):
    """(B, K, 3, 3) local (pos, fwd, vel) in yaw frames (B,3,3) at frame_pos (B,3) -> world, y = 0."""
    B, K = rows.shape[:2]
    w = (rows.reshape(B, K * 3, 3) @ np.swapaxes(M, -1, -2)).reshape(B, K, 3, 3)
    w[:, :, 0] += frame_pos[:, None] * np.array([1.0, 0.0, 1.0])
    return w


def decode_root(Y, root_pos, M_root, goal_pos, M_goal):
    """Next root: ego (in E) and goal (in G), each (B, 3, 3) = world (pos (y=0), fwd (unnormalised), vel)."""
    Y = np.asarray(Y, dtype=np.float64)
    ego = _roots_to_world(_xz_rows(Y[:, _ROOT_EGO], 1), root_pos, M_root)[:, 0]
    goal = _roots_to_world(_xz_rows(Y[:, _ROOT_GOAL], 1), goal_pos, M_goal)[:, 0]
    return ego, goal


def decode_traj(Y, next_pos, M_next, goal_pos, M_goal):
    """Future keys 1..6: ego (in N) and goal (in G), each (B, 6, 3, 3) = world (pos, unit fwd, vel)."""
    Y = np.asarray(Y, dtype=np.float64)
    ego = _roots_to_world(_xz_rows(Y[:, _TRAJ_EGO], _FK), next_pos, M_next)
    goal = _roots_to_world(_xz_rows(Y[:, _TRAJ_GOAL], _FK), goal_pos, M_goal)
    ego[:, :, 1] = unit(ego[:, :, 1])
    goal[:, :, 1] = unit(goal[:, :, 1])
    return ego, goal


def decode_pose(Y, next_pos, M_next, M_goal, target_pos):
    """Next pose: ego (in N) and goal (in the semi-joint frames H_b), each (B, 4, J, 3) = world
    (pos, unit fwd, unit up, vel)."""
    B = Y.shape[0]
    Y = np.asarray(Y, dtype=np.float64)
    ego = (Y[:, _POSE_EGO].reshape(B, -1, 3) @ np.swapaxes(M_next, -1, -2)).reshape(B, 4, _J, 3)
    goal = (Y[:, _POSE_GOAL].reshape(B, -1, 3) @ np.swapaxes(M_goal, -1, -2)).reshape(B, 4, _J, 3)
    ego[:, 0] += next_pos[:, None]
    goal[:, 0] += target_pos
    ego[:, 1:3] = unit(ego[:, 1:3])
    goal[:, 1:3] = unit(goal[:, 1:3])
    return ego, goal
