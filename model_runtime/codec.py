"""Fast runtime versions of ``features.encode_input`` and of the reference decoders (tests/reference_decoding.py).

Same layouts and the same numbers as :mod:`.features` (tests/runtime/test_codec.py
proves it), built for the per-step hot path: yaw frames are matrices ``M (B, 3, 3)``
(columns = the frame's local axes in world space, see :func:`yaw_matrix`), joint
rotations are matrices, the input is written in place into a reused buffer, and
the outputs are gathered into blocks of 3-vectors that one matrix product takes
to world space. Vectors are rows: world -> local is ``v @ M``, local -> world is
``v @ M^T``. B = batch, J = joints.

Decoding works on ``Yz``: the outputs Y as float64 behind one zero column, ``Yz[:, 1:] = Y``
(:class:`OutputReader`), so the xz slots read as 3-vectors with y = 0. The ego and
goal predictions of a step are decoded together, as ``(B, 2, rows, 3)`` blocks
(index 0: ego, 1: goal) in the two frames ``M (B, 2, 3, 3)``:

- :func:`decode_roots`: the next root, rows ``ROOT_POS, ROOT_FWD, ROOT_VEL``, ego in E, goal in G;
- :func:`decode_next`: the future keys and the pose, ego in N, goal in G / H_b, rows
  ``NEXT_POS`` (6 key positions, J joint positions), ``NEXT_DIRS`` (6 key forwards, J joint forwards,
  J joint ups; unit) and ``NEXT_VEL`` (6 key velocities, J joint velocities).
"""
from __future__ import annotations

import numpy as np

from .features import INPUT, KEY_TIMES, OUTPUT
from .kinematics import unit


def block(layout, names: tuple[str, ...]) -> slice:
    """Slice covering adjacent slots ``names`` (in this order, all of the same count x width)."""
    slots = [layout.slot(n) for n in names]
    for a, b in zip(names, names[1:], strict=False):
        if layout.offset(b) != layout.offset(a) + layout.slot(a).size:
            raise ValueError(f"{layout.name}: slots {a} and {b} are not adjacent")
    if len({(s.count, s.width) for s in slots}) != 1:
        raise ValueError(f"{layout.name}: slots {names} differ in shape")
    return slice(layout.offset(names[0]), layout.offset(names[-1]) + slots[-1].size)


TRAJ_IN = ("traj.pos", "traj.dir", "traj.vel")
STATE_IN = ("state.pos", "state.fwd", "state.up", "state.vel", "target.pos", "target.fwd", "target.up")
_TRAJ_IN, _STATE_IN = block(INPUT, TRAJ_IN), block(INPUT, STATE_IN)
_J = INPUT.slot("state.pos").count
_TK = INPUT.slot("traj.pos").count


def _out(name):
    s = OUTPUT.slot(name)
    return slice(OUTPUT.offset(name), OUTPUT.offset(name) + s.size), s.count


CONTACTS_OUT = _out("contacts")[0]
PHASE_OUT = _out("phase")[0]
YZ_CONTACTS = slice(CONTACTS_OUT.start + 1, CONTACTS_OUT.stop + 1)     # the same slots in Yz
YZ_PHASE = slice(PHASE_OUT.start + 1, PHASE_OUT.stop + 1)
_FK = OUTPUT.slot("traj.ego").count          # 6 future keys


def yaw_matrix(f: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """Forward vectors (B, 3) (horizontal, unit) -> yaw rotation matrices (B, 3, 3) (== quat.yaw_from_forward).

    out: an array (B, 3, 3) to write into; its zero entries must already be zero and [1, 1] one."""
    if out is None:
        out = np.zeros(f.shape[:-1] + (3, 3))
        out[..., 1, 1] = 1.0
    out[..., 0, 0] = out[..., 2, 2] = f[..., 2]
    out[..., 0, 2] = f[..., 0]
    out[..., 2, 0] = -f[..., 0]
    return out


class InputWriter:
    """Writes network inputs into a (capacity, INPUT.size) float32 buffer; ``encode`` returns the first B rows.

    ``encode`` fills every slot; the loop calls the ``write_*`` parts it is made of, and writes the slots that
    are constant over a gap (style) once."""

    def __init__(self, capacity: int):
        self.X = np.zeros((capacity, INPUT.size), np.float32)
        self.views = {s.name: INPUT.get(self.X, s.name) for s in INPUT.slots}
        self.traj = self.X[:, _TRAJ_IN].reshape(capacity, len(TRAJ_IN), _TK, 2).transpose(0, 2, 1, 3)  # key, slot
        self.state = self.X[:, _STATE_IN].reshape(capacity, len(STATE_IN) * _J, 3)
        self.time = self.views["traj.time"][..., 0]
        self.phase = self.views["phase"].reshape(capacity, _TK, -1, 2)

    def write_trajectory(self, B, keys, goal_rows, goal_xz):
        """keys (B, 13, 9): the root keys of frame i+1 (world pos, fwd, vel); goal_rows (B, 1, 3, 3) = (G's
        position, 0, 0); goal_xz (B, 3, 2): the x and z columns of G's yaw matrix. -> traj.pos/dir/vel in G."""
        loc = (keys.reshape(B, _TK, 3, 3) - goal_rows).reshape(B, 3 * _TK, 3) @ goal_xz
        self.traj[:B] = loc.reshape(B, _TK, 3, 2)

    def write_time(self, B, time_to_target):
        """time_to_target (B,): seconds from frame i to the target -> traj.time of the 13 keys."""
        np.subtract(time_to_target[:, None], KEY_TIMES, out=self.time[:B])

    def write_state(self, B, state, M_root):
        """state (B, 7, J, 3) world: pos - E, fwd, up, vel, target pos - E, target fwd, target up; M_root (B, 3, 3)."""
        np.matmul(state.reshape(B, -1, 3), M_root, out=self.state[:B])

    def write_contacts(self, B, contacts):
        """contacts (B, 7, 5) of the keys -1 s .. 0 s."""
        self.views["contacts"][:B] = contacts

    def write_phase(self, B, keys):
        """keys (B, 13, C, >= 3) phase samples (u_x, u_y, A, ...) -> the gating input A * u."""
        self.phase[:B] = keys[..., 0:2] * keys[..., 2:3]

    def encode(self, B, *, root_pos, M_root, goal_pos, M_goal, traj, time_to_target, style, pos, R, vel,
               target_pos, target_fwd, target_up, contacts, phase):
        """root_pos (B,3), M_root (B,3,3): E; goal_pos, M_goal: G; traj (B,13,9) root keys of frame i+1
        (pos, fwd, vel); time_to_target (B,) s from frame i; style (B,S); pos/vel (B,J,3), R (B,J,3,3) state at i;
        target_pos/target_fwd/target_up (B,J,3); contacts (B,7,5); phase (B,13,C,2) = A*(sin, cos).
        Returns X[:B] (a view, valid until the next call)."""
        goal_rows = np.zeros((B, 1, 3, 3))
        goal_rows[:, 0, 0] = goal_pos
        self.write_trajectory(B, traj, goal_rows, M_goal[:, :, 0::2])
        self.write_time(B, time_to_target)
        self.views["style"][:B, 0] = style
        ep = root_pos[:, None]
        self.write_state(B, np.stack([pos - ep, R[..., :, 2], R[..., :, 1], vel, target_pos - ep, target_fwd,
                                      target_up], 1), M_root)
        self.write_contacts(B, contacts)
        self.views["phase"][:B] = phase.reshape(B, -1, 2)
        return self.X[:B]


# ---------------------------------------------------------------- decoding
def _index(slot: str, rows: int, xz: bool) -> np.ndarray:
    """Columns of Yz (0 = the zero column) holding ``rows`` 3-vectors of an output slot, (rows, 3)."""
    o = 1 + OUTPUT.offset(slot)
    if not xz:
        return o + np.arange(3 * rows).reshape(rows, 3)
    c = o + np.arange(2 * rows).reshape(rows, 2)
    return np.stack([c[:, 0], np.zeros(rows, int), c[:, 1]], -1)


def _xz_roots(slot: str) -> np.ndarray:
    """(count, 3 [pos, fwd, vel], 3) Yz columns of a root slot (count x (pos xz, fwd xz, vel xz))."""
    return _index(slot, 3 * OUTPUT.slot(slot).count, True).reshape(-1, 3, 3)


ROOT_POS, ROOT_FWD, ROOT_VEL = 0, 1, 2
ROOT_INDEX = np.stack([_xz_roots("root.ego")[0], _xz_roots("root.goal")[0]])          # (2, 3, 3)

NEXT_POS = slice(0, _FK + _J)
NEXT_DIRS = slice(NEXT_POS.stop, NEXT_POS.stop + _FK + 2 * _J)
NEXT_VEL = slice(NEXT_DIRS.stop, NEXT_DIRS.stop + _FK + _J)
KEY_POS = slice(0, _FK)
KEY_FWD = slice(NEXT_DIRS.start, NEXT_DIRS.start + _FK)
KEY_VEL = slice(NEXT_VEL.start, NEXT_VEL.start + _FK)
JOINT_POS = slice(_FK, _FK + _J)
JOINT_FWD = slice(KEY_FWD.stop, KEY_FWD.stop + _J)
JOINT_UP = slice(JOINT_FWD.stop, JOINT_FWD.stop + _J)
JOINT_VEL = slice(KEY_VEL.stop, KEY_VEL.stop + _J)
NEXT_ROWS = NEXT_VEL.stop


def _next_index(side: str) -> np.ndarray:
    keys = _xz_roots(f"traj.{side}")                                    # (6, 3, 3): per key pos, fwd, vel
    pose = {k: _index(f"pose.{side}.{k}", _J, False) for k in ("pos", "fwd", "up", "vel")}
    return np.concatenate([keys[:, 0], pose["pos"], keys[:, 1], pose["fwd"], pose["up"], keys[:, 2], pose["vel"]])


NEXT_INDEX = np.stack([_next_index("ego"), _next_index("goal")])                      # (2, NEXT_ROWS, 3)


class OutputReader:
    """Holds a step's outputs as ``Yz`` (capacity, 1 + OUTPUT.size) float64, the first column zero (an even
    offset for the other slots, so the phase slot is aligned for complex views)."""

    def __init__(self, capacity: int):
        self.Yz = np.zeros((capacity, 1 + OUTPUT.size))

    def load(self, Y) -> np.ndarray:
        """Y (B, OUTPUT.size) -> Yz[:B] (a view, valid until the next call)."""
        B = len(Y)
        self.Yz[:B, 1:] = Y
        return self.Yz[:B]


def decode_roots(Yz, M, frame_pos):
    """Next root: ego in E and goal in G, (B, 2, 3 [pos (y = 0), fwd (unnormalised), vel], 3) world.

    M (B, 2, 3, 3) yaw matrices of [E, G]; frame_pos (B, 2, 3) their positions (y = 0)."""
    w = Yz[:, ROOT_INDEX] @ np.swapaxes(M, -1, -2)
    w[:, :, ROOT_POS] += frame_pos
    return w


def decode_next(Yz, M, offsets):
    """Future keys 1..6 and the next pose: ego in N and goal in G / H_b, (B, 2, NEXT_ROWS, 3) world.

    M (B, 2, 3, 3) yaw matrices of [N, G]; offsets (B, 2, 6 + J, 3) added to the NEXT_POS rows: N's position
    (ego), G's position for the keys and the target joint positions (goal). The NEXT_DIRS rows are unit."""
    w = Yz[:, NEXT_INDEX] @ np.swapaxes(M, -1, -2)
    w[:, :, NEXT_POS] += offsets
    w[:, :, NEXT_DIRS] = unit(w[:, :, NEXT_DIRS])
    return w
