"""The batched autoregressive loop at 30 Hz: all gaps through one network run per step.

A :class:`GapSetup` is the prepared initial state of one gap (see :mod:`.gapsetup`).
:func:`rollout` stacks them, sorted by length so the gaps still running are always a
prefix of the batch, and steps until the longest is done. Output per gap: world
rotation matrices, Hips positions, smoothed contacts and roots of frames 1..K.

Per step, in the order of docs/features.md §Runtime loop: shift the root buffer, blend the path in with tau,
encode, run, shift the past contacts/phases, lambda, decode + blend root, future keys and
pose (ego / goal in world space), contacts, phases. The pose is made
self-consistent: joint rotations are the blended predicted ones (look rotations of the
blended forward/up axes), the Hips position is the blended prediction smoothed with
lerp(prev + v/30, p, w) (w = FillOptions.position_smoothing: 0.25, the reference 0.5), and
every other joint position follows by FK with the skeleton's offsets; this FK-consistent
state (with the blended predicted velocities) is fed back.

The step is lean (the network dominates it): every buffer of a rollout is allocated once
(:class:`_Batch`); what is constant over a gap (the goal frame G, the target pose, lambda of
every step, the style input) is computed once; results are written straight into the output
arrays; and the ego and goal predictions are decoded and blended as blocks of 3-vectors
(:mod:`.codec`), so a step is a fixed number of numpy calls whatever the batch size.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from . import blend, phase
from . import trajectory as tr
from .codec import (JOINT_FWD, JOINT_POS, JOINT_UP, JOINT_VEL, KEY_FWD, KEY_POS, KEY_VEL,
                    NEXT_DIRS, NEXT_POS, ROOT_POS, YZ_CONTACTS, YZ_PHASE, InputWriter, OutputReader, decode_next,
                    decode_roots, yaw_matrix)
from .features import PAST_KEYS, PHASE_CHANNELS
from .kinematics import fk_positions, horizontal_unit, look_matrix, slerp_weighted
from .phase_init import buffer_from_keys
from .skeleton import FPS, HIPS
from .types import FillOptions

DT = 1.0 / FPS
PHASE_KEY_SAMPLES = tr.PIVOT + tr.KEY_STEP * np.arange(PAST_KEYS)       # 30, 35, ..., 60
_ROOT_FWD = slice(1, 2)             # the forward row of a root (3, 3) = (pos, fwd, vel), a buffer sample (9,)
_XZ = np.array([1.0, 0.0, 1.0])


@dataclasses.dataclass
class GapSetup:
    """Initial state of one gap (world space, metres). J joints, S styles, C phase channels."""

    duration: float                 # T seconds
    steps: int                      # K = number of 30 Hz frames strictly inside the gap
    root_pos: np.ndarray            # (3,) E at the start key (y = 0)
    root_fwd: np.ndarray            # (3,) unit forward
    pos: np.ndarray                 # (J, 3) start pose world positions
    R: np.ndarray                   # (J, 3, 3) start pose world rotations
    vel: np.ndarray                 # (J, 3) start pose velocities (zeros on a cold start)
    goal_pos: np.ndarray            # (3,) G
    goal_fwd: np.ndarray            # (3,)
    target_pos: np.ndarray          # (J, 3)
    target_fwd: np.ndarray          # (J, 3) target joint forward axes (world)
    target_up: np.ndarray           # (J, 3)
    root_buffer: np.ndarray         # (61, 9) samples of frames -30..+30 around the start key
    contact_buffer: np.ndarray      # (31, 5) frames -30..0
    style: np.ndarray               # (S,)
    tau: float = 0.0
    desired: np.ndarray | None = None   # (steps + 32, 9) desired root at frames 0..steps+31, or None
    phase_buffer: np.ndarray | None = None  # (61, C, 4) (sin, cos, A, F) of frames -30..+30, or None: all zero


@dataclasses.dataclass
class RolloutResult:
    R: np.ndarray          # (K, J, 3, 3) world rotations of frames 1..K
    hips: np.ndarray       # (K, 3)
    contacts: np.ndarray   # (K, 5) smoothed predicted contacts
    root_fwd: np.ndarray   # (K, 3) character facing per frame
    root_pos: np.ndarray   # (K, 3) character root per frame (y = 0)
    finite: bool


class _Batch:
    """Every array of one rollout, allocated once. Row b is gap b, longest first, so the gaps still running at
    step n are the rows [:running[n]]. World space, metres; B gaps, K steps of the longest, J joints, C channels.
    """

    def __init__(self, g: list[GapSetup], options: FillOptions):
        st = lambda name: np.stack([getattr(s, name) for s in g]).astype(np.float64)  # noqa: E731
        B, K = len(g), g[0].steps
        self.B, self.K = B, K
        self.steps = np.array([s.steps for s in g])
        self.running = [int(m) for m in np.count_nonzero(self.steps[None, :] > np.arange(K)[:, None], axis=1)]
        self.T = np.array([s.duration for s in g], np.float64)                          # (B,) told duration
        lam = blend.bidirectional_lambda(np.arange(1, K + 1)[:, None] * DT, self.T[None, :],
                                         options.lambda_schedule, options.bidirectional)        # (K, B)
        self.lam, self.lam_w = lam, _weights(lam)
        # path (docs/features.md §Path blend tau): desired root (B, K + 62, 9) of frames 0.., held at its end
        self.tau = np.array([s.tau if s.desired is not None else 0.0 for s in g], np.float64)
        self.desired = None
        if np.any(self.tau > 0):
            self.desired = np.zeros((B, K + tr.SAMPLES + 1, 9))
            for b, s in enumerate(g):
                if s.desired is not None:
                    self.desired[b, :len(s.desired)] = s.desired
                    self.desired[b, len(s.desired):] = s.desired[-1]
        self.pull_root = self.desired is not None and options.path_pulls_root
        self.tau_w, self.tau_xz = _weights(self.tau), self.tau[:, None] * _XZ            # (B, 2), (B, 3)

        # the two frames, index 0: E while the root is decoded, then N (the next step's E); index 1: G
        root_pos, root_fwd, goal_pos, goal_fwd = st("root_pos"), st("root_fwd"), st("goal_pos"), st("goal_fwd")
        self.M = np.zeros((B, 2, 3, 3))                                                 # yaw matrices
        self.M[:, :, 1, 1] = 1.0
        yaw_matrix(root_fwd, out=self.M[:, 0])
        yaw_matrix(goal_fwd, out=self.M[:, 1])
        self.frame_pos = np.stack([root_pos, goal_pos], 1)                              # (B, 2, 3)
        self.frame_fwd = np.stack([root_fwd, goal_fwd], 1)                              # (B, 2, 3)
        self.goal_rows = np.zeros((B, 1, 3, 3))                                         # (G pos, 0, 0)
        self.goal_rows[:, 0, 0] = goal_pos
        self.goal_xz = np.ascontiguousarray(self.M[:, 1, :, 0::2])                       # (B, 3, 2)
        target_pos = st("target_pos")                                                   # (B, J, 3)
        J = target_pos.shape[1]
        self.target_pos = target_pos
        self.offsets = np.zeros((B, 2, NEXT_POS.stop, 3))        # added to the decoded positions (codec)
        self.offsets[:, 1, KEY_POS] = goal_pos[:, None]
        self.offsets[:, 1, JOINT_POS] = target_pos

        # the fed state of frame n (encoded in E): pos - E, fwd, up, vel, target pos - E, target fwd, target up
        pos, R = st("pos"), st("R")
        self.state = np.zeros((B, 7, J, 3))
        self.state[:, 0] = pos - root_pos[:, None]
        self.state[:, 1], self.state[:, 2], self.state[:, 3] = R[..., 2], R[..., 1], st("vel")
        self.state[:, 4] = target_pos - root_pos[:, None]
        self.state[:, 5], self.state[:, 6] = st("target_fwd"), st("target_up")
        self.hips0 = pos[:, HIPS]                                                       # (B, 3)
        self.style = st("style")

        self.traj, self.contacts = st("root_buffer"), st("contact_buffer")              # (B, 61, 9), (B, 31, 5)
        self.phases = np.zeros((B, tr.SAMPLES, PHASE_CHANNELS, 4))   # (u_x, u_y, A, F); u = (sin, cos) of phase 0
        self.phases[..., 1] = 1.0
        self.given = np.array([s.phase_buffer is not None for s in g])
        for b, s in enumerate(g):
            if s.phase_buffer is not None:
                self.phases[b] = s.phase_buffer

        self.out_R = np.zeros((K, B, J, 3, 3))
        self.out_hips = np.zeros((K, B, 3))
        self.out_contacts = np.zeros((K, B, self.contacts.shape[-1]))
        self.out_root = np.zeros((K, B, 3, 3))                                          # pos, fwd, vel

    def results(self) -> list[RolloutResult]:
        out = []
        for b in range(self.B):
            k = int(self.steps[b])
            r = RolloutResult(self.out_R[:k, b], self.out_hips[:k, b], self.out_contacts[:k, b],
                              self.out_root[:k, b, 1], self.out_root[:k, b, 0], True)
            r.finite = bool(np.all(np.isfinite(r.R)) and np.all(np.isfinite(r.hips)) and
                            np.all(np.isfinite(r.contacts)))
            out.append(r)
        return out


def rollout(run, setups: list[GapSetup], options: FillOptions = FillOptions(), progress=None,
            phase_init=None) -> list[RolloutResult]:
    """Run every gap to its end. run: X (B, INPUT.size) float32 -> Y (B, OUTPUT.size).

    progress: optional callable(done_steps, total_steps), called after every step (also a step timing hook).

    phase_init: optional X (B, INPUT.size) -> P (B, 13, C, 3) (a :class:`.phase_init.PhaseInitializer`'s
    ``predict``): the phase buffer of the first step of every gap without ``phase_buffer`` is filled from its
    prediction instead of zeros.

    The phase samples between the future keys are never refilled (docs/features.md §Buffer interpolation):
    the network sees only the 13 keys and only the pivot shifts into the past, so they are never read.
    """
    if not setups:
        return []
    order = sorted(range(len(setups)), key=lambda b: -setups[b].steps)
    gaps = _Batch([setups[b] for b in order], options)
    writer, reader = InputWriter(gaps.B), OutputReader(gaps.B)
    writer.views["style"][:, 0] = gaps.style
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        for n in range(gaps.K):                 # feed frame n, produce frame n + 1
            m = gaps.running[n]
            X = _encode(gaps, writer, n, m)
            if n == 0 and phase_init is not None and not gaps.given.all():   # given phases win over predicted ones
                free = ~gaps.given[:m]
                gaps.phases[:m][free] = buffer_from_keys(phase_init(X[free]))
                writer.write_phase(m, gaps.phases[:m, tr.KEYS])
            _advance(gaps, reader.load(run(X)), n, m, options)
            if progress is not None:
                progress(n + 1, gaps.K)
    results = [None] * gaps.B
    for b, r in zip(order, gaps.results(), strict=False):
        results[b] = r
    return results


def _encode(g: _Batch, writer: InputWriter, n: int, m: int) -> np.ndarray:
    """Shift the root buffer, blend the path in, write the input of frame n for the m running gaps -> X[:m]."""
    rb = g.traj[:m]
    tr.shift(rb)
    if g.desired is not None:
        tr.blend_toward(rb, g.desired[:m, n + 1:n + 1 + tr.SAMPLES - tr.PIVOT], g.tau[:m])
    writer.write_trajectory(m, rb[:, tr.KEYS], g.goal_rows[:m], g.goal_xz[:m])
    writer.write_time(m, g.T[:m] - n * DT)
    writer.write_state(m, g.state[:m], g.M[:m, 0])
    writer.write_contacts(m, g.contacts[:m, tr.KEYS])
    writer.write_phase(m, g.phases[:m, tr.KEYS])
    return writer.X[:m]


def _weights(t: np.ndarray) -> np.ndarray:
    """Blend weights t (...) -> (1 - t, t) (..., 2), as :func:`.kinematics.slerp_weighted` takes them."""
    return np.stack([1.0 - t, t], -1)


def _blend(ego, goal, t, w, dirs: slice, out=None):
    """Ego and goal world vectors (m, rows, 3) blended with per-gap weights t (m,) (w = (1 - t, t) (m, 2)):
    every row lerped, the unit rows ``dirs`` slerped. -> out (m, rows, 3); out may be ego."""
    d = slerp_weighted(ego[:, dirs], goal[:, dirs], w[:, None])
    out = np.add(ego, (goal - ego) * t[:, None, None], out=out)
    out[:, dirs] = d
    return out


def _advance(g: _Batch, Yz: np.ndarray, n: int, m: int, o: FillOptions) -> None:
    """From the outputs Yz (m, 1 + OUTPUT.size) of step n: frame n + 1 into the outputs, the buffers and the
    fed state of the m running gaps (docs/features.md §Runtime loop, steps 3-7)."""
    rb, lam, lam_w = g.traj[:m], g.lam[n, :m], g.lam_w[n, :m]
    g.contacts[:m, :-1] = g.contacts[:m, 1:]
    g.phases[:m, :tr.PIVOT] = g.phases[:m, 1:tr.PIVOT + 1]
    M, frame_pos, frame_fwd = g.M[:m], g.frame_pos[:m], g.frame_fwd[:m]

    # root (docs/features.md §Bi-directional blend lambda): ego in E, goal in G, blended in world space
    roots = decode_roots(Yz, M, frame_pos)                                       # (m, 2, 3, 3)
    roots[:, :, 1] = horizontal_unit(roots[:, :, 1], frame_fwd)
    nxt = _blend(roots[:, 0], roots[:, 1], lam, lam_w, _ROOT_FWD, out=g.out_root[n, :m])  # (m, 3, 3) pos, fwd, vel
    if g.pull_root:                # the desired root of frame n + 1, blended in with tau
        _blend(nxt, g.desired[:m, n + 1].reshape(m, 3, 3), g.tau[:m], g.tau_w[:m], _ROOT_FWD, out=nxt)
    frame_pos[:, 0], frame_fwd[:, 0] = nxt[:, ROOT_POS], nxt[:, 1]               # E <- N
    yaw_matrix(nxt[:, 1], out=M[:, 0])

    # future keys (2) in N / G and the pose (3) in N / H_b, blended in one block
    g.offsets[:m, 0] = nxt[:, None, ROOT_POS]
    nb = decode_next(Yz, M, g.offsets[:m])                                       # (m, 2, NEXT_ROWS, 3)
    ego_hips = nb[:, 0, JOINT_POS.start + HIPS]
    bl = _blend(nb[:, 0], nb[:, 1], lam, lam_w, NEXT_DIRS)                       # (m, NEXT_ROWS, 3)
    tr.correct_keys(rb, (bl[:, KEY_POS], bl[:, KEY_FWD], bl[:, KEY_VEL]), o.trajectory_correction)
    rb[:, tr.PIVOT] = nxt.reshape(m, 9)
    tr.interpolate_between_keys(rb)

    # the pose (docs/features.md §Pose decoding and smoothing), fed back in E = N
    hips_pred = bl[:, JOINT_POS.start + HIPS]
    if g.pull_root:                # on a path the Hips keep their ego offset from the (pulled) root
        hips_pred += (ego_hips - hips_pred) * g.tau_xz[:m]
    R = look_matrix(bl[:, JOINT_FWD], bl[:, JOINT_UP], out=g.out_R[n, :m])
    v = bl[:, JOINT_VEL]
    prev = g.out_hips[n - 1, :m] if n else g.hips0[:m]
    hips = g.out_hips[n, :m]
    hips[...] = blend.smooth_position(prev, v[:, HIPS], hips_pred, o.position_smoothing, DT)
    state, e = g.state[:m], nxt[:, None, ROOT_POS]
    np.subtract(fk_positions(R, hips), e, out=state[:, 0])
    state[:, 1], state[:, 2], state[:, 3] = R[..., 2], R[..., 1], v
    np.subtract(g.target_pos[:m], e, out=state[:, 4])

    # contacts and phases (docs/features.md §Contacts, §Phase update)
    c = g.out_contacts[n, :m]
    c[...] = blend.smooth_contacts(Yz[:, YZ_CONTACTS], o.contact_power)
    g.contacts[:m, -1] = c
    pred = Yz[:, YZ_PHASE].reshape(m, PAST_KEYS, PHASE_CHANNELS, 4)
    phase.update_samples(g.phases[:m, tr.PIVOT_KEYS], pred, DT, o.phase_stability)
