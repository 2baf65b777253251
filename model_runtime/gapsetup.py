"""Validate a :class:`GapRequest` and build the initial state of its gap (docs/features.md §Gap setup).

Cold start (no history): the past is the held start pose: past roots = the start root
held still, zero velocities, past contacts from the start pose (height rule with zero
speed), phases zero. With history, the past trajectory and contacts come from the real
motion before the key. The phase buffer starts at zero (the runtime has no phase
encoder; the model is trained for that, see training/samples.py) unless the request
gives ``initial_phases``, and fills with the network's predictions (rollout.py). The
future trajectory starts as the straight line to the target root over the gap.
"""
from __future__ import annotations

import dataclasses
import math

import numpy as np

from . import motion, phase, quat
from . import trajectory as tr
from .errors import InputError
from .features import PHASE_CHANNELS
from .kinematics import horizontal_unit
from .rollout import DT, GapSetup
from .skeleton import FPS, HIPS, SKELETON
from .styles import AUTO, style_vector
from .types import GapRequest

J = SKELETON.n_joints
MAX_POSITION_M = 1.0e4
"""Positions beyond this many metres from the origin are treated as bad input."""


@dataclasses.dataclass(frozen=True)
class CleanRequest:
    """A validated request: unit quaternions, float64 arrays, resolved style."""

    q0: np.ndarray          # (J, 4)
    p0: np.ndarray          # (3,)
    q1: np.ndarray          # (J, 4)
    p1: np.ndarray          # (3,)
    duration: float
    n_out: int              # frames strictly inside the gap at the output fps
    steps: int              # 30 Hz frames strictly inside the gap
    history_q: np.ndarray | None
    history_p: np.ndarray | None
    path: np.ndarray | None
    style: str
    tau: float
    foot_ik: bool
    initial_phases: np.ndarray | None = None   # (61, C, 3) (phi, f, A) of frames -30..+30, or None
    style_strength: float = 1.0                # in [0, 1]; the style's one-hot is scaled by it
    floor_height: float | None = None          # the user's floor (canonical Y, m), or None: the keys' floor


def _array(name, value, shape, where, allow_none=False):
    if value is None:
        if allow_none:
            return None
        raise InputError(f"{where}: {name} is missing")
    try:
        a = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise InputError(f"{where}: {name} must be a numeric array of shape {shape}") from None
    if a.ndim != len(shape) or any(s is not None and a.shape[i] != s for i, s in enumerate(shape)):
        want = "(" + ", ".join("any" if s is None else str(s) for s in shape) + ")"
        raise InputError(f"{where}: {name} has shape {a.shape}, expected {want}")
    if not np.all(np.isfinite(a)):
        raise InputError(f"{where}: {name} contains NaN or infinite values; fix the keys (or the motion) "
                         "that feed this gap")
    return a


def _unit_quats(name, q, where):
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(n < 1e-6):
        raise InputError(f"{where}: {name} has a zero-length quaternion; every joint needs a rotation")
    return q / n


def _check_positions(name, p, where):
    if np.any(np.abs(p) > MAX_POSITION_M):
        raise InputError(f"{where}: {name} is more than {MAX_POSITION_M:g} m from the origin; "
                         "check the scene scale and the keys")


def validate(req: GapRequest, index: int, fps: float, styles: tuple[str, ...], max_gap_s: float) -> CleanRequest:
    """Check one request (raising InputError with a message naming it) and normalise it."""
    where = f"gap {index}"
    if not isinstance(req, GapRequest):
        raise InputError(f"{where}: expected a GapRequest, got {type(req).__name__}")
    q0 = _unit_quats("start_local_rot", _array("start_local_rot", req.start_local_rot, (J, 4), where), where)
    q1 = _unit_quats("target_local_rot", _array("target_local_rot", req.target_local_rot, (J, 4), where), where)
    p0 = _array("start_hips_pos", req.start_hips_pos, (3,), where)
    p1 = _array("target_hips_pos", req.target_hips_pos, (3,), where)
    for name, p in (("start_hips_pos", p0), ("target_hips_pos", p1)):
        _check_positions(name, p, where)
    try:
        duration = float(req.duration_s)
    except (TypeError, ValueError):
        raise InputError(f"{where}: duration_s must be a number of seconds, got {req.duration_s!r}") from None
    if not math.isfinite(duration) or duration <= 0:
        raise InputError(f"{where}: duration_s must be a positive number of seconds, got {req.duration_s!r}")
    frames = int(round(duration * fps))
    if frames < 2:
        raise InputError(f"{where}: the gap is {duration * fps:.3g} frames at {fps:g} fps; in-betweening needs "
                         f"keys at least 2 frames apart (at least one frame between them)")
    if duration > max_gap_s + 1e-9:
        raise InputError(f"{where}: the gap is {duration:.3g} s ({frames} frames at {fps:g} fps); this model fills "
                         f"gaps of at most {max_gap_s:g} s ({int(max_gap_s * fps)} frames): add a key in between")
    steps = int(math.ceil(duration * FPS - 1e-6)) - 1
    hq = hp = None
    if req.history_local_rot is not None or req.history_hips_pos is not None:
        hq = _array("history_local_rot", req.history_local_rot, (None, J, 4), where)
        hp = _array("history_hips_pos", req.history_hips_pos, (None, 3), where)
        if len(hq) != len(hp):
            raise InputError(f"{where}: history_local_rot has {len(hq)} frames but history_hips_pos {len(hp)}")
        _check_positions("history_hips_pos", hp, where)
        if len(hq) == 0:
            hq = hp = None
        else:
            hq = _unit_quats("history_local_rot", hq, where)
    path = None
    if req.path is not None:
        path = _array("path", req.path, (None, 3), where)
        if len(path) < 2:
            raise InputError(f"{where}: path needs at least 2 points, got {len(path)}")
        _check_positions("path", path, where)
    style = AUTO if req.style is None else str(req.style)
    if style.upper() == AUTO:
        style = AUTO
    elif style not in styles:
        raise InputError(f"{where}: unknown style {req.style!r}; choose 'AUTO' or one of: {', '.join(styles)}")
    strength = _unit_interval("style_strength", req.style_strength, where, "0 = Auto's motion, 1 = the full style")
    tau = _unit_interval("tau", req.tau, where, "0 = free, 1 = follow the path")
    phases = _initial_phases(req.initial_phases, where)
    return CleanRequest(q0, p0, q1, p1, duration, frames - 1, steps, hq, hp, path, style, tau, bool(req.foot_ik),
                        phases, strength, _floor_height(req.floor_height, p0, p1, where))


def _floor_height(value, p0, p1, where: str) -> float | None:
    """The user's floor height (canonical Y, m) checked: a finite number below both keys' Hips, or None."""
    if value is None:
        return None
    try:
        y = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{where}: floor_height must be a height in metres, got {value!r}") from None
    if not math.isfinite(y):
        raise InputError(f"{where}: floor_height must be a finite height in metres, got {value!r}")
    if y >= min(p0[1], p1[1]):
        raise InputError(f"{where}: the floor height ({y:.3g} m) is at or above the hips of a key "
                         f"({min(p0[1], p1[1]):.3g} m); set it at the feet, or turn the floor height off")
    return y


def _unit_interval(name: str, value, where: str, meaning: str) -> float:
    """A number in [0, 1] or InputError naming ``name`` and what its ends mean."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise InputError(f"{where}: {name} must be a number in [0, 1], got {value!r}") from None
    if not (0.0 <= x <= 1.0):
        raise InputError(f"{where}: {name} must be in [0, 1] ({meaning}), got {value!r}")
    return x


def _initial_phases(value, where) -> np.ndarray | None:
    """Check ``initial_phases`` (31 or 61, C, 3) -> (61, C, 3) float64 (frames after 0 zero when 31 rows)."""
    if value is None:
        return None
    p = _array("initial_phases", value, (None, PHASE_CHANNELS, 3), where)
    if len(p) not in (tr.PIVOT + 1, tr.SAMPLES):
        raise InputError(f"{where}: initial_phases has {len(p)} frames; give {tr.SAMPLES} (frames -{tr.PIVOT}.."
                         f"+{tr.PIVOT} around the start key) or {tr.PIVOT + 1} (frames -{tr.PIVOT}..0)")
    if np.any(p[..., 1:] < 0):
        raise InputError(f"{where}: initial_phases has negative frequencies or amplitudes; each channel is "
                         "(phase in cycles, frequency in Hz >= 0, amplitude >= 0)")
    return np.concatenate([p, np.zeros((tr.SAMPLES - len(p),) + p.shape[1:])])


def stretched(c: CleanRequest, scale: float) -> CleanRequest:
    """The request told ``scale`` times its duration (a timing candidate, see :mod:`.timing`)."""
    if scale == 1.0:
        return c
    d = c.duration * scale
    return dataclasses.replace(c, duration=d, steps=max(1, int(math.ceil(d * FPS - 1e-6)) - 1))


def _ground(p):
    g = np.array(p, dtype=np.float64, copy=True)
    g[..., 1] = 0.0
    return g


def key_state(q: np.ndarray, p: np.ndarray):
    """Pose (J,4)/(3,) -> world pos (J,3), world rotation matrices (J,3,3), root pos (3,), raw facing (3,)."""
    wp, wr = quat.fk(q, p, SKELETON.offsets, SKELETON.parents)
    facing = horizontal_unit(motion.raw_facing(wp[None])[0])
    return wp, quat.to_matrix(wr), _ground(wp[HIPS]), facing


def build_setup(c: CleanRequest, styles: tuple[str, ...], style_gain: float = 1.0) -> GapSetup:
    """Initial buffers and state of one validated gap; the style input is style_gain * strength * one-hot."""
    S = tr.SAMPLES
    tpos, tR, gpos, gfwd = key_state(c.q1, c.p1)
    if c.history_q is None:
        pos, R, rpos, rfwd = key_state(c.q0, c.p0)
        vel = np.zeros_like(pos)
        past = np.broadcast_to(tr.pack(rpos, rfwd, np.zeros(3)), (tr.PIVOT + 1, 9))
        labels = motion.contact_labels(pos[None], np.zeros_like(pos)[None])[0]
        contacts = np.broadcast_to(labels, (tr.PIVOT + 1, len(labels)))
    else:
        keep = 3 * tr.PIVOT            # frames -30..0 and the ±1 s facing window of the oldest of them
        q = np.concatenate([c.history_q[-keep:], c.q0[None]])
        p = np.concatenate([c.history_p[-keep:], c.p0[None]])
        m = motion.from_local(q, p, FPS)
        pos, R, vel = m.world_pos[-1], quat.to_matrix(m.world_rot[-1]), m.world_vel[-1]
        idx = np.clip(np.arange(len(q) - tr.PIVOT - 1, len(q)), 0, len(q) - 1)     # frames -30..0, oldest held
        rf = horizontal_unit(quat.rotate(m.root_rot, np.broadcast_to([0.0, 0.0, 1.0], m.root_pos.shape)))
        past = tr.pack(m.root_pos[idx], rf[idx], m.root_vel[idx])
        contacts = m.contacts[idx].astype(np.float64)
        rpos, rfwd = m.root_pos[-1], rf[-1]
    fut_t = np.arange(1, S - tr.PIVOT) * DT
    future = tr.straight_line(fut_t, rpos, rfwd, gpos, gfwd, c.duration)
    desired = None
    if c.path is not None and c.tau > 0:
        t_all = np.arange(c.steps + S - tr.PIVOT + 1) * DT
        desired = tr.along_path(t_all, c.path, rpos, rfwd, gpos, gfwd, c.duration)
    return GapSetup(
        duration=c.duration, steps=c.steps, root_pos=rpos, root_fwd=rfwd, pos=pos, R=R, vel=vel,
        goal_pos=gpos, goal_fwd=gfwd, target_pos=tpos, target_fwd=tR[..., :, 2], target_up=tR[..., :, 1],
        root_buffer=np.concatenate([past, future]), contact_buffer=np.array(contacts, dtype=np.float64),
        style=style_gain * c.style_strength * style_vector(None if c.style == AUTO else c.style, styles).astype(
            np.float64),
        tau=c.tau, desired=desired,
        phase_buffer=None if c.initial_phases is None else phase.buffer_rows(c.initial_phases))
