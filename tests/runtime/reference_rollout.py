"""A frozen copy of the runtime loop before it was made lean: the slow reference of tests/runtime/test_lean_step.py.

This is model_runtime/rollout.py as it was, with the per-step helpers it used from codec.py, kinematics.py,
blend.py, phase.py and trajectory.py copied in unchanged (one module-level function each), so later changes to
those modules cannot change the reference. It allocates and recomputes everything per step on purpose. Only
data that never changes (feature layouts, skeleton, the phase initializer's buffer filling, the dataclasses)
comes from model_runtime.
"""
from __future__ import annotations

import numpy as np

from model_runtime.features import FUTURE_KEYS, INPUT, KEY_STEP, KEY_TIMES, OUTPUT, PAST_KEYS, PHASE_CHANNELS, \
    TRAJ_KEYS
from model_runtime.phase_init import buffer_from_keys
from model_runtime.rollout import RolloutResult
from model_runtime.skeleton import FPS, HIPS, SKELETON
from model_runtime.types import FillOptions

DT = 1.0 / FPS
EPS = 1e-8
TWO_PI = 2.0 * np.pi

# ---------------------------------------------------------------- kinematics.py
PARENTS = np.array(SKELETON.parents)
_XZ = np.array([1.0, 0.0, 1.0])


def _ancestors() -> np.ndarray:
    a = np.zeros((SKELETON.n_joints, SKELETON.n_joints - 1))
    for j in range(1, SKELETON.n_joints):
        k = j
        while k > 0:
            a[j, k - 1] = 1.0
            k = SKELETON.parents[k]
    return a


ANCESTORS = _ancestors()


def horizontal_unit(v, fallback=(0.0, 0.0, 1.0)):
    h = v * _XZ
    n = np.sqrt((h * h).sum(-1))[..., None]
    if np.all(n > 1e-9):
        return h / n
    return np.where(n > 1e-9, h / np.maximum(n, 1e-12), np.asarray(fallback, dtype=np.float64))


def unit(v):
    return v / np.maximum(np.sqrt((v * v).sum(-1)), EPS)[..., None]


def slerp_dir(a, b, t):
    t = np.asarray(t, dtype=np.float64)[..., None]
    d = np.clip((a * b).sum(-1)[..., None], -1.0, 1.0)
    theta = np.arccos(d)
    s = np.sin(theta)
    ok = s > 1e-6
    if np.all(ok):
        r = (np.sin((1.0 - t) * theta) * a + np.sin(t * theta) * b) / s
    else:
        s_safe = np.where(ok, s, 1.0)
        wa = np.where(ok, np.sin((1.0 - t) * theta) / s_safe, 1.0 - t)
        wb = np.where(ok, np.sin(t * theta) / s_safe, t)
        r = wa * a + wb * b
    n = np.sqrt((r * r).sum(-1))[..., None]
    if np.all(n > 1e-9):
        return r / n
    return np.where(n > 1e-9, r / np.maximum(n, 1e-12), a)


def cross(a, b):
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    return np.stack([a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0], axis=-1)


def look_matrix(forward, up):
    z = unit(forward)
    M = np.empty(z.shape + (3,))
    x = cross(up, z)
    xn = np.sqrt((x * x).sum(-1))[..., None]
    bad = xn < 1e-6
    if np.any(bad):
        alt = cross(np.where(np.abs(z[..., :1]) < 0.9, [1.0, 0, 0], [0, 1.0, 0]), z)
        x = np.where(bad, alt, x)
        xn = np.sqrt((x * x).sum(-1))[..., None]
    x = x / np.maximum(xn, EPS)
    M[..., 0] = x
    M[..., 2] = z
    x0, x1, x2 = x[..., 0], x[..., 1], x[..., 2]
    z0, z1, z2 = z[..., 0], z[..., 1], z[..., 2]
    M[..., 0, 1] = z1 * x2 - z2 * x1
    M[..., 1, 1] = z2 * x0 - z0 * x2
    M[..., 2, 1] = z0 * x1 - z1 * x0
    return M


def fk_positions(world_R, hips_pos, offsets=SKELETON.offsets):
    d = np.einsum("...jik,jk->...ji", world_R[..., PARENTS[1:], :, :], offsets[1:])
    return hips_pos[..., None, :] + np.einsum("jk,...kc->...jc", ANCESTORS, d)


# ---------------------------------------------------------------- blend.py
def bidirectional_lambda(elapsed, total, schedule="quadratic", enabled=True):
    x = np.clip(np.asarray(elapsed, np.float64) / np.asarray(total, np.float64), 0.0, 1.0)
    if not enabled:
        return np.zeros_like(x)
    if schedule == "quadratic":
        return x * x
    if schedule == "smoothstep":
        return np.where(x < 0.5, 2.0 * x * x, 1.0 - 2.0 * (1.0 - x) ** 2)
    raise ValueError(schedule)


def skewed_smoothstep(x, power=3.0, threshold=0.5):
    x = np.asarray(x, np.float64)
    lo = threshold * (np.clip(x, 0.0, threshold) / threshold) ** power
    hi = 1.0 - (1.0 - threshold) * (np.clip(1.0 - x, 0.0, 1.0 - threshold) / (1.0 - threshold)) ** power
    return np.where(x < threshold, lo, hi)


def smooth_contacts(raw, power=3.0, threshold=0.5):
    return skewed_smoothstep(np.clip(np.asarray(raw, np.float64), 0.0, 1.0), power, threshold)


def lerp(a, b, t):
    return a + (b - a) * t


def smooth_position(prev_pos, vel, predicted, weight=0.5, dt=1.0 / 30.0):
    return lerp(prev_pos + vel * dt, predicted, weight)


def blend_root(ego, goal, lam):
    l3 = lam[:, None]
    return lerp(ego[0], goal[0], l3), slerp_dir(ego[1], goal[1], lam), lerp(ego[2], goal[2], l3)


# ---------------------------------------------------------------- phase.py
def phase_value(u):
    return np.mod(np.arctan2(u[..., 0], u[..., 1]) / TWO_PI, 1.0)


def advance(u, shift_cycles):
    a = TWO_PI * np.asarray(shift_cycles, np.float64)
    c, s = np.cos(a), np.sin(a)
    return np.stack([u[..., 0] * c + u[..., 1] * s, u[..., 1] * c - u[..., 0] * s], axis=-1)


def phase_update(u, pred, dt=1.0 / 30.0, stability=0.5):
    A = np.abs(pred[..., 2])
    F = np.abs(pred[..., 3])
    u_adv = advance(u, F * dt)
    x, y = pred[..., 0], pred[..., 1]
    d = np.arctan2(x * u_adv[..., 1] - y * u_adv[..., 0], y * u_adv[..., 1] + x * u_adv[..., 0]) / TWO_PI
    return advance(u_adv, stability * d), A, F


def phase_interpolate(u_prev, u_next, A_prev, A_next, F_prev, F_next, w):
    delta = np.mod(phase_value(u_next) - phase_value(u_prev), 1.0)
    return advance(u_prev, w * delta), A_prev + (A_next - A_prev) * w, F_prev + (F_next - F_prev) * w


# ---------------------------------------------------------------- trajectory.py
SAMPLES = (TRAJ_KEYS - 1) * KEY_STEP + 1
PIVOT = SAMPLES // 2
POS, FWD, VEL = slice(0, 3), slice(3, 6), slice(6, 9)
FUTURE_KEY_SAMPLES = PIVOT + KEY_STEP * np.arange(1, FUTURE_KEYS + 1)
_W = (np.arange(KEY_STEP) / KEY_STEP)[None, None, :, None]


def pack(pos, fwd, vel):
    return np.concatenate([pos, fwd, vel], axis=-1)


def shift(buf):
    buf[:, :-1] = buf[:, 1:]


def blend_toward(buf, desired, weight, start=PIVOT):
    cur = buf[:, start:]
    w = weight[:, None, None]
    cur[..., POS] += (desired[..., POS] - cur[..., POS]) * w
    cur[..., VEL] += (desired[..., VEL] - cur[..., VEL]) * w
    cur[..., FWD] = slerp_dir(cur[..., FWD], desired[..., FWD], np.broadcast_to(weight[:, None], cur.shape[:2]))


def correct_keys(buf, keys, correction):
    if correction >= 1.0:
        buf[:, FUTURE_KEY_SAMPLES] = pack(*keys)
        return
    cur = buf[:, FUTURE_KEY_SAMPLES]
    pos = cur[..., POS] + (keys[0] - cur[..., POS]) * correction
    vel = cur[..., VEL] + (keys[2] - cur[..., VEL]) * correction
    fwd = slerp_dir(cur[..., FWD], keys[1], np.full(cur.shape[:2], correction))
    buf[:, FUTURE_KEY_SAMPLES] = pack(pos, fwd, vel)


def interpolate_between_keys(buf):
    B = buf.shape[0]
    keys = buf[:, PIVOT::KEY_STEP]
    a = keys[:, :-1, None]
    seg = a + (keys[:, 1:, None] - a) * _W
    seg[:, :, 1:, FWD] = horizontal_unit(seg[:, :, 1:, FWD])
    buf[:, PIVOT:SAMPLES - 1] = seg.reshape(B, KEY_STEP * FUTURE_KEYS, 9)


# ---------------------------------------------------------------- codec.py
def _block(layout, names):
    slots = [layout.slot(n) for n in names]
    return slice(layout.offset(names[0]), layout.offset(names[-1]) + slots[-1].size)


TRAJ_IN = ("traj.pos", "traj.dir", "traj.vel")
STATE_IN = ("state.pos", "state.fwd", "state.up", "state.vel", "target.pos", "target.fwd", "target.up")
_TRAJ_IN, _STATE_IN = _block(INPUT, TRAJ_IN), _block(INPUT, STATE_IN)
_POSE_EGO = _block(OUTPUT, ("pose.ego.pos", "pose.ego.fwd", "pose.ego.up", "pose.ego.vel"))
_POSE_GOAL = _block(OUTPUT, ("pose.goal.pos", "pose.goal.fwd", "pose.goal.up", "pose.goal.vel"))
_J = INPUT.slot("state.pos").count
_TK = INPUT.slot("traj.pos").count


def _out(name):
    s = OUTPUT.slot(name)
    return slice(OUTPUT.offset(name), OUTPUT.offset(name) + s.size), s.count


_ROOT_EGO, _ROOT_GOAL = _out("root.ego")[0], _out("root.goal")[0]
(_TRAJ_EGO, _FK), _TRAJ_GOAL = _out("traj.ego"), _out("traj.goal")[0]
CONTACTS_OUT = _out("contacts")[0]
PHASE_OUT = _out("phase")[0]


def yaw_matrix(f):
    M = np.zeros(f.shape[:-1] + (3, 3))
    M[..., 0, 0] = M[..., 2, 2] = f[..., 2]
    M[..., 0, 2] = f[..., 0]
    M[..., 2, 0] = -f[..., 0]
    M[..., 1, 1] = 1.0
    return M


class InputWriter:
    def __init__(self, capacity):
        self.X = np.zeros((capacity, INPUT.size), np.float32)
        self.views = {s.name: INPUT.get(self.X, s.name) for s in INPUT.slots}
        self.traj = self.X[:, _TRAJ_IN].reshape(capacity, len(TRAJ_IN), _TK, 2)
        self.state = self.X[:, _STATE_IN].reshape(capacity, len(STATE_IN), _J, 3)

    def encode(self, B, *, root_pos, M_root, goal_pos, M_goal, traj, time_to_target, style, pos, R, vel,
               target_pos, target_fwd, target_up, contacts, phase):
        t = np.array(traj, dtype=np.float64).reshape(B, _TK, 3, 3)
        t[:, :, 0] -= goal_pos[:, None]
        loc = t.reshape(B, _TK * 3, 3) @ M_goal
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
    B = y.shape[0]
    out = np.zeros((B, count, 3, 3))
    r = y.reshape(B, count, 3, 2)
    out[..., 0] = r[..., 0]
    out[..., 2] = r[..., 1]
    return out


def _roots_to_world(rows, frame_pos, M):
    B, K = rows.shape[:2]
    w = (rows.reshape(B, K * 3, 3) @ np.swapaxes(M, -1, -2)).reshape(B, K, 3, 3)
    w[:, :, 0] += frame_pos[:, None] * np.array([1.0, 0.0, 1.0])
    return w


def decode_root(Y, root_pos, M_root, goal_pos, M_goal):
    Y = np.asarray(Y, dtype=np.float64)
    ego = _roots_to_world(_xz_rows(Y[:, _ROOT_EGO], 1), root_pos, M_root)[:, 0]
    goal = _roots_to_world(_xz_rows(Y[:, _ROOT_GOAL], 1), goal_pos, M_goal)[:, 0]
    return ego, goal


def decode_traj(Y, next_pos, M_next, goal_pos, M_goal):
    Y = np.asarray(Y, dtype=np.float64)
    ego = _roots_to_world(_xz_rows(Y[:, _TRAJ_EGO], _FK), next_pos, M_next)
    goal = _roots_to_world(_xz_rows(Y[:, _TRAJ_GOAL], _FK), goal_pos, M_goal)
    ego[:, :, 1] = unit(ego[:, :, 1])
    goal[:, :, 1] = unit(goal[:, :, 1])
    return ego, goal


def decode_pose(Y, next_pos, M_next, M_goal, target_pos):
    B = Y.shape[0]
    Y = np.asarray(Y, dtype=np.float64)
    ego = (Y[:, _POSE_EGO].reshape(B, -1, 3) @ np.swapaxes(M_next, -1, -2)).reshape(B, 4, _J, 3)
    goal = (Y[:, _POSE_GOAL].reshape(B, -1, 3) @ np.swapaxes(M_goal, -1, -2)).reshape(B, 4, _J, 3)
    ego[:, 0] += next_pos[:, None]
    goal[:, 0] += target_pos
    ego[:, 1:3] = unit(ego[:, 1:3])
    goal[:, 1:3] = unit(goal[:, 1:3])
    return ego, goal


# ---------------------------------------------------------------- rollout.py
PHASE_KEY_SAMPLES = PIVOT + KEY_STEP * np.arange(PAST_KEYS)
_PH_INNER = np.array([s for s in range(PIVOT, SAMPLES) if (s - PIVOT) % KEY_STEP])
_PH_PREV = PIVOT + KEY_STEP * ((_PH_INNER - PIVOT) // KEY_STEP)
_PH_W = ((_PH_INNER - PIVOT) % KEY_STEP / KEY_STEP)[None, :, None]


def rollout(run, setups, options=FillOptions(), progress=None, interpolate_phase=False, phase_init=None):
    """The loop as it was: same arguments and results as model_runtime.rollout.rollout."""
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
        desired = np.zeros((B, K + SAMPLES + 1, 9))
        for b, s in enumerate(g):
            if s.desired is not None:
                desired[b, :len(s.desired)] = s.desired
                desired[b, len(s.desired):] = s.desired[-1]
    root_pos, root_fwd, goal_pos, goal_fwd = st("root_pos"), st("root_fwd"), st("goal_pos"), st("goal_fwd")
    pos, R, vel = st("pos"), st("R"), st("vel")
    target_pos, target_fwd, target_up = st("target_pos"), st("target_fwd"), st("target_up")
    rbuf, cbuf, style = st("root_buffer"), st("contact_buffer"), st("style")
    M_goal = yaw_matrix(goal_fwd)
    pbuf = np.zeros((B, SAMPLES, PHASE_CHANNELS, 4))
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
        for n in range(K):
            m = int(np.count_nonzero(steps > n))
            rb = rbuf[:m]
            shift(rb)
            if use_path:
                blend_toward(rb, desired[:m, n + 1:n + 1 + SAMPLES - PIVOT], tau[:m])
            M_e, M_g = yaw_matrix(root_fwd[:m]), M_goal[:m]
            encode = lambda ph, m=m, M_e=M_e, M_g=M_g, rb=rb, n=n: writer.encode(  # noqa: E731
                m, root_pos=root_pos[:m], M_root=M_e, goal_pos=goal_pos[:m], M_goal=M_g,
                traj=rb[:, ::KEY_STEP], time_to_target=T[:m] - n * DT, style=style[:m],
                pos=pos[:m], R=R[:m], vel=vel[:m], target_pos=target_pos[:m], target_fwd=target_fwd[:m],
                target_up=target_up[:m], contacts=cbuf[:m, ::KEY_STEP], phase=ph[..., 0:2] * ph[..., 2:3])
            X = encode(pbuf[:m, ::KEY_STEP])
            if n == 0 and phase_init is not None and not given.all():
                free = ~given[:m]
                pbuf[:m][free] = buffer_from_keys(phase_init(X[free]))
                X = encode(pbuf[:m, ::KEY_STEP])
            Y = np.asarray(run(X), dtype=np.float64)
            cbuf[:m, :-1] = cbuf[:m, 1:]
            pbuf[:m, :PIVOT] = pbuf[:m, 1:PIVOT + 1]
            lam = bidirectional_lambda((n + 1) * DT, T[:m], options.lambda_schedule, options.bidirectional)
            l1, l2, l3 = lam[:, None], lam[:, None, None], lam[:, None, None, None]

            ego, goal = decode_root(Y, root_pos[:m], M_e, goal_pos[:m], M_g)
            e_f, g_f = horizontal_unit(ego[:, 1], root_fwd[:m]), horizontal_unit(goal[:, 1], goal_fwd[:m])
            n_pos, n_fwd, n_vel = blend_root((ego[:, 0], e_f, ego[:, 2]), (goal[:, 0], g_f, goal[:, 2]), lam)
            if pull_root:
                n_pos, n_fwd, n_vel = blend_root(
                    (n_pos, n_fwd, n_vel), tuple(desired[:m, n + 1, sl] for sl in (POS, FWD, VEL)), tau[:m])
            M_n = yaw_matrix(n_fwd)

            t_ego, t_goal = decode_traj(Y, n_pos, M_n, goal_pos[:m], M_g)
            p_ego, p_goal = decode_pose(Y, n_pos, M_n, M_g, target_pos[:m])
            dirs = slerp_dir(np.concatenate([t_ego[:, :, 1], p_ego[:, 1:3].reshape(m, 2 * J, 3)], 1),
                             np.concatenate([t_goal[:, :, 1], p_goal[:, 1:3].reshape(m, 2 * J, 3)], 1), l1)
            nk = t_ego.shape[1]
            keys = t_ego + (t_goal - t_ego) * l3
            keys[:, :, 1] = dirs[:, :nk]
            correct_keys(rb, (keys[:, :, 0], keys[:, :, 1], keys[:, :, 2]), options.trajectory_correction)
            rb[:, PIVOT] = pack(n_pos, n_fwd, n_vel)
            interpolate_between_keys(rb)

            v = p_ego[:, 3] + (p_goal[:, 3] - p_ego[:, 3]) * l2
            hips_pred = p_ego[:, 0, HIPS] + (p_goal[:, 0, HIPS] - p_ego[:, 0, HIPS]) * l1
            if pull_root:
                hips_pred[:, [0, 2]] += (p_ego[:, 0, HIPS][:, [0, 2]] - hips_pred[:, [0, 2]]) * tau[:m, None]
            Rn = look_matrix(dirs[:, nk:nk + J], dirs[:, nk + J:])
            hips = smooth_position(pos[:m, HIPS], v[:, HIPS], hips_pred, w_pos, DT)
            pos[:m] = fk_positions(Rn, hips)
            R[:m] = Rn
            vel[:m] = v
            root_pos[:m], root_fwd[:m] = n_pos, n_fwd

            c = smooth_contacts(Y[:, CONTACTS_OUT], options.contact_power)
            cbuf[:m, -1] = c
            pred = Y[:, PHASE_OUT].reshape(m, PAST_KEYS, PHASE_CHANNELS, 4)
            pk = pbuf[:m, PHASE_KEY_SAMPLES]
            u, A, F = phase_update(pk[..., 0:2], pred, DT, options.phase_stability)
            pbuf[:m, PHASE_KEY_SAMPLES] = np.concatenate([u, A[..., None], F[..., None]], axis=-1)
            if interpolate_phase:
                a, b = pbuf[:m, _PH_PREV], pbuf[:m, _PH_PREV + KEY_STEP]
                ui, Ai, Fi = phase_interpolate(a[..., 0:2], b[..., 0:2], a[..., 2], b[..., 2], a[..., 3], b[..., 3],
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
