"""The one bpy-side orchestration: read once -> runtime once -> write once.

``inbetween(obj, scene, settings)`` fills the gaps of an armature's action and
returns a summary; it raises ``PhaseBetweenError`` (runtime errors, or
InputError for refusals) *before* anything is changed. Only operators.py and
bake_cli.py turn those into reports / exit codes.
"""
from __future__ import annotations

import dataclasses
from typing import Callable

import numpy as np

from . import (armature_io, control_rig, control_rig_fill, fcurve_io, gaps, muted_curves, path_sampling, rig_geometry,
               rig_io, rotation_channels, safety_checks, sparse_keys, whole_frames)
from .runtime_bridge import DEFAULT_THREADS, GapRequest, InputError, load_inbetweener, skeleton

HISTORY_S = 1.0
"""Motion before the start key handed to the model where the action has it (seconds)."""
PATH_SAMPLES = 64


@dataclasses.dataclass(frozen=True)
class InbetweenSettings:
    """Everything the fill needs besides the scene: plain values, no bpy objects."""

    style: str = "AUTO"
    style_strength: float = 1.0          # 0..1, GapRequest.style_strength
    tau: float = 0.5
    path_object: str | None = None
    foot_ik: bool = True
    floor_height: float | None = None    # world height (Z) of the floor the feet stand on; None: the keys' floor
    model_path: str | None = None        # None = the shipped model
    threads: int = DEFAULT_THREADS
    frame_range: tuple[float, float] | None = None  # (lo, hi): every gap between keys in it; None: the selection
    key_mode: str = "EVERY_FRAME"        # or "SPARSE": few Bezier keys within the tolerances below
    rotation_tolerance_deg: float = sparse_keys.ROTATION_TOLERANCE_DEG
    location_tolerance_m: float = sparse_keys.LOCATION_TOLERANCE_M


@dataclasses.dataclass(frozen=True)
class InbetweenSummary:
    gaps: tuple[tuple[float, float], ...]
    n_frames: int       # generated frames, all gaps
    n_curves: int       # F-curves written
    warnings: tuple[str, ...]
    n_sparse_keys: int | None = None   # SPARSE: keys written inside the gaps, all curves (dense: n_frames * n_curves)

    def message(self) -> str:
        spans = ", ".join(f"{a:g}-{b:g}" for a, b in self.gaps)
        text = f"In-betweened {len(self.gaps)} gap(s) ({spans}): {self.n_frames} frames on {self.n_curves} F-curves"
        if self.n_sparse_keys is not None:
            dense = max(self.n_frames * self.n_curves, 1)
            text += f", {self.n_sparse_keys} sparse keys ({100.0 * self.n_sparse_keys / dense:.0f} % of one per frame)"
        return text


def scene_fps(scene) -> float:
    return scene.render.fps / scene.render.fps_base


def not_an_armature_message(obj) -> str | None:
    """Why ``obj`` cannot be in-betweened as an armature, or None when it is one."""
    if obj is not None and obj.type == "ARMATURE":
        return None
    return ("Select an armature: the active object is "
            + ("nothing." if obj is None else f"'{obj.name}' ({obj.type.lower()})."))


def unavailable_message(obj) -> str | None:
    """The cheap checks of an operator's poll: an armature with keys to fill, else why not."""
    not_armature = not_an_armature_message(obj)
    if not_armature is not None:
        return not_armature
    return safety_checks.missing_action_message(obj) if gaps.channelbag_of(obj) is None else None


def _check_armature(obj):
    if (message := not_an_armature_message(obj)) is not None:
        raise InputError(message)
    safety_checks.refuse_uneditable(obj)
    channelbag = gaps.channelbag_of(obj)
    if channelbag is None:
        raise InputError(safety_checks.missing_action_message(obj))
    safety_checks.refuse_non_uniform_scale(obj)
    return channelbag


def _written_channels(rig, retargeter) -> list[tuple[int, str, int]]:
    """(bone, property, size) of every channel the fill writes: mapped rotations + the Hips location."""
    out = [(b, *armature_io.rotation_property(rig.rotation_modes[b])) for b in retargeter.mapped_bones]
    hips = armature_io.hips_bone(retargeter)
    if not rig.connected[hips]:
        out.append((hips, "location", 3))
    return out


def _existing_curves(fcurves, rig, channels):
    """(bone name, FCurve) for every written channel that already has a curve."""
    for b, prop, size in channels:
        for i in range(size):
            fc = fcurves.get((armature_io.bone_data_path(rig.names[b], prop), i))
            if fc is not None:
                yield rig.names[b], fc


def _check_locked(fcurves, rig, channels):
    locked = sorted({name for name, fc in _existing_curves(fcurves, rig, channels) if fc.lock})
    if locked:
        raise InputError("Locked F-curves on " + ", ".join(locked)
                         + ": unlock them (Graph Editor, channel lock) first.")


def _warnings(fcurves, rig, channels, retargeter) -> tuple[str, ...]:
    out = []
    hips = armature_io.hips_bone(retargeter)
    if rig.connected[hips]:
        out.append(f"Bone '{rig.names[hips]}' is connected to its parent: its location was not keyed.")
    modified = sorted({name for name, fc in _existing_curves(fcurves, rig, channels) if len(fc.modifiers)})
    if modified:
        out.append("F-curve modifiers also act on the new keys of: " + ", ".join(modified))
    unusual = sorted(set(rig.unusual_flags) & {rig.names[b] for b in retargeter.mapped_bones})
    if unusual:
        out.append("Bones with non-default inherit/local-location flags may not match exactly: " + ", ".join(unusual))
    return tuple(out)


def _history_frames(start, fps, first_key, gap_list):
    """Scene frames (H,) at 30 Hz before a start key, or None where the action does not cover them."""
    n = int(round(HISTORY_S * skeleton.FPS))
    frames = start - np.arange(n, 0, -1) * fps / skeleton.FPS
    if frames[0] < first_key - gaps.FRAME_EPS:
        return None
    if any(a < start - gaps.FRAME_EPS and b > frames[0] + gaps.FRAME_EPS for a, b in gap_list):
        return None  # that motion is being replaced in this same fill
    return frames


def _requests(fcurves, rig, retargeter, gap_list, fps, settings, path_world, first_key, floor=None):
    """The runtime's requests and every bone's channels at the gaps' ends, from one evaluation of the curves
    (at the keys and the history before each start key); floor: ``GapRequest.floor_height`` (None: the keys')."""
    key_frames = np.array([f for gap in gap_list for f in gap])
    histories = [_history_frames(a, fps, first_key, gap_list) for a, _b in gap_list]
    frames = np.concatenate([key_frames] + [h for h in histories if h is not None])
    channels = armature_io.evaluate_channels(fcurves, rig, frames)
    pose = armature_io.armature_pose(rig, channels)
    local_rot, hips_pos = retargeter.to_canonical(pose[:len(key_frames)])
    paths = [None] * len(gap_list)
    if path_world is not None:
        paths = path_sampling.canonical_gap_paths(path_world, retargeter, hips_pos, PATH_SAMPLES)
    requests, at = [], len(key_frames)
    for g, ((a, b), history) in enumerate(zip(gap_list, histories, strict=False)):
        hist_rot = hist_pos = None
        if history is not None:
            hist_rot, hist_pos = retargeter.to_canonical(pose[at:at + len(history)])   # each history unrolled alone
            at += len(history)
        requests.append(GapRequest(
            start_local_rot=local_rot[2 * g], start_hips_pos=hips_pos[2 * g],
            target_local_rot=local_rot[2 * g + 1], target_hips_pos=hips_pos[2 * g + 1],
            duration_s=(b - a) / fps, history_local_rot=hist_rot, history_hips_pos=hist_pos,
            path=paths[g], style=settings.style, style_strength=settings.style_strength, tau=settings.tau,
            foot_ik=settings.foot_ik, floor_height=floor,
        ))
    return requests, armature_io.Channels(key_frames, channels.location[:len(key_frames)],
                                          [r[:len(key_frames)] for r in channels.rotation],
                                          channels.scale[:len(key_frames)])


def _check_model_limits(model, gap_list, fps, style):
    longest = max(b - a for a, b in gap_list)
    if longest / fps > model.max_gap_s + 1e-9:
        a, b = max(gap_list, key=lambda g: g[1] - g[0])
        raise InputError(
            f"The gap {a:g}-{b:g} lasts {longest / fps:.2f} s; the model supports at most {model.max_gap_s:.2f} s "
            f"({model.max_gap_s * fps:.0f} frames at {fps:g} fps): add a key in between."
        )
    if style != "AUTO" and style not in model.styles:
        raise InputError(f"The model does not know style '{style}': pick Auto or one of {', '.join(model.styles)}.")


def _solve_channels(fcurves, rig, retargeter, results, gap_list, fps):
    """Generated canonical frames of all gaps -> per gap: frames (N,), basis rotations (N, B, 3, 3),
    locations (N, B, 3)."""
    frames = [a + np.asarray(res.times_s, np.float64) * fps for (a, _b), res in zip(gap_list, results, strict=False)]
    rot, loc = armature_io.channels_from_canonical(
        fcurves, rig, retargeter, np.concatenate(frames),
        np.concatenate([res.local_rot for res in results]), np.concatenate([res.hips_pos for res in results]))
    cuts = np.cumsum([0] + [len(f) for f in frames])
    return [(f, rot[i:j], loc[i:j]) for f, i, j in zip(frames, cuts[:-1], cuts[1:], strict=False)]


def _channel_updates(rig, channels, gap_list, solved, at_ends):
    """Per written channel: (bone, prop, index, [(a, b, frames, values, value_at_a, value_at_b), ...]).

    at_ends: every bone's channels at the gaps' ends (start and end of each gap in turn).
    """
    updates = []
    for bone, prop, size in channels:
        ends = at_ends.location[:, bone] if prop == "location" else at_ends.rotation[bone]
        per_gap = []
        for g, ((a, b), (frames, rot, loc)) in enumerate(zip(gap_list, solved, strict=False)):
            before, after = ends[2 * g], ends[2 * g + 1]
            if prop == "location":
                values = loc[:, bone]
            else:
                values = rotation_channels.rotation_values(rot[:, bone], rig.rotation_modes[bone], before, after)
            if not np.all(np.isfinite(values)):
                raise InputError("The generated motion contains invalid numbers; nothing was changed.")
            per_gap.append((a, b, frames, values, before, after))
        for i in range(size):
            updates.append((bone, prop, i, [(a, b, f, v[:, i], ea[i], eb[i]) for a, b, f, v, ea, eb in per_gap]))
    return updates


def _write(channelbag, fcurves, rig, updates, muted=frozenset()) -> int:
    updates = [u for u in updates if (armature_io.bone_data_path(rig.names[u[0]], u[1]), u[2]) not in muted]
    for bone, prop, index, per_gap in updates:
        name = rig.names[bone]
        path = armature_io.bone_data_path(name, prop)
        fc = fcurves.get((path, index)) or fcurve_io.ensure_fcurve(channelbag, path, index, name)
        fcurve_io.write_keys(fc, fcurve_io.merge_gaps(fcurve_io.read_keys(fc), per_gap))
    return len(updates)


def inbetween(obj, scene, settings: InbetweenSettings, progress: Callable[[int, int], None] | None = None,
              depsgraph=None) -> InbetweenSummary:
    """Fill the gaps of ``obj``'s action (see gaps.find_gaps) with the model's motion."""
    channelbag = _check_armature(obj)
    if control_rig.uses_control_path(obj, rig_io.load_rig_map(obj) or rig_io.detect_rig_map(obj)):
        return control_rig_fill.inbetween(obj, scene, settings, channelbag, progress, depsgraph)
    rig = armature_io.describe_rig(obj)
    retargeter = rig_io.make_retargeter(obj, rig.rest_data)
    mapped = [rig.names[b] for b in retargeter.mapped_bones]
    fcurves, muted = muted_curves.split(armature_io.fcurve_table(channelbag))   # the one pass over the curves
    keys = gaps.read_keys(gaps.curves_of_bones(fcurves.values(), mapped))   # unmapped bones never split a gap
    gap_list = gaps.find_gaps(keys, scene.frame_current + scene.frame_subframe, settings.frame_range)
    rotation_channels.refuse_axis_angle(mapped, [rig.rotation_modes[b] for b in retargeter.mapped_bones])
    channels = _written_channels(rig, retargeter)
    _check_locked(fcurves, rig, channels)
    path_world = path_sampling.path_world(settings, depsgraph)   # at tau 0 the path is ignored (not even sampled)
    fps = scene_fps(scene)
    model = load_inbetweener(settings.model_path, settings.threads)
    _check_model_limits(model, gap_list, fps, settings.style)
    first_key = float(keys.frames_of()[0])
    floor = rig_geometry.canonical_floor(obj, retargeter, settings.floor_height)
    requests, at_ends = _requests(fcurves, rig, retargeter, gap_list, fps, settings, path_world, first_key, floor)
    results = whole_frames.on_whole_frames(model.fill(requests, fps, progress=progress), requests, gap_list, fps)
    solved = _solve_channels(fcurves, rig, retargeter, results, gap_list, fps)
    updates = _channel_updates(rig, channels, gap_list, solved, at_ends)
    warnings = _warnings(fcurves, rig, channels, retargeter) + safety_checks.override_warnings(obj, mapped)
    warnings += safety_checks.nla_time_warnings(obj) + muted_curves.warnings(muted, rig, channels)
    warnings += rig_geometry.floor_warnings(requests, gap_list, retargeter)
    n_sparse = None
    if settings.key_mode == "SPARSE":
        n_curves, n_sparse = sparse_keys.write(channelbag, fcurves, rig, updates, muted, sparse_keys.Tolerance(
            settings.rotation_tolerance_deg, settings.location_tolerance_m, 1.0 / _world_scale(obj)))
    else:
        n_curves = _write(channelbag, fcurves, rig, updates, muted)
    n_frames = sum(len(f) for f, _r, _l in solved)
    return InbetweenSummary(tuple(gap_list), n_frames, n_curves, warnings, n_sparse)


def _world_scale(obj) -> float:
    return float(np.cbrt(abs(np.linalg.det(np.array(obj.matrix_world)[:3, :3])))) or 1.0
