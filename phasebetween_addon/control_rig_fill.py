"""In-between a generated Rigify rig through its controls.

    inbetween(obj, scene, settings, channelbag, progress=None) -> pipeline.InbetweenSummary

The gaps are bounded by the keys on the body controls (``control_rig.all_controls``).  The key poses
are read from the deform bones as Blender evaluates them (``frame_set``: constraints, drivers, IK);
the model's frames become armature-space targets for the deform bones (their rest offsets along the
canonical skeleton's chains), ``control_solver`` poses the controls that each limb's IK/FK switch
uses so the deform bones land there, and the controls' channels get one key per frame strictly inside
the gaps (``fcurve_io``).  Other controls, keys outside the gaps and the deform bones are untouched;
the controls' current channel values are put back.  Raises InputError before anything is changed.
"""
from __future__ import annotations

import numpy as np

from . import (armature_io, control_rig, control_solver, fcurve_io, gaps, muted_curves, path_sampling, rig_geometry,
               rig_io, rotation_channels, whole_frames)
from .runtime_bridge import GapRequest, InputError, load_inbetweener, retarget, rigs, skeleton

FOLLOW_POSITION = 0.01   # Blender units
FOLLOW_ANGLE_DEG = 1.0
"""Deform bones further than this from the generated pose after baking are reported in a warning."""
CHANNELS = ("location", "rotation_quaternion", "rotation_euler", "rotation_axis_angle", "scale")


def joint_rest(obj, rig_map) -> "retarget.RigRest":
    """The mapped deform bones as a skeleton of their own: skeleton order, each parented to the bone of its
    nearest mapped canonical ancestor (Rigify parents them to ORG- and tweak bones instead)."""
    names, parents, bone_of = [], [], {}
    for j, joint in enumerate(skeleton.SKELETON.names):
        bone = rig_map.bones[joint]
        if not bone:
            continue
        p = skeleton.SKELETON.parents[j]
        while p >= 0 and skeleton.SKELETON.names[p] not in bone_of:
            p = skeleton.SKELETON.parents[p]
        parents.append(bone_of[skeleton.SKELETON.names[p]] if p >= 0 else -1)
        bone_of[joint] = len(names)
        names.append(bone)
    rest = np.array([np.array(obj.data.bones[n].matrix_local, dtype=np.float64) for n in names])
    return retarget.RigRest(tuple(names), tuple(parents), rest, np.array(obj.matrix_world, dtype=np.float64))


def carried_targets(obj, controls, names, targets):
    """names (D,) and targets (F, D, 4, 4) extended by the owners of ``controls`` that play no joint: each is
    carried by its joint bone's target with the rest offset between the two bones."""
    index = {n: i for i, n in enumerate(names)}
    extra = list(dict.fromkeys((c.owner, c.carried_by) for c in controls if c.carried_by and c.owner not in index))
    if not extra:
        return tuple(names), targets
    def rest(n):
        return np.array(obj.data.bones[n].matrix_local, dtype=np.float64)

    more = [targets[:, index[by]] @ (np.linalg.inv(rest(by)) @ rest(owner)) for owner, by in extra]
    return tuple(names) + tuple(owner for owner, _ in extra), np.concatenate([targets, np.stack(more, 1)], 1)


def _key_count_check(obj, keys) -> None:
    n = len(keys.frames_of(user_only=True))
    if n < 2:
        raise InputError(
            f"Rigify rig '{obj.name}' has {n} keyframe(s) on its body controls (torso, chest, neck, head, foot_ik, "
            "hand_ik, the FK chains): key at least two poses of the controls first.")


def _check_channels(obj, fcurves, controls) -> None:
    rotation_channels.refuse_axis_angle([c.name for c in controls],
                                        [obj.pose.bones[c.name].rotation_mode for c in controls])
    locked = sorted({name for name, prop, size in _written(obj, controls) for i in range(size)
                     if (fc := fcurves.get((armature_io.bone_data_path(name, prop), i))) is not None and fc.lock})
    if locked:
        raise InputError("Locked F-curves on " + ", ".join(locked)
                         + ": unlock them (Graph Editor, channel lock) first.")


def _writes_location(pb, control) -> bool:
    moves = control.mode in ("full", "location") or (control.mode == "swivel" and control.pole)
    return moves and not pb.bone.use_connect and not any(pb.lock_location)


def _written(obj, controls):
    """(control, property, size) of every channel written."""
    out = []
    for c in controls:
        pb = obj.pose.bones[c.name]
        if not (c.mode == "location" or (c.mode == "swivel" and c.pole)):
            out.append((c.name, *armature_io.rotation_property(pb.rotation_mode)))
        if _writes_location(pb, c):
            out.append((c.name, "location", 3))
    return out


def _value(fcurves, saved, name, prop, size, frame) -> np.ndarray:
    """A control channel's value at a frame: its F-curves, else the value the property held before the fill
    (``saved``, :func:`_snapshot`: the solver poses the controls, so their live values are its last frame's)."""
    out = np.array(saved[(name, prop)], dtype=np.float64)[:size]
    for i in range(size):
        fc = fcurves.get((armature_io.bone_data_path(name, prop), i))
        if fc is not None:
            out[i] = fc.evaluate(frame)
    return out


def _snapshot(obj, names) -> dict:
    return {(n, p): tuple(getattr(obj.pose.bones[n], p)) for n in names for p in CHANNELS}


def _restore(obj, saved) -> None:
    for (n, p), v in saved.items():
        setattr(obj.pose.bones[n], p, v)


def _history_frames(start, fps, first_key, gap_list):
    from . import pipeline

    return pipeline._history_frames(start, fps, first_key, gap_list)


def _requests(obj, retargeter, names, gap_list, fps, settings, path_world, first_key):
    key_frames = [f for gap in gap_list for f in gap]
    local_rot, hips_pos = retargeter.to_canonical(rig_io.read_pose_matrices(obj, key_frames, names))
    paths = [None] * len(gap_list)
    if path_world is not None:
        paths = path_sampling.canonical_gap_paths(path_world, retargeter, hips_pos, 64)
    floor = rig_geometry.canonical_floor(obj, retargeter, settings.floor_height)
    out = []
    for g, (a, b) in enumerate(gap_list):
        history = _history_frames(a, fps, first_key, gap_list)
        hist_rot = hist_pos = None
        if history is not None:
            hist_rot, hist_pos = retargeter.to_canonical(rig_io.read_pose_matrices(obj, history, names))
        out.append(GapRequest(
            start_local_rot=local_rot[2 * g], start_hips_pos=hips_pos[2 * g],
            target_local_rot=local_rot[2 * g + 1], target_hips_pos=hips_pos[2 * g + 1],
            duration_s=(b - a) / fps, history_local_rot=hist_rot, history_hips_pos=hist_pos,
            path=paths[g], style=settings.style, style_strength=settings.style_strength, tau=settings.tau,
            foot_ik=settings.foot_ik, floor_height=floor))
    return out


def _updates(obj, fcurves, saved, controls, gap, frames, basis):
    """{(control, prop, index): (a, b, frames, values, value_at_a, value_at_b)} for one gap; ``saved``: the
    controls' values before the fill (:func:`_snapshot`)."""
    a, b = gap
    out = {}
    for name, prop, size in _written(obj, controls):
        k = next(i for i, c in enumerate(controls) if c.name == name)
        before = _value(fcurves, saved, name, prop, size, a)
        after = _value(fcurves, saved, name, prop, size, b)
        if prop == "location":
            values = basis[:, k, :3, 3]
        else:
            rot = control_solver._rotation(basis[:, k])
            values = rotation_channels.rotation_values(rot, obj.pose.bones[name].rotation_mode, before, after)
        if not np.all(np.isfinite(values)):
            raise InputError("The generated motion contains invalid numbers; nothing was changed.")
        for i in range(size):
            out[(name, prop, i)] = (a, b, frames, values[:, i], before[i], after[i])
    return out


def _write(channelbag, fcurves, per_curve, muted) -> int:
    per_curve = {k: v for k, v in per_curve.items() if (armature_io.bone_data_path(k[0], k[1]), k[2]) not in muted}
    for (name, prop, index), per_gap in per_curve.items():
        path = armature_io.bone_data_path(name, prop)
        fc = fcurves.get((path, index)) or fcurve_io.ensure_fcurve(channelbag, path, index, name)
        fcurve_io.write_keys(fc, fcurve_io.merge_gaps(fcurve_io.read_keys(fc), sorted(per_gap, key=lambda g: g[0])))
    return len(per_curve)


def _skipped_warnings(per_curve, muted, settings) -> tuple[str, ...]:
    out = []
    names = [f"{n} {p}[{i}]" for n, p, i in per_curve if (armature_io.bone_data_path(n, p), i) in muted]
    if names:
        out.append("Muted F-curves were skipped (not read, no keys written): " + ", ".join(names)
                   + ". Unmute them and run again to in-between them.")
    if getattr(settings, "key_mode", "EVERY_FRAME") == "SPARSE":
        out.append("Sparse keys are not available on control rigs yet: the controls were keyed on every frame.")
    return tuple(out)


def _follow_warning(obj, names, all_frames, all_targets) -> tuple[str, ...]:
    """A warning when a deform bone's head or direction ended up off the generated pose (their twist about
    their own axis is Rigify's: it spreads forearm and thigh twist over the limb's segments)."""
    pose = rig_io.read_pose_matrices(obj, all_frames, names)
    dist = np.linalg.norm(pose[..., :3, 3] - all_targets[..., :3, 3], axis=-1)
    def y(m):
        return m[..., :3, 1] / np.maximum(np.linalg.norm(m[..., :3, 1], axis=-1, keepdims=True), 1e-12)

    angle = np.degrees(np.arccos(np.clip(np.sum(y(pose) * y(all_targets), -1), -1.0, 1.0)))
    if dist.max() <= FOLLOW_POSITION and angle.max() <= FOLLOW_ANGLE_DEG:
        return ()
    worst = names[int(np.unravel_index(np.argmax(dist / FOLLOW_POSITION + angle / FOLLOW_ANGLE_DEG), dist.shape)[1])]
    return (f"The controls could not place every deform bone exactly (up to {dist.max() * 100:.1f} cm and "
            f"{angle.max():.1f} degrees off, worst '{worst}'): check limits, locks and IK settings on the rig.",)


def inbetween(obj, scene, settings, channelbag, progress=None, depsgraph=None):
    """Fill the gaps between the keys on the controls of a generated Rigify rig (see module docstring)."""
    from . import pipeline

    rig_map = control_rig.deform_map(obj)
    rest = joint_rest(obj, rig_map)
    names = rest.bone_names
    retargeter = rig_io.retargeter(rigs.RigMap(rig_map.preset, rig_map.bones), rest)
    fcurves, muted = muted_curves.split(armature_io.fcurve_table(channelbag))
    candidates = [c for c in control_rig.all_controls() if c.name in obj.pose.bones]
    keys = gaps.read_keys(gaps.curves_of_bones(fcurves.values(), sorted({c.name for c in candidates})))
    _key_count_check(obj, keys)
    gap_list = gaps.find_gaps(keys, scene.frame_current + scene.frame_subframe, settings.frame_range)
    per_gap_controls = []
    for a, b in gap_list:
        controls = control_rig.controls_for(control_rig.limb_modes(obj, fcurves, np.arange(a, b + 0.5)))
        controls = tuple(c for c in controls if c.mode != "location" or c.name in obj.pose.bones)  # tweaks: optional
        control_rig.check_controls(obj, controls)
        _check_channels(obj, fcurves, controls)
        per_gap_controls.append(controls)
    path_world = path_sampling.path_world(settings, depsgraph)
    fps = pipeline.scene_fps(scene)
    model = load_inbetweener(settings.model_path, settings.threads)
    pipeline._check_model_limits(model, gap_list, fps, settings.style)
    first_key = float(keys.frames_of(user_only=True)[0])
    keep = (scene.frame_current, scene.frame_subframe)
    saved = _snapshot(obj, sorted({c.name for c in candidates}))
    per_curve: dict = {}
    all_frames, all_targets = [], []
    try:
        requests = _requests(obj, retargeter, names, gap_list, fps, settings, path_world, first_key)
        results = model.fill(requests, fps, progress=progress)
        results = whole_frames.on_whole_frames(results, requests, gap_list, fps)   # keys on whole frames
        for (a, b), controls, res in zip(gap_list, per_gap_controls, results, strict=False):
            frames = a + np.asarray(res.times_s, np.float64) * fps
            targets = retargeter.from_canonical(res.local_rot, res.hips_pos)
            basis = control_solver.solve(obj, scene, controls, frames, *carried_targets(obj, controls, names, targets))
            for key, update in _updates(obj, fcurves, saved, controls, (a, b), frames, basis).items():
                per_curve.setdefault(key, []).append(update)
            all_frames.append(frames)
            all_targets.append(targets)
    finally:
        scene.frame_set(keep[0], subframe=keep[1])
        _restore(obj, saved)
    n_curves = _write(channelbag, fcurves, per_curve, muted)
    warnings = _follow_warning(obj, names, np.concatenate(all_frames), np.concatenate(all_targets))
    warnings += _skipped_warnings(per_curve, muted, settings) + rig_geometry.floor_warnings(requests, gap_list,
                                                                                             retargeter)
    _restore(obj, saved)
    scene.frame_set(keep[0], subframe=keep[1])   # keyed channels show their new curves, the others what they held
    n_frames = sum(len(f) for f in all_frames)
    return pipeline.InbetweenSummary(tuple(gap_list), n_frames, n_curves, warnings)
