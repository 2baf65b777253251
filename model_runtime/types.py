"""Requests and results of :meth:`model_runtime.inbetween.Inbetweener.fill`, and the loop options.

Internal frame: metres, right-handed, Y up; quaternions w-first; J = SKELETON.n_joints.
"""
from __future__ import annotations

import dataclasses
import numbers

import numpy as np


@dataclasses.dataclass(frozen=True)
class GapRequest:
    start_local_rot: np.ndarray      # (J, 4) canonical parent-local rotations at the start key, w-first
    start_hips_pos: np.ndarray       # (3,) world position of the Hips at the start key, metres, internal Y-up
    target_local_rot: np.ndarray     # (J, 4) at the target key
    target_hips_pos: np.ndarray      # (3,)
    duration_s: float                # time from the start key to the target key (seconds, any fps)
    history_local_rot: np.ndarray | None = None  # (H, J, 4) motion before the start key at 30 Hz, oldest first,
    history_hips_pos: np.ndarray | None = None   # (H, 3)   the last row is 1/30 s before the start key
    path: np.ndarray | None = None   # (P, 3) world points from the start to the target root, by arc length
    style: str = "AUTO"              # "AUTO" or one of Inbetweener.styles
    style_strength: float = 1.0      # 0..1: how much of the style is blended in (the one-hot scaled by it);
    #                                  0 = exactly Auto's motion; ignored for "AUTO"
    tau: float = 0.0                 # 0 = fully autoregressive, 1 = follow `path` (ignored when path is None)
    foot_ik: bool = True
    floor_height: float | None = None  # canonical height (Y, metres) of the floor the feet stand on; None: the
    #                                    floor the keys stand on (the lower foot at the keys, floor.keys_floor)
    initial_phases: np.ndarray | None = None  # (61, C, 3) phase manifold of frames -30..+30 around the start key
    #   (or (31, C, 3): frames -30..0, the later keys zero), C = features.PHASE_CHANNELS, per channel
    #   (phi in cycles, f in Hz, A >= 0), the PAE's per-frame layout; None = every phase zero (the default)


@dataclasses.dataclass(frozen=True)
class GapResult:
    local_rot: np.ndarray    # (N, J, 4) frames strictly inside the gap at the requested fps
    hips_pos: np.ndarray     # (N, 3)
    contacts: np.ndarray     # (N, 5) in [0, 1], order skeleton.CONTACT_JOINTS
    times_s: np.ndarray      # (N,) seconds after the start key: i / fps, i = 1 .. N, N = round(duration_s * fps) - 1


@dataclasses.dataclass(frozen=True)
class FillOptions:
    """Knobs of the runtime loop (docs/features.md §Runtime loop). The defaults are the reference behaviour
    except the Hips smoothing
    weight: the Hips lean more on their integrated velocity (0.25 instead of 0.5), which keeps standing motion
    as steady as the real one and lowers L2P and foot skate on the validation split (docs/evaluation.md)."""

    bidirectional: bool = True          # False: lambda = 0 everywhere (the no-bidirectional ablation)
    lambda_schedule: str = "quadratic"  # "quadratic" (x^2, the reference code) or "smoothstep" (2x^2 / 1-2(1-x)^2)
    position_smoothing: float = 0.25    # hips = lerp(prev + v/30, predicted, this); 1 = no smoothing (reference 0.5)
    contact_power: float = 3.0          # skewed smooth-step power of the predicted contacts
    phase_stability: float = 0.5        # phase update: slerp weight toward the predicted phase
    phase_init: bool = True             # start each gap's phases from the phase initializer (when the model has
    #                                     one) instead of zeros: lower L2P and L2Q at every length
    #                                     (docs/evaluation.md §Starting phases)
    time_scales: tuple = (1.0, 1.3)     # told durations (x the gap) rolled out together; the one whose root
    #                                     arrives on time is kept and retimed onto the gap (model_runtime.timing);
    #                                     (1.0,) = the network's own timing only
    timing_preference: float = 0.05     # cost per octave away from scale 1 when choosing among them
    timing_slide_weight: float = 1.0    # cost per key distance the network's standing feet slide in a
    #                                     candidate (model_runtime.timing.planted_slide); 0 = timing only
    timing_min_s: float = 1.5           # shorter gaps keep the network's own timing (measured: candidates cost
    #                                     joint accuracy on 1 s gaps, where it already arrives on time)
    style_gain: float = 1.0             # the style input is style_gain * GapRequest.style_strength * one-hot; the
    #                                     network was trained on 1 and follows it weakly (docs/evaluation.md
    #                                     §Style accuracy measures larger gains); Auto stays all zeros
    trajectory_correction: float = 1.0  # how much of the predicted future trajectory replaces the buffer
    path_pulls_root: bool = True        # tau also pulls the character root onto the path (tau = 1: on it) and
    #                                     the Hips' ground position toward its root-relative (ego) prediction;
    #                                     False = the reference (tau only edits the trajectory the model sees)
    short_gap_interp: float = 0.9       # share of the keys' interpolation mixed into gaps of at most
    short_gap_frames: tuple = (5, 10)   # short_gap_frames[0] generated 30 Hz frames, none from the second on
    #                                     (model_runtime/short_gaps.py); 0 = the network's motion only
    landing: bool = True                # remove the residual at both keys
    landing_window_s: float = 0.4       # ease-in length of the landing correction at each key
    ik_fade_s: float = 0.2              # foot IK fades out over this time before the target / after the start
    ik_release: float = 0.5             # a last lock moved onto the target key's foot gets there over at least
    #                                     1 / ik_release frames (other locks let go over the swing after them)
    ik_threshold: float = 0.5           # smoothed contact above which a foot is locked
    ik_max_offset: float = 0.2          # a lock further than this (m) from the predicted foot is released

    def __post_init__(self):
        for name in ("style_gain", "timing_slide_weight"):
            v = getattr(self, name)
            if not (isinstance(v, numbers.Real) and 0.0 <= v < float("inf")):
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
        if self.lambda_schedule not in ("quadratic", "smoothstep"):
            raise ValueError(f"lambda_schedule must be 'quadratic' or 'smoothstep', got {self.lambda_schedule!r}")
