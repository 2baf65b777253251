"""Metrics of one method on all windows of one transition length, and of whole ground-truth takes.

Per method (keys of the evaluation JSON):
  L2P, L2Q, NPSS   LaFAN1 definitions over the transition frames 10..9+n, with the
                   windows canonicalised on frame 9 and L2P normalised by the training statistics.
  foot_skate       cm/frame (Starke et al. 2023, §5.1; toe joints, h < 1.5 cm and |v_y| < 1 m/s) over the frames
                   9..10+n (the generated frames and the steps into and out of the keys), with the
                   ground at the take's lowest ground-truth toe height, the same floor for every method.
  aju              angular joint updates, deg/s (Starke et al. 2023, Tables 1 and 3), over the same frames.
  end_pos_cm, end_rot_deg   target accuracy (Starke et al. 2023, Tables 2 and 4): mean joint position / rotation
                   error of the last generated frame (9+n, 1/30 s before the target key) against the ground truth.
"""
from __future__ import annotations

import numpy as np

from model_runtime import quat
from model_runtime.skeleton import FPS, SKELETON

from . import metrics
from .metrics import NormStats
from .data import CONTEXT, FUTURE, START_KEY, Take, Windows

METRICS = ("L2P", "L2Q", "NPSS", "foot_skate", "aju", "end_pos_cm", "end_rot_deg")
QUALITY = ("foot_skate", "aju")


def _fk(local_rot, hips_pos):
    return quat.fk(local_rot, hips_pos, SKELETON.offsets, SKELETON.parents)[0]


def motion_quality(w: Windows, local_rot: np.ndarray, hips_pos: np.ndarray) -> dict[str, float]:
    """foot_skate and aju of full windows (S, T, J, 4)/(S, T, 3) over frames 9 .. 10+n."""
    sl = slice(START_KEY, w.target + 1)
    lr, hp = local_rot[:, sl], hips_pos[:, sl]
    pos = _fk(lr, hp)
    yaw = metrics.root_yaw(lr)
    fs = [metrics.foot_skate(pos[s], FPS, ground=float(w.floor[s])) for s in range(len(w))]
    aju = [metrics.angular_joint_updates(lr[s], FPS, root_rot=yaw[s]) for s in range(len(w))]
    return {"foot_skate": float(np.mean(fs)), "aju": float(np.mean(aju))}


def score(w: Windows, pred_rot: np.ndarray, pred_hips: np.ndarray, stats: NormStats) -> dict[str, float]:
    """Every metric of one method: pred_rot (S, n, J, 4), pred_hips (S, n, 3) for the transition frames."""
    lr, hp = w.with_transition(pred_rot, pred_hips)
    lafan = metrics.lafan_metrics(lr, hp, w.local_rot, w.hips_pos, stats, CONTEXT, FUTURE)
    last = w.target - 1
    end = metrics.end_pose_error(lr[:, last], hp[:, last], w.local_rot[:, last], w.hips_pos[:, last])
    return {"L2P": lafan["l2p"], "L2Q": lafan["l2q"], "NPSS": lafan["npss"], **motion_quality(w, lr, hp),
            "end_pos_cm": end.position_cm, "end_rot_deg": end.rotation_deg}


def ground_truth_quality(w: Windows) -> dict[str, float]:
    """foot_skate and aju of the ground-truth transitions (the reference for the methods)."""
    return motion_quality(w, w.local_rot, w.hips_pos)


def takes_quality(takes: list[Take]) -> dict[str, float]:
    """foot_skate and aju over every frame of whole ground-truth takes (means over all frame steps)."""
    fs = aju = steps = 0.0
    for t in takes:
        if t.n_frames < 2:
            continue
        n = t.n_frames - 1
        fs += n * metrics.foot_skate(_fk(t.local_rot, t.hips_pos), FPS, ground=t.floor)
        aju += n * metrics.angular_joint_updates(t.local_rot, FPS)
        steps += n
    return {"foot_skate": fs / steps if steps else float("nan"), "aju": aju / steps if steps else float("nan")}
