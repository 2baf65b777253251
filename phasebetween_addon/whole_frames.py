"""Generated frames on whole scene frames: each gap's result resampled onto the whole frames strictly inside it.

The runtime returns frames at i / fps after the start key, which are whole scene frames
only when the start key is; keys on sub-frames (40.5, 99.75) would get generated keys on
sub-frames too. Rotations are slerped and the Hips lerped between the returned frames and
the two key poses.
"""
from __future__ import annotations

import math

import numpy as np

from .gap_rules import FRAME_EPS
from .runtime_bridge import quat, resample, runtime_types


def inside(start: float, end: float) -> np.ndarray:
    """Whole frames (N,) strictly inside start..end (a key within FRAME_EPS of a whole frame sits on it)."""
    return np.arange(math.floor(start + FRAME_EPS) + 1, math.ceil(end - FRAME_EPS), dtype=np.float64)


def on_whole_frames(results, requests, gap_list, fps: float) -> list:
    """The runtime's GapResults, resampled where their frames are not the gap's whole frames.

    results / requests: per gap, GapResult (N frames at times_s) and the GapRequest it answers;
    gap_list: [(start, end)] scene frames. Returns GapResults with times_s = (whole frame - start) / fps.
    """
    out = []
    for res, req, (a, b) in zip(results, requests, gap_list, strict=False):
        frames = inside(a, b)
        t_out = (frames - a) / fps
        given = a + np.asarray(res.times_s, np.float64) * fps
        if len(given) == len(frames) and np.allclose(given, frames, rtol=0.0, atol=FRAME_EPS):
            out.append(res)
            continue
        src_t = np.concatenate([[0.0], res.times_s, [req.duration_s]])
        src_q = quat.normalize(np.concatenate([np.asarray(req.start_local_rot, np.float64)[None], res.local_rot,
                                               np.asarray(req.target_local_rot, np.float64)[None]]))
        src_p = np.concatenate([np.asarray(req.start_hips_pos, np.float64)[None], res.hips_pos,
                                np.asarray(req.target_hips_pos, np.float64)[None]])
        src_c = np.concatenate([res.contacts[:1], res.contacts, res.contacts[-1:]]) if len(res.contacts) else \
            np.zeros((len(src_t), res.contacts.shape[-1]))
        q, p, c = resample.resample(src_t, src_q, src_p, src_c, t_out)
        out.append(runtime_types.GapResult(local_rot=quat.normalize(q), hips_pos=p, contacts=c, times_s=t_out))
    return out
