"""The public in-betweening API: :class:`Inbetweener` fills gaps between key poses.

    ib = Inbetweener.load()                       # the shipped model (or a path)
    results = ib.fill([GapRequest(...), ...], fps=24)

One ``fill`` call runs every gap together, one onnxruntime run per 30 Hz step
(:mod:`.rollout`); each gap is then landed on its keys (:mod:`.landing`), its feet
locked by IK where the model predicts contacts (:mod:`.ik`), and resampled to the
requested fps (:mod:`.resample`). Bad requests raise InputError before any work;
nothing non-finite is ever returned.
"""
from __future__ import annotations

import collections
import math
import os

import numpy as np

from . import floor, motion, quat, timing
from .errors import InferenceError, InputError
from .gapsetup import build_setup, stretched, validate
from .ik import FOOT_CONTACTS, apply_foot_ik
from .kinematics import local_from_world
from .landing import land
from .plausibility import check_plausible
from .resample import resample
from .rollout import DT, rollout
from .floor_clamp import keep_above_floor
from .phase_init import PhaseInitializer, path_beside
from .session import DEFAULT_THREADS, ModelSession
from .short_gaps import interpolation_share, toward_interpolation
from .skeleton import FOOT_JOINTS, FPS, SKELETON, TOE_JOINTS
from .types import FillOptions, GapRequest, GapResult


def _keys_floor(c) -> float | None:
    """Canonical floor height of the gap: the user's (``GapRequest.floor_height``), else the one its two keys
    stand on (None when neither stands)."""
    if c.floor_height is not None:
        return c.floor_height
    keys = [quat.fk(q, p, SKELETON.offsets, SKELETON.parents)[0] for q, p in ((c.q0, c.p0), (c.q1, c.p1))]
    return floor.keys_floor(np.stack(keys))


class Inbetweener:
    """Fills gaps with a loaded PhaseBetween model.

    styles: style ids the model knows (without "AUTO"); info: the model's info dict (name, licence, fps, ...);
    max_gap_s: the longest gap accepted; options: the default :class:`FillOptions`.
    """

    def __init__(self, session: ModelSession, options: FillOptions | None = None,
                 phase_init: PhaseInitializer | None = None):
        self.session = session
        self.phase_init = phase_init
        self.styles: tuple[str, ...] = tuple(session.styles)
        if not session.weights_verified:  # no weights hash to check: probe its outputs instead
            check_plausible(session.run, self.styles, f"model {session.path.name}")
        self.info: dict = dict(session.info)
        self.max_gap_s: float = float(self.info.get("max_gap_s", 10.0))
        self.options = options or FillOptions()

    @classmethod
    def load(cls, path: str | os.PathLike | None = None, threads: int = DEFAULT_THREADS,
             options: FillOptions | None = None) -> "Inbetweener":
        """Load and check a model (None = the shipped model): its contract, then its weights hash, or for a
        model without one a plausibility probe; and the phase initializer beside it, if any.
        Raises ModelError / RuntimeUnavailableError."""
        session = ModelSession(path, threads=threads)
        init_path = path_beside(session.path)
        init = PhaseInitializer(init_path, threads=1) if init_path.is_file() else None
        return cls(session, options, init)

    def fill(self, requests: list[GapRequest], fps: float, progress=None,
             options: FillOptions | None = None) -> list[GapResult]:
        """Fill every gap; results in request order.

        fps: the output frame rate (frames i / fps, i = 1..round(duration_s * fps) - 1 are returned);
        progress: optional callable(done_steps, total_steps), once per 30 Hz step of the longest gap;
        options: overrides ``self.options`` (see :class:`FillOptions`).
        Raises InputError (bad request, nothing run), InferenceError (the model produced NaN/inf).
        """
        opts = options or self.options
        try:
            fps = float(fps)
        except (TypeError, ValueError):
            raise InputError(f"fps must be a positive number, got {fps!r}") from None
        if not math.isfinite(fps) or fps <= 0:
            raise InputError(f"fps must be a positive number, got {fps!r}")
        requests = list(requests)
        clean = [validate(r, i, fps, self.styles, self.max_gap_s) for i, r in enumerate(requests)]
        run_idx = [i for i, c in enumerate(clean) if c.steps > 0]
        scales = tuple(float(x) for x in opts.time_scales) or (1.0,)
        cand = [(i, sc) for i in run_idx for sc in (scales if clean[i].duration >= opts.timing_min_s else (1.0,))]
        setups = [build_setup(stretched(clean[i], sc), self.styles, opts.style_gain) for i, sc in cand]
        init = self.phase_init.predict if (opts.phase_init and self.phase_init is not None) else None
        rolled = rollout(self.session.run, setups, opts, progress, phase_init=init)
        bad = sorted({i for (i, _), r in zip(cand, rolled, strict=False) if not r.finite})
        if bad:
            raise InferenceError(f"the model produced invalid values (NaN/inf) for gap(s) {bad}; nothing was "
                                 "changed. Try keys closer together, a shorter gap or another style.")
        by_gap: dict[int, list] = {}
        n_cand = collections.Counter(i for i, _ in cand)
        for (i, sc), r in zip(cand, rolled, strict=False):
            weight = opts.timing_slide_weight if n_cand[i] > 1 else 0.0      # nothing to choose: no slide needed
            by_gap.setdefault(i, []).append(self._candidate(clean[i], sc, r, weight))
        out = []
        for i, c in enumerate(clean):
            cs = by_gap.get(i)
            best = None
            if cs:
                best = cs[timing.choose([x["cost"] for x in cs], [x["scale"] for x in cs], opts.timing_preference)]
            out.append(self._finish(c, best, fps, opts, i))
        return out

    @staticmethod
    def _candidate(c, scale: float, r, slide_weight: float = 0.0) -> dict:
        """One rollout (told duration scale * T) on the real frames: local rot, hips, contacts, facing, cost
        (timing, plus ``slide_weight`` times the planted slide of its feet where the gap has candidates)."""
        L = local_from_world(r.R)
        rot = quat.unroll(np.concatenate([c.q0[None], quat.from_matrix(L)]), axis=0)[1:]
        hips, contacts, fwd = r.hips, r.contacts, r.root_fwd
        if scale != 1.0:
            rot, hips, contacts, fwd = timing.retime(scale, rot, hips, contacts, fwd, (c.q0, c.p0, c.q1, c.p1),
                                                     c.duration, c.steps, DT)
        cost = timing.timing_cost(hips, c.p0, c.p1)
        if slide_weight > 0.0 and len(rot):
            wp = quat.fk(rot, hips, SKELETON.offsets, SKELETON.parents)[0]
            feet = wp[:, list(FOOT_JOINTS + TOE_JOINTS)][..., [0, 2]].reshape(len(rot), 2, 2, 2).swapaxes(1, 2)
            slide = timing.planted_slide(feet, contacts[:, list(FOOT_CONTACTS)])
            cost += slide_weight * timing.slide_cost(slide, c.p0, c.p1)
        return {"scale": scale, "rot": rot, "hips": hips, "contacts": contacts, "root_fwd": fwd, "cost": cost}

    def _finish(self, c, r, fps, opts: FillOptions, index: int):
        K = c.steps
        times = np.arange(1, K + 1) * DT
        if r is None:                                    # no 30 Hz frame inside: interpolate the keys
            rot = np.zeros((0, SKELETON.n_joints, 4))
            hips = np.zeros((0, 3))
            contacts = np.zeros((0, len(SKELETON.contact_joints)))
        else:
            rot, hips, contacts = r["rot"], r["hips"], r["contacts"]
            share = interpolation_share(K, opts.short_gap_interp, opts.short_gap_frames)
            rot, hips = toward_interpolation(rot, hips, times, (c.q0, c.p0, c.q1, c.p1), c.duration, share)
            if opts.landing:
                rot, hips = land(rot, hips, times, c.q0, c.p0, c.q1, c.p1, c.duration, opts.landing_window_s, FPS)
            if c.foot_ik:
                ground = _keys_floor(c)
                rot = apply_foot_ik(rot, hips, contacts, times, c.duration, r["root_fwd"], opts.ik_fade_s,
                                    opts.ik_threshold, opts.ik_release, opts.ik_max_offset, ground,
                                    keys=((c.q0, c.p0), (c.q1, c.p1)))
                if ground is not None:      # the floor wins over the landing's smoothness next to a key
                    rot = keep_above_floor(rot, hips, r["root_fwd"], ground)
        key_c = [motion.contact_labels(quat.fk(q, p, SKELETON.offsets, SKELETON.parents)[0][None],
                                       np.zeros((1, SKELETON.n_joints, 3)))[0] for q, p in ((c.q0, c.p0), (c.q1, c.p1))]
        src_t = np.concatenate([[0.0], times, [c.duration]])
        src_q = np.concatenate([c.q0[None], rot, c.q1[None]])
        src_p = np.concatenate([c.p0[None], hips, c.p1[None]])
        first, last = (contacts[:1], contacts[-1:]) if K else (key_c[0][None], key_c[1][None])
        src_c = np.concatenate([first, contacts, last])
        t_out = np.arange(1, c.n_out + 1) / fps
        q, p, cc = resample(src_t, src_q, src_p, src_c, t_out)
        q = quat.normalize(q)
        cc = np.clip(cc, 0.0, 1.0)
        if not (np.all(np.isfinite(q)) and np.all(np.isfinite(p)) and np.all(np.isfinite(cc))):
            raise InferenceError(f"gap {index}: the post-processing produced invalid values; nothing was changed. "
                                 "Try keys closer together or a shorter gap.")
        return GapResult(local_rot=q, hips_pos=p, contacts=cc, times_s=t_out)
