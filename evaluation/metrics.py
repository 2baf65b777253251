"""Evaluation metrics: LaFAN1 benchmark (L2P, L2Q, NPSS), foot skate, angular joint updates, end-pose error.

Motions are canonical: ``local_rot (F, J, 4)`` parent-local w-first rotations of
:data:`~model_runtime.skeleton.SKELETON` and ``hips_pos (F, 3)`` world metres, Y up; positions
and global rotations come from :func:`model_runtime.quat.fk`. ``J = SKELETON.n_joints``.

Character facing (used by the canonicalisation and the Hips term of the angular
joint updates): ``v = normalize(h(UpperLeg_L - UpperLeg_R)) + normalize(h(UpperArm_L - UpperArm_R))``
with ``h`` the horizontal (XZ) part, then ``f = normalize(normalize(v) x Y)``. In this
right-handed Y-up frame ``f`` is the forward direction (checked on real walks: it points
along the walking direction); the character root frame is the yaw rotation taking local
+Z to ``f``.

Quaternion signs: like the LaFAN1 benchmark, signs are only made continuous over time
(:func:`canonicalize_window` unrolls the local rotations along the frame axis before FK);
global quaternions are never hemisphere-flipped. Comparisons are therefore only fair when
the prediction and the ground truth are unrolled over the same full window (context frames
included), which :func:`lafan_metrics` does.
"""
from __future__ import annotations

import dataclasses
import json
import os
from typing import Iterable, NamedTuple

import numpy as np

from model_runtime import quat
from model_runtime.skeleton import FACING_JOINTS, FPS, SKELETON, TOE_JOINTS

Y_AXIS = np.array([0.0, 1.0, 0.0])
PAPER_GT_FOOT_SKATE_CM = 0.32
"""Ground-truth foot skate (cm/frame) in PhaseBetweener's Table 3 (LaFAN1, their threshold)."""


def _fk(local_rot, hips_pos):
    return quat.fk(local_rot, hips_pos, SKELETON.offsets, SKELETON.parents)


def _unit(v):
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), quat.EPS)


def _angle_between(a, b):
    """Rotation angle (radians, [0, pi]) from a to b, (..., 4) each; exact near 0 (no arccos)."""
    d = quat.mul(quat.conj(a), b)
    return 2.0 * np.arctan2(np.linalg.norm(d[..., 1:], axis=-1), np.abs(d[..., 0]))


def _horizontal(v):
    return v * np.array([1.0, 0.0, 1.0])


def facing(world_pos: np.ndarray) -> np.ndarray:
    """Raw (unsmoothed) character forward, (..., J, 3) world positions -> (..., 3) unit horizontal."""
    (hl, hr), (sl, sr) = FACING_JOINTS["hips"], FACING_JOINTS["shoulders"]
    v = _unit(_horizontal(world_pos[..., hl, :] - world_pos[..., hr, :]))
    v = v + _unit(_horizontal(world_pos[..., sl, :] - world_pos[..., sr, :]))
    return _unit(np.cross(_unit(v), Y_AXIS))


def root_yaw(local_rot: np.ndarray) -> np.ndarray:
    """Yaw-only character root rotation (local +Z = :func:`facing`), (..., J, 4) -> (..., 4)."""
    pos, _ = _fk(local_rot, np.zeros(local_rot.shape[:-2] + (3,)))
    return quat.yaw_from_forward(facing(pos))


# ---------------------------------------------------------------- canonicalisation
@dataclasses.dataclass(frozen=True, eq=False)
class Canonical:
    """A canonicalised window; leading dims ``...`` are batch dims, then frames F.

    local_rot (..., F, J, 4) unrolled; hips_pos (..., F, 3); world_pos (..., F, J, 3);
    world_rot (..., F, J, 4); shift (..., 3) what was subtracted from the hips (XZ, y = 0);
    yaw (..., 4) the rotation about Y whose inverse was applied after the shift.
    """

    local_rot: np.ndarray
    hips_pos: np.ndarray
    world_pos: np.ndarray
    world_rot: np.ndarray
    shift: np.ndarray
    yaw: np.ndarray


def canonicalize_window(local_rot: np.ndarray, hips_pos: np.ndarray, pivot: int = 9,
                        like: Canonical | None = None) -> Canonical:
    """LaFAN1 window canonicalisation (the LaFAN1 benchmark rule; docs/evaluation.md §How it is measured).

    local_rot (..., F, J, 4), hips_pos (..., F, 3). Removes quaternion sign flips over time,
    subtracts the window-mean hips XZ, then rotates about Y (around the origin) so that the
    :func:`facing` at frame ``pivot`` points along +X. ``like``: reuse that window's shift and
    yaw instead (to bring a prediction into its ground truth's canonical frame).
    """
    local_rot = np.asarray(local_rot, dtype=np.float64)
    hips_pos = np.asarray(hips_pos, dtype=np.float64)
    if local_rot.shape[-1] != 4 or local_rot.shape[-2] != SKELETON.n_joints or local_rot.ndim < 3:
        raise ValueError(f"local_rot must be (..., F, {SKELETON.n_joints}, 4), got {local_rot.shape}")
    if hips_pos.shape != local_rot.shape[:-2] + (3,):
        raise ValueError(f"hips_pos must be {local_rot.shape[:-2] + (3,)}, got {hips_pos.shape}")
    lr = quat.unroll(local_rot, axis=-3)
    if like is None:
        shift = np.mean(hips_pos, axis=-2) * np.array([1.0, 0.0, 1.0])
        pos, _ = _fk(lr[..., pivot, :, :], hips_pos[..., pivot, :] - shift)
        f = facing(pos)
        # rotation about Y by a maps +X to (cos a, 0, -sin a)
        yaw = quat.from_axis_angle(Y_AXIS, np.arctan2(-f[..., 2], f[..., 0]))
    else:
        shift, yaw = like.shift, like.yaw
    inv = quat.conj(yaw)[..., None, :]
    hips = quat.rotate(inv, hips_pos - shift[..., None, :])
    lr = lr.copy()
    lr[..., 0, :] = quat.mul(inv, lr[..., 0, :])
    wp, wr = _fk(lr, hips)
    return Canonical(lr, hips, wp, wr, shift, yaw)


# ---------------------------------------------------------------- normalisation statistics
@dataclasses.dataclass(frozen=True, eq=False)
class NormStats:
    """Per-coordinate mean and std (3J,) of canonical global positions (metres), joint-major."""

    mean: np.ndarray
    std: np.ndarray
    window: int = 50
    stride: int = 20
    pivot: int = 9
    n_windows: int = 0

    def save(self, path: str | os.PathLike) -> None:
        data = {"format": "phasebetween-norm-stats", "version": 1,
                "skeleton": SKELETON.fingerprint(), "window": self.window, "stride": self.stride,
                "pivot": self.pivot, "n_windows": self.n_windows,
                "mean": [float(v) for v in self.mean], "std": [float(v) for v in self.std]}
        with open(path, "w", encoding="utf-8") as fh:
            json.dump(data, fh, indent=1)

    @classmethod
    def load(cls, path: str | os.PathLike) -> "NormStats":
        with open(path, encoding="utf-8") as fh:
            data = json.load(fh)
        if data.get("format") != "phasebetween-norm-stats":
            raise ValueError(f"{path}: not a normalisation-statistics file; recompute it with compute_norm_stats")
        if data.get("skeleton") != SKELETON.fingerprint():
            raise ValueError(f"{path}: computed for another skeleton; recompute it with compute_norm_stats")
        return cls(np.asarray(data["mean"]), np.asarray(data["std"]), data["window"],
                   data["stride"], data["pivot"], data["n_windows"])


def window_starts(n_frames: int, window: int = 50, stride: int = 20) -> list[int]:
    """First frames of the sliding windows of a take (LaFAN1 rule: start + window < n_frames)."""
    return list(range(0, max(n_frames - window, 0), stride))


def compute_norm_stats(motions: Iterable[tuple[np.ndarray, np.ndarray]], window: int = 50,
                       stride: int = 20, pivot: int = 9) -> NormStats:
    """NormStats over every canonicalised window of every take.

    motions: iterable of (local_rot (F, J, 4), hips_pos (F, 3)) training takes. The std is the
    population std over all windows and frames (numpy ``std``), merged take by take.
    """
    count, mean, m2, n_windows = 0, 0.0, 0.0, 0
    for local_rot, hips_pos in motions:
        starts = window_starts(len(local_rot), window, stride)
        if not starts:
            continue
        idx = np.asarray(starts)[:, None] + np.arange(window)
        can = canonicalize_window(np.asarray(local_rot)[idx], np.asarray(hips_pos)[idx], pivot)
        x = can.world_pos.reshape(-1, 3 * SKELETON.n_joints)
        n, mu, var = len(x), x.mean(axis=0), x.var(axis=0)
        delta = mu - mean
        tot = count + n
        mean = mean + delta * n / tot
        m2 = m2 + var * n + delta ** 2 * count * n / tot
        count, n_windows = tot, n_windows + len(starts)
    if count == 0:
        raise ValueError(f"no take is longer than the window ({window} frames); give longer takes")
    return NormStats(mean, np.sqrt(m2 / count), window, stride, pivot, n_windows)


# ---------------------------------------------------------------- LaFAN1 metrics
def l2p(pred_pos: np.ndarray, gt_pos: np.ndarray, stats: NormStats) -> float:
    """Mean over frames of ||(pred - mu)/sigma - (gt - mu)/sigma|| over the 3J coordinates.

    pred_pos, gt_pos (..., J, 3) canonical global positions (metres); sigma is floored at 1e-8.
    """
    d = (np.asarray(pred_pos) - np.asarray(gt_pos)).reshape(np.shape(gt_pos)[:-2] + (-1,))
    return float(np.mean(np.linalg.norm(d / np.maximum(stats.std, 1e-8), axis=-1)))


def l2q(pred_rot: np.ndarray, gt_rot: np.ndarray) -> float:
    """Mean over frames of the L2 norm of the concatenated global quaternions, (..., J, 4) each.

    No hemisphere fix (LaFAN1): q and -q differ by 2.
    """
    d = (np.asarray(pred_rot) - np.asarray(gt_rot)).reshape(np.shape(gt_rot)[:-2] + (-1,))
    return float(np.mean(np.linalg.norm(d, axis=-1)))


def npss_features(pred: np.ndarray, gt: np.ndarray) -> float:
    """NPSS on (S, N, D) feature sequences (time axis 1), LaFAN1 ``fast_npss``.

    Power = (real part of the FFT over time)^2, normalised per feature and summed cumulatively
    over frequency; EMD = L1 distance of the two cumulative spectra; the result is the
    average EMD over (sequence, feature) weighted by the ground truth's total power.
    Features with zero total power get a zero spectrum (they carry zero weight when in gt).
    """
    def cdf(x):
        power = np.real(np.fft.fft(x, axis=1)) ** 2
        total = power.sum(axis=1)
        norm = np.divide(power, total[:, None, :], out=np.zeros_like(power), where=total[:, None, :] > 0)
        return np.cumsum(norm, axis=1), total

    pred, gt = np.asarray(pred, dtype=np.float64), np.asarray(gt, dtype=np.float64)
    if pred.shape != gt.shape or gt.ndim != 3:
        raise ValueError(f"npss needs two (S, N, D) arrays of one shape, got {pred.shape} and {gt.shape}")
    cdf_p, _ = cdf(pred)
    cdf_g, weight = cdf(gt)
    emd = np.sum(np.abs(cdf_p - cdf_g), axis=1)
    if not np.any(weight > 0):
        return 0.0 if np.allclose(pred, gt) else float("nan")
    return float(np.average(emd, weights=weight))


def npss(pred_rot: np.ndarray, gt_rot: np.ndarray) -> float:
    """NPSS of global quaternions (S, N, J, 4) or one sequence (N, J, 4)."""
    pred_rot, gt_rot = np.asarray(pred_rot), np.asarray(gt_rot)
    if gt_rot.ndim == 3:
        pred_rot, gt_rot = pred_rot[None], gt_rot[None]
    return npss_features(pred_rot.reshape(pred_rot.shape[:2] + (-1,)), gt_rot.reshape(gt_rot.shape[:2] + (-1,)))


def lafan_metrics(pred_local_rot, pred_hips, gt_local_rot, gt_hips, stats: NormStats,
                  n_past: int = 10, n_future: int = 10) -> dict[str, float]:
    """L2P, L2Q, NPSS over the transition frames of full windows (S, T, J, 4) / (S, T, 3).

    Both windows hold the context (first ``n_past``) and target frames; the prediction is
    brought into the ground truth's canonical frame (pivot ``n_past - 1``) and unrolled over
    the whole window, so its signs continue from the context like LaFAN1's interpolation.
    """
    gt = canonicalize_window(gt_local_rot, gt_hips, pivot=n_past - 1)
    pr = canonicalize_window(pred_local_rot, pred_hips, like=gt)
    t = slice(n_past, gt.world_pos.shape[-3] - n_future)
    return {"l2p": l2p(pr.world_pos[..., t, :, :], gt.world_pos[..., t, :, :], stats),
            "l2q": l2q(pr.world_rot[..., t, :, :], gt.world_rot[..., t, :, :]),
            "npss": npss(pr.world_rot[..., t, :, :], gt.world_rot[..., t, :, :])}


# ---------------------------------------------------------------- foot skate
def _ground_height(toe_y: np.ndarray, ground) -> float:
    if isinstance(ground, str):
        if ground == "min":
            return float(np.min(toe_y))
        if ground == "zero":
            return 0.0
        raise ValueError(f"ground must be 'min', 'zero' or a height in metres, got {ground!r}")
    return float(ground)


def _toe_steps(world_pos, fps, height, vy_max, ground, joints):
    """Per toe step (F-1, T): horizontal displacement (m) and the contact indicator."""
    p = np.asarray(world_pos, dtype=np.float64)[:, list(joints), :]
    if p.ndim != 3 or len(p) < 2:
        raise ValueError(f"foot skate needs world_pos (F >= 2, J, 3), got {np.shape(world_pos)}")
    g = _ground_height(p[..., 1], ground)
    d = p[1:] - p[:-1]
    on = (p[1:, :, 1] - g < height) & (np.abs(d[..., 1]) * fps < vy_max)
    return np.linalg.norm(d[..., [0, 2]], axis=-1), on


def foot_skate(world_pos: np.ndarray, fps: float = FPS, height: float = 0.015, vy_max: float = 1.0,
               ground: str | float = "min", joints=TOE_JOINTS) -> float:
    """Foot skate in cm/frame (Starke et al. 2023, §5.1), world_pos (F, J, 3) metres.

    Mean over the F - 1 frame steps and both toe joints of ||dp_xz|| * 1[h < height and
    |v_y| < vy_max], dp = p_t - p_{t-1}, v_y = (y_t - y_{t-1}) * fps, h = y_t - ground.
    ground: "min" (default) = the lowest toe height of this sequence (both toes, all frames;
    the toe joints of the training skeleton sit ~4 cm above the floor at contact, so "zero"
    would never count a contact), "zero" = y = 0, or an explicit height in metres (pass the
    ground truth's minimum to judge a prediction against the same floor).
    """
    slide, on = _toe_steps(world_pos, fps, height, vy_max, ground, joints)
    return float(100.0 * np.mean(slide * on))


def foot_skate_calibration(sequences: Iterable[np.ndarray], heights=(0.005, 0.01, 0.015, 0.02, 0.03, 0.04),
                           vy_max: float = 1.0, ground: str | float = "min", fps: float = FPS) -> list[dict]:
    """Ground-truth foot skate per height threshold, to tune thresholds on real data.

    sequences: world_pos arrays (F, J, 3) of real (ground-truth) takes. Returns one dict per
    threshold: height (m), skate_cm (mean cm/frame over all toe steps of all takes; compare
    with PAPER_GT_FOOT_SKATE_CM), contact_fraction (share of toe steps counted as in contact).
    """
    sequences = list(sequences)
    rows = []
    for h in heights:
        steps = [_toe_steps(s, fps, h, vy_max, ground, TOE_JOINTS) for s in sequences]
        slide = np.concatenate([(sl * on).ravel() for sl, on in steps])
        on = np.concatenate([on.ravel() for _, on in steps])
        rows.append({"height": float(h), "skate_cm": float(100.0 * slide.mean()),
                     "contact_fraction": float(on.mean())})
    return rows


# ---------------------------------------------------------------- angular joint updates
def angular_joint_updates(local_rot: np.ndarray, fps: float = FPS, root_rot: np.ndarray | None = None) -> float:
    """Mean angular joint update in deg/s (docs/evaluation.md §How it is measured), local_rot (F, J, 4).

    AJU(t) = fps * mean_j angle(q_j(t-1), q_j(t)) for t = 1..F-1 (the first frame is skipped),
    with parent-local rotations, except the Hips, taken relative to the character root frame
    ``root_rot (F, 4)`` (yaw-only; default: :func:`root_yaw` of the raw facing).
    """
    local_rot = np.asarray(local_rot, dtype=np.float64)
    if len(local_rot) < 2:
        raise ValueError("angular_joint_updates needs at least two frames")
    if root_rot is None:
        root_rot = root_yaw(local_rot)
    q = local_rot.copy()
    q[:, 0] = quat.mul(quat.conj(root_rot), local_rot[:, 0])
    return float(fps * np.degrees(np.mean(_angle_between(q[:-1], q[1:]))))


# ---------------------------------------------------------------- target accuracy
class EndPoseError(NamedTuple):
    position_cm: float  # mean over joints of the world position distance
    rotation_deg: float  # mean over joints of the world rotation angle


def end_pose_error(pred_local_rot, pred_hips, gt_local_rot, gt_hips) -> EndPoseError:
    """Target accuracy (Starke et al. 2023, Tables 2 and 4): (..., J, 4) and (..., 3) poses, mean over joints
    and leading dims."""
    pp, pr = _fk(np.asarray(pred_local_rot, dtype=np.float64), np.asarray(pred_hips, dtype=np.float64))
    gp, gr = _fk(np.asarray(gt_local_rot, dtype=np.float64), np.asarray(gt_hips, dtype=np.float64))
    pos = 100.0 * np.mean(np.linalg.norm(pp - gp, axis=-1))
    rot = np.degrees(np.mean(_angle_between(quat.normalize(pr), quat.normalize(gr))))
    return EndPoseError(float(pos), float(rot))
