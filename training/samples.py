"""Training samples (X, Y) of the in-betweener, drawn from prepared takes (docs/network.md §Training samples).

A :class:`SampleBank` holds every take (standard and mirrored) as flat arrays
and draws random samples: a frame i, an integer target offset k in 1..60
(never past the take's end; for a share ``long_share`` of them in
1..``long_target``), and, for a share of samples, a cold start
(history before a frame s <= i frozen: root held still, zero velocities,
contacts from the pose at s, phases zero).  Features are packed with
``model_runtime.features`` so training and runtime share one definition.

Phases as the runtime has them: the runtime has no phase encoder, so a gap's
phase buffer starts at zero and fills with the network's own predictions.  At
a gap's first step (age 0) every phase key is zero; ``age`` steps later the
keys before the gap's start are still zero.  Cold samples are drawn that way
(with a share ``fresh_share`` at age 0), and so is a share
``phaseless_history`` of samples with history (real motion before the key,
phases only from the key on).
"""
from __future__ import annotations

import dataclasses

import numpy as np

from model_runtime import features as FT
from model_runtime import quat
from model_runtime.styles import STYLES, style_vector

Z = np.array([0.0, 0.0, 1.0], dtype=np.float32)


@dataclasses.dataclass(frozen=True)
class SampleConfig:
    max_target: int = FT.MAX_TARGET_FRAMES
    cold_share: float = 0.25
    cold_max_age: int = 30       # frames since the frozen start, for cold samples
    style_dropout: float = 0.3   # share of samples with style "Auto" (zeros)
    fresh_share: float = 0.0     # share of cold / phaseless samples at age 0 (all phase keys zero)
    phaseless_history: float = 0.0   # share of samples with history whose phases start at the key
    zero_phase: bool = False     # ablation: gating input zeroed
    long_share: float = 0.0      # share of samples whose target offset is drawn from 1..long_target instead
    long_target: int = 120       # (gaps longer than max_target: the time to target the runtime feeds them)


class SampleBank:
    def __init__(self, takes: list[dict], phases: list[dict]):
        """takes: prepared take dicts; phases: matching dicts with std_phase/mir_phase (F, C, 3)."""
        keys = ("world_pos", "world_rot", "world_vel", "root_pos", "root_rot", "root_vel", "contacts")
        cols = {k: [] for k in keys + ("phase",)}
        styles, lens = [], []
        for t, ph in zip(takes, phases, strict=False):
            for p in ("std_", "mir_"):
                for k in keys:
                    cols[k].append(t[p + k].astype(np.float32))
                cols["phase"].append(ph[p + "phase"].astype(np.float32))
                lens.append(len(t[p + "world_pos"]))
                st = str(t["style"])
                styles.append(style_vector(st if st else None))
        self.a = {k: np.concatenate(v) for k, v in cols.items()}
        self.lens = np.array(lens)
        self.starts = np.concatenate([[0], np.cumsum(self.lens)[:-1]])
        self.styles = np.stack(styles).astype(np.float32)
        self.n_frames = int(self.lens.sum())

    # ------------------------------------------------------------ index helpers
    def _frames(self, seq, t):
        """Take-local frame indices t (B, K) -> (flat index with mirrored time, beyond-boundary mask sign)."""
        n = self.lens[seq][:, None]
        tr = np.where(t < 0, -t, t)
        tr = np.where(tr > n - 1, 2 * (n - 1) - tr, tr)
        tr = np.clip(tr, 0, n - 1)
        return self.starts[seq][:, None] + tr

    def _root_pos(self, seq, t):
        """Root positions with point reflection outside the clip (B, K, 3)."""
        n = self.lens[seq][:, None]
        flat = self._frames(seq, t)
        p = self.a["root_pos"][flat]
        lo = t < 0
        hi = t > n - 1
        b0 = self.a["root_pos"][self.starts[seq]][:, None]
        b1 = self.a["root_pos"][self.starts[seq] + self.lens[seq] - 1][:, None]
        p = np.where(lo[..., None], 2 * b0 - p, p)
        p = np.where(hi[..., None], 2 * b1 - p, p)
        return p

    def _phase(self, seq, t):
        """(phi, f, A) at take-local frames t (B, K) with reflected phase continuation -> (B, K, C, 3)."""
        n = self.lens[seq][:, None]
        flat = self._frames(seq, t)
        ph = self.a["phase"][flat].copy()
        for bad, edge in ((t < 0, np.zeros_like(n)), (t > n - 1, n - 1)):
            if bad.any():
                e = self.a["phase"][self.starts[seq][:, None] + edge]  # (B,1,C,3)
                e = np.broadcast_to(e, ph.shape)
                ph[..., 0] = np.where(bad[..., None], 2 * e[..., 0] - ph[..., 0], ph[..., 0])
        return ph

    # ------------------------------------------------------------ sampling
    def draw(self, rng: np.random.Generator, n: int, cfg: SampleConfig = SampleConfig()):
        """Random (seq, i, k, age, drop_style, phase_age) with i+1 and i+k inside the take (see :meth:`build`)."""
        ok = self.lens >= 3
        w = np.where(ok, self.lens - 2, 0).astype(np.float64)
        seq = rng.choice(len(self.lens), size=n, p=w / w.sum())
        i = (rng.random(n) * (self.lens[seq] - 2)).astype(np.int64)
        kmax = np.minimum(cfg.max_target, self.lens[seq] - 1 - i)
        k = 1 + (rng.random(n) * kmax).astype(np.int64)
        if cfg.long_share > 0.0:             # (drawn only then: the default keeps its random stream)
            long = rng.random(n) < cfg.long_share
            k_long = 1 + (rng.random(n) * np.minimum(cfg.long_target, self.lens[seq] - 1 - i)).astype(np.int64)
            k = np.where(long, k_long, k)
        cold = rng.random(n) < cfg.cold_share
        age = np.where(cold, self._ages(rng, n, cfg), -1)
        age = np.minimum(age, i)   # history cannot start before the take
        age = np.where(cold, age, -1)
        drop = rng.random(n) < cfg.style_dropout
        phase_age = age
        if cfg.phaseless_history > 0.0:      # (drawn only then: the default keeps its random stream)
            phaseless = ~cold & (rng.random(n) < cfg.phaseless_history)
            phase_age = np.where(phaseless, np.minimum(self._ages(rng, n, cfg), i), age)
        return seq, i, k, age, drop, phase_age

    @staticmethod
    def _ages(rng, n, cfg: SampleConfig):
        """Steps since a gap's start (n,): 0 with probability fresh_share, else uniform in 0..cold_max_age."""
        age = (rng.random(n) * (cfg.cold_max_age + 1)).astype(np.int64)
        if cfg.fresh_share > 0.0:
            age = np.where(rng.random(n) < cfg.fresh_share, 0, age)
        return age

    def build(self, seq, i, k, age, drop_style, phase_age=None, cfg: SampleConfig = SampleConfig()):
        """Samples -> X (B, INPUT.size), Y (B, OUTPUT.size) float32.

        age (B,): frames since a cold start's frozen frame, -1 = real history. phase_age (B,): frames since the
        phases start (keys before are zero; 0 = every key zero), -1 = real phases; default: as ``age``.
        """
        A = self.a
        base = self.starts[seq]
        fi, fn, fg = base + i, base + i + 1, base + i + k
        E_p, E_r = A["root_pos"][fi], A["root_rot"][fi]
        N_p, N_r, N_v = A["root_pos"][fn], A["root_rot"][fn], A["root_vel"][fn]
        G_p, G_r = A["root_pos"][fg], A["root_rot"][fg]
        cold = age >= 0
        s = np.where(cold, i - np.maximum(age, 0), -10**9)[:, None]   # first real frame (cold) or none

        # trajectory keys of frame i+1
        tk = (i + 1)[:, None] + FT.KEY_STEP * (np.arange(FT.TRAJ_KEYS) - FT.TRAJ_KEYS // 2)[None]
        frozen = tk < s
        tkf = self._frames(seq, tk)
        tp = self._root_pos(seq, tk)
        tr = A["root_rot"][tkf]
        tv = A["root_vel"][tkf].copy()
        sflat = base + np.maximum(s[:, 0], 0)
        tp = np.where(frozen[..., None], A["root_pos"][sflat][:, None], tp)
        tr = np.where(frozen[..., None], A["root_rot"][sflat][:, None], tr)
        tv = np.where(frozen[..., None], 0.0, tv)
        tf = quat.rotate(tr, np.broadcast_to(Z, tp.shape))

        # contacts of the past keys of frame i
        ck = i[:, None] + FT.KEY_STEP * (np.arange(FT.PAST_KEYS) - (FT.PAST_KEYS - 1))[None]
        cont = A["contacts"][self._frames(seq, ck)]
        cont = np.where((ck < s)[..., None], A["contacts"][sflat][:, None], cont)

        # phases of the keys of frame i (gating input)
        pk = i[:, None] + FT.KEY_STEP * (np.arange(FT.TRAJ_KEYS) - FT.TRAJ_KEYS // 2)[None]
        ph = self._phase(seq, pk)
        pa = age if phase_age is None else phase_age
        ps = np.where(pa >= 0, i - np.maximum(pa, 0), -10**9)[:, None]
        fresh = (pa == 0)[:, None] if cfg.fresh_share > 0.0 else False    # the gap's first step: all keys zero
        amp = np.where(((pk < ps) | fresh)[..., None], 0.0, ph[..., 2])
        gate = amp[..., None] * np.stack([np.sin(2 * np.pi * ph[..., 0]), np.cos(2 * np.pi * ph[..., 0])], -1)
        if cfg.zero_phase:
            gate = np.zeros_like(gate)

        vel = A["world_vel"][fi].copy()
        vel[cold & (age == 0)] = 0.0        # a cold start key has no velocity
        style = np.where(drop_style[:, None], 0.0, self.styles[seq])

        X = FT.encode_input(
            root_pos=E_p, root_rot=E_r, goal_pos=G_p, goal_rot=G_r,
            traj_pos=tp, traj_fwd=tf, traj_vel=tv, time_to_target=k / FT.FPS, style=style,
            pos=A["world_pos"][fi], rot=A["world_rot"][fi], vel=vel,
            target_pos=A["world_pos"][fg], target_rot=A["world_rot"][fg],
            contacts=cont, phase=gate)

        fk_ = (i + 1)[:, None] + FT.KEY_STEP * np.arange(1, FT.FUTURE_KEYS + 1)[None]
        fkf = self._frames(seq, fk_)
        fp = self._root_pos(seq, fk_)
        ff = quat.rotate(A["root_rot"][fkf], np.broadcast_to(Z, fp.shape))
        fv = A["root_vel"][fkf]
        ok_ = (i + 1)[:, None] + FT.KEY_STEP * np.arange(FT.PAST_KEYS)[None]
        pho = self._phase(seq, ok_)
        ang = 2 * np.pi * pho[..., 0]
        phase_out = np.stack([pho[..., 2] * np.sin(ang), pho[..., 2] * np.cos(ang), pho[..., 2], pho[..., 1]], -1)
        Y = FT.encode_output(
            root_pos=E_p, root_rot=E_r, goal_pos=G_p, goal_rot=G_r,
            next_root_pos=N_p, next_root_rot=N_r, next_root_vel=N_v,
            future_pos=fp, future_fwd=ff, future_vel=fv,
            next_pos=A["world_pos"][fn], next_rot=A["world_rot"][fn], next_vel=A["world_vel"][fn],
            target_pos=A["world_pos"][fg], next_contacts=A["contacts"][fn], phase_out=phase_out)
        return X, Y

    def sample(self, rng, n, cfg: SampleConfig = SampleConfig()):
        return self.build(*self.draw(rng, n, cfg), cfg=cfg)


__all__ = ["SampleBank", "SampleConfig", "STYLES"]
