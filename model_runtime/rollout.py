"""The batched autoregressive loop at 30 Hz: all gaps through one network run per step.

A :class:`GapSetup` is the prepared initial state of one gap (see :mod:`.gapsetup`).
:func:`rollout` stacks them, sorted by length so the gaps still running are always a
prefix of the batch, and steps until the longest is done. Output per gap: world
rotation matrices, Hips positions, smoothed contacts and roots of frames 1..K.

Per step, in the order of docs/features.md §Runtime loop: shift the root buffer, blend the path in with tau,
encode, run, shift the past contacts/phases, lambda, decode + blend root, future keys and
pose (ego / goal in world space), contacts, phases, buffer interpolation. The pose is made
self-consistent: joint rotations are the blended predicted ones (look rotations of the
blended forward/up axes), the Hips position is the blended prediction smoothed with
lerp(prev + v/30, p, w) (w = FillOptions.position_smoothing: 0.25, the reference 0.5), and
every other joint position follows by FK with the skeleton's offsets; this FK-consistent
state (with the blended predicted velocities) is fed back.
"""
from __future__ import annotations

import dataclasses

import numpy as np

from . import blend, phase
from . import trajectory as tr
from .codec import CONTACTS_OUT, PHASE_OUT, InputWriter, decode_pose, decode_root, decode_traj, yaw_matrix
from .features import PAST_KEYS, PHASE_CHANNELS
from .phase_init import buffer_from_keys
from .kinematics import fk_positions, horizontal_unit, look_matrix, slerp_dir
from .skeleton import FPS, HIPS
from .types import FillOptions

DT = 1.0 / FPS
PHASE_KEY_SAMPLES = tr.PIVOT + tr.KEY_STEP * np.arange(PAST_KEYS)       # 30, 35, ..., 60
_PH_INNER = np.array([s for s in range(tr.PIVOT, tr.SAMPLES) if (s - tr.PIVOT) % tr.KEY_STEP])
_PH_PREV = tr.PIVOT + tr.KEY_STEP * ((_PH_INNER - tr.PIVOT) // tr.KEY_STEP)
_PH_W = ((_PH_INNER - tr.PIVOT) % tr.KEY_STEP / tr.KEY_STEP)[None, :, None]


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


def rollout(run, setups: list[GapSetup], options: FillOptions = FillOptions(), progress=None,
            interpolate_phase: bool = False, phase_init=None) -> list[RolloutResult]:
    """Run every gap to its end. run: X (B, INPUT.size) float32 -> Y (B, OUTPUT.size).

    phase_init: optional X (B, INPUT.size) -> P (B, 13, C, 3) (a :class:`.phase_init.PhaseInitializer`'s
    ``predict``): the phase buffer of the first step of every gap without ``phase_buffer`` is filled from its
    prediction instead of zeros.

    interpolate_phase: also refill the phase samples between the future keys (docs/features.md §Buffer interpolation). They are never read:
    the network sees only the 13 keys and only the pivot shifts into the past, so the default skips them.
    """
    if not setups:
        return []
    order = sorted(range(len(setups)), key=lambda b: -setups[b].steps)
    g = [setups[b] for b in order]
    B, K = len(g), g[0].steps
    st = lambda name: np.stack([getattr(s, name) for s in g]).astype(np.float64)  # noqa: E731
    steps = np.array([s.steps for s in g])
    T = np.array([s.duration for s in g], np.float64)
    tau = np.array([s.tau if s.desired is not None else 0.0 for s in g], np.float64)
    desired = None
    if np.any(tau > 0):
        desired = np.zeros((B, K + tr.SAMPLES + 1, 9))
        for b, s in enumerate(g):
            if s.desired is not None:
                desired[b, :len(s.desired)] = s.desired
                desired[b, len(s.desired):] = s.desired[-1]
    root_pos, root_fwd, goal_pos, goal_fwd = st("root_pos"), st("root_fwd"), st("goal_pos"), st("goal_fwd")
    pos, R, vel = st("pos"), st("R"), st("vel")
    target_pos, target_fwd, target_up = st("target_pos"), st("target_fwd"), st("target_up")
    rbuf, cbuf, style = st("root_buffer"), st("contact_buffer"), st("style")
    M_goal = yaw_matrix(goal_fwd)
    pbuf = np.zeros((B, tr.SAMPLES, PHASE_CHANNELS, 4))   # (u_x, u_y, A, F); u = (sin, cos) of phase 0
    pbuf[..., 1] = 1.0
    given = np.array([s.phase_buffer is not None for s in g])
    for b, s in enumerate(g):
        if s.phase_buffer is not None:
            pbuf[b] = s.phase_buffer

    out_R = np.zeros((K, B) + R.shape[1:])
    out_hips = np.zeros((K, B, 3))
    out_contacts = np.zeros((K, B, cbuf.shape[-1]))
    out_fwd = np.zeros((K, B, 3))
    out_root = np.zeros((K, B, 3))
    writer = InputWriter(B)
    use_path = desired is not None
    pull_root = use_path and options.path_pulls_root
    w_pos = float(options.position_smoothing)

    J = pos.shape[1]
    with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
        for n in range(K):                      # feed frame n, produce frame n + 1
            m = int(np.count_nonzero(steps > n))
            rb = rbuf[:m]
            tr.shift(rb)
            if use_path:
                tr.blend_toward(rb, desired[:m, n + 1:n + 1 + tr.SAMPLES - tr.PIVOT], tau[:m])
            M_e, M_g = yaw_matrix(root_fwd[:m]), M_goal[:m]
            encode = lambda ph: writer.encode(  # noqa: E731
                m, root_pos=root_pos[:m], M_root=M_e, goal_pos=goal_pos[:m], M_goal=M_g,
                traj=rb[:, ::tr.KEY_STEP], time_to_target=T[:m] - n * DT, style=style[:m],
                pos=pos[:m], R=R[:m], vel=vel[:m], target_pos=target_pos[:m], target_fwd=target_fwd[:m],
                target_up=target_up[:m], contacts=cbuf[:m, ::tr.KEY_STEP], phase=ph[..., 0:2] * ph[..., 2:3])
            X = encode(pbuf[:m, ::tr.KEY_STEP])
            if n == 0 and phase_init is not None and not given.all():   # given phases win over predicted ones
                free = ~given[:m]
                pbuf[:m][free] = buffer_from_keys(phase_init(X[free]))
                X = encode(pbuf[:m, ::tr.KEY_STEP])
            Y = np.asarray(run(X), dtype=np.float64)
            cbuf[:m, :-1] = cbuf[:m, 1:]
            pbuf[:m, :tr.PIVOT] = pbuf[:m, 1:tr.PIVOT + 1]
            lam = blend.bidirectional_lambda((n + 1) * DT, T[:m], options.lambda_schedule, options.bidirectional)
            l1, l2, l3 = lam[:, None], lam[:, None, None], lam[:, None, None, None]

            # root (docs/features.md §Bi-directional blend lambda): ego in E, goal in G, blended in world space
            ego, goal = decode_root(Y, root_pos[:m], M_e, goal_pos[:m], M_g)
            e_f, g_f = horizontal_unit(ego[:, 1], root_fwd[:m]), horizontal_unit(goal[:, 1], goal_fwd[:m])
            n_pos, n_fwd, n_vel = blend.blend_root((ego[:, 0], e_f, ego[:, 2]), (goal[:, 0], g_f, goal[:, 2]), lam)
            if pull_root:              # the desired root of frame n + 1, blended in with tau
                n_pos, n_fwd, n_vel = blend.blend_root(
                    (n_pos, n_fwd, n_vel), tuple(desired[:m, n + 1, sl] for sl in (tr.POS, tr.FWD, tr.VEL)), tau[:m])
            M_n = yaw_matrix(n_fwd)

            # future keys (2) in N / G and the pose (3) in N / H_b; one slerp for key, joint fwd and up directions
            t_ego, t_goal = decode_traj(Y, n_pos, M_n, goal_pos[:m], M_g)
            p_ego, p_goal = decode_pose(Y, n_pos, M_n, M_g, target_pos[:m])
            dirs = slerp_dir(np.concatenate([t_ego[:, :, 1], p_ego[:, 1:3].reshape(m, 2 * J, 3)], 1),
                             np.concatenate([t_goal[:, :, 1], p_goal[:, 1:3].reshape(m, 2 * J, 3)], 1), l1)
            nk = t_ego.shape[1]
            keys = t_ego + (t_goal - t_ego) * l3
            keys[:, :, 1] = dirs[:, :nk]
            tr.correct_keys(rb, (keys[:, :, 0], keys[:, :, 1], keys[:, :, 2]), options.trajectory_correction)
            rb[:, tr.PIVOT] = tr.pack(n_pos, n_fwd, n_vel)
            tr.interpolate_between_keys(rb)

            v = p_ego[:, 3] + (p_goal[:, 3] - p_ego[:, 3]) * l2
            hips_pred = p_ego[:, 0, HIPS] + (p_goal[:, 0, HIPS] - p_ego[:, 0, HIPS]) * l1
            if pull_root:              # on a path the Hips keep their ego offset from the (pulled) root
                hips_pred[:, [0, 2]] += (p_ego[:, 0, HIPS][:, [0, 2]] - hips_pred[:, [0, 2]]) * tau[:m, None]
            Rn = look_matrix(dirs[:, nk:nk + J], dirs[:, nk + J:])
            hips = blend.smooth_position(pos[:m, HIPS], v[:, HIPS], hips_pred, w_pos, DT)
            pos[:m] = fk_positions(Rn, hips)
            R[:m] = Rn
            vel[:m] = v
            root_pos[:m], root_fwd[:m] = n_pos, n_fwd

            # contacts and phases (docs/features.md §Contacts, §Phase update)
            c = blend.smooth_contacts(Y[:, CONTACTS_OUT], options.contact_power)
            cbuf[:m, -1] = c
            pred = Y[:, PHASE_OUT].reshape(m, PAST_KEYS, PHASE_CHANNELS, 4)
            pk = pbuf[:m, PHASE_KEY_SAMPLES]
            u, A, F = phase.update(pk[..., 0:2], pred, DT, options.phase_stability)
            pbuf[:m, PHASE_KEY_SAMPLES] = np.concatenate([u, A[..., None], F[..., None]], axis=-1)
            if interpolate_phase:   # off by default: these samples never reach the network (see module doc)
                a, b = pbuf[:m, _PH_PREV], pbuf[:m, _PH_PREV + tr.KEY_STEP]
                ui, Ai, Fi = phase.interpolate(a[..., 0:2], b[..., 0:2], a[..., 2], b[..., 2], a[..., 3], b[..., 3],
                                               _PH_W)
                pbuf[:m, _PH_INNER] = np.concatenate([ui, Ai[..., None], Fi[..., None]], axis=-1)

            out_R[n, :m], out_hips[n, :m], out_contacts[n, :m], out_fwd[n, :m] = Rn, hips, c, n_fwd
            out_root[n, :m] = n_pos
            if progress is not None:
                progress(n + 1, K)

    results = [None] * B
    for b in range(B):
        k = int(steps[b])
        r = RolloutResult(out_R[:k, b], out_hips[:k, b], out_contacts[:k, b], out_fwd[:k, b], out_root[:k, b], True)
        r.finite = bool(np.all(np.isfinite(r.R)) and np.all(np.isfinite(r.hips)) and np.all(np.isfinite(r.contacts)))
        results[order[b]] = r
    return results
