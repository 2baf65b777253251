"""Pose a control rig's controls so its deform bones land on target poses, with Blender evaluating the rig.

    solve(obj, scene, controls, frames (F,), target_names (D,), targets (F, D, 4, 4)) -> basis (F, C, 4, 4)
    deform_errors(pose (F, D, 4, 4), targets (F, D, 4, 4)) -> (position (F, D) armature units, angle (F, D) degrees)

``targets`` are armature-space matrices of deform bones; ``controls`` (``control_rig.Control``) name the
deform bone each places.  Per frame the scene is set to it (switches, follow sliders and unsolved
controls take their animated values), then the controls are corrected stage by stage from what Blender
evaluates -- a control moves by the rigid motion that takes its deform bone's evaluated matrix onto the
target, exact where the deform bone follows the control rigidly -- until no control would move by more
than POSITION_EPS / ANGLE_EPS_DEG, or MAX_SWEEPS sweeps are done.  The result is each control's
``matrix_basis``; the controls' channels are left changed (the caller restores them).
"""
from __future__ import annotations

import math

import bpy
import numpy as np
from mathutils import Matrix

from .runtime_bridge import retarget

orthonormal = retarget.orthonormal

MAX_SWEEPS = 8
POSITION_EPS = 1e-3
ANGLE_EPS_DEG = 0.1
STRAIGHT = 0.05
"""A limb whose middle joint is nearer its root-end line than this fraction of that line counts as straight."""


def _rotation(m: np.ndarray) -> np.ndarray:
    """(..., 4, 4) possibly scaled/stretched -> nearest rotations (..., 3, 3)."""
    r = m[..., :3, :3]
    return orthonormal(r / np.maximum(np.linalg.norm(r, axis=-2, keepdims=True), 1e-12))


def _axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """(3, 3) rotation by ``angle`` radians about the unit vector ``axis`` (Rodrigues)."""
    x, y, z = axis
    k = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return np.eye(3) + math.sin(angle) * k + (1.0 - math.cos(angle)) * (k @ k)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / max(float(np.linalg.norm(v)), 1e-12)


def deform_errors(pose: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Head distance (..., D) and rotation angle (..., D) in degrees between evaluated and target bones."""
    dist = np.linalg.norm(pose[..., :3, 3] - targets[..., :3, 3], axis=-1)
    rel = np.swapaxes(_rotation(pose), -1, -2) @ _rotation(targets)
    cos = np.clip((np.trace(rel, axis1=-2, axis2=-1) - 1.0) / 2.0, -1.0, 1.0)
    return dist, np.degrees(np.arccos(cos))


class _Posed:
    """The armature's evaluated pose, read in bulk (PoseBone.matrix, armature space)."""

    def __init__(self, obj):
        self.obj = obj
        self.index = {pb.name: i for i, pb in enumerate(obj.pose.bones)}
        self.buf = np.empty(len(self.index) * 16, np.float32)

    def read(self) -> np.ndarray:
        self.obj.pose.bones.foreach_get("matrix", self.buf)
        return self.buf.reshape(-1, 4, 4).transpose(0, 2, 1).astype(np.float64)   # memory is column-major


def _full_step(C, B, T):
    """The control C moved rigidly so that the bone at B lands on T (all (4, 4), armature space)."""
    d = _rotation(T) @ _rotation(B).T
    out = C.copy()
    out[:3, :3] = d @ C[:3, :3]
    out[:3, 3] = T[:3, 3] + d @ (C[:3, 3] - B[:3, 3])
    return out


def _rotation_step(C, B, T):
    out = C.copy()
    out[:3, :3] = _rotation(T) @ _rotation(B).T @ C[:3, :3]
    return out


def _twist_angle(R_eval, R_target, axis) -> float:
    """Signed angle (radians) about ``axis`` of the rotation R_target @ R_eval^T (its twist part)."""
    d = R_target @ R_eval.T
    q = np.array([1.0 + np.trace(d), d[2, 1] - d[1, 2], d[0, 2] - d[2, 0], d[1, 0] - d[0, 1]])
    return 2.0 * math.atan2(float(np.dot(q[1:], axis)), float(q[0]))


def _swivel_angle(M, T, control, index, target_index):
    """Axis (root -> end) and signed angle (radians) about it that turns the evaluated limb plane onto the
    target's: by the middle joint, or where the target limb is nearly straight, by the middle bone's twist
    (Rigify keeps the upper bone's twist apart from the IK chain's)."""
    chain, measured = control.chain, control.measured or control.chain
    root, mid, end = (M[index[n], :3, 3] for n in measured)
    t_root, t_mid, t_end = (T[target_index[n], :3, 3] for n in chain)
    axis = _unit(end - root)
    v = (mid - root) - np.dot(mid - root, axis) * axis
    w = (t_mid - t_root) - np.dot(t_mid - t_root, axis) * axis
    if np.linalg.norm(w) < STRAIGHT * np.linalg.norm(t_end - t_root) or np.linalg.norm(v) < 1e-9:
        return axis, _twist_angle(_rotation(M[index[measured[1]]]), _rotation(T[target_index[chain[1]]]), axis)
    return axis, math.atan2(float(np.dot(axis, np.cross(v, w))), float(np.dot(v, w)))


def _pole_step(C, M, T, control, index, target_index):
    """The pole control C moved about the limb's root -> end line so the limb's plane turns onto the target's."""
    axis, angle = _swivel_angle(M, T, control, index, target_index)
    root = M[index[(control.measured or control.chain)[0]], :3, 3]
    out = C.copy()
    out[:3, 3] = root + _axis_rotation(axis, angle) @ (C[:3, 3] - root)
    return out


def _twisted_basis(pb, M, T, control, index, target_index) -> tuple[np.ndarray, float]:
    """An IK chain's root control (the IK solver overrides its evaluated pose): its matrix_basis turned about
    its own axis so the solved limb's plane turns onto the target's, and the angle (degrees)."""
    axis, angle = _swivel_angle(M, T, control, index, target_index)
    if np.dot(M[index[control.name], :3, 1], axis) < 0:
        angle = -angle
    basis = np.array(pb.matrix_basis, dtype=np.float64)
    turn = np.eye(4)
    turn[:3, :3] = _axis_rotation(np.array([0.0, 1.0, 0.0]), angle)
    return basis @ turn, math.degrees(abs(angle))


def _location_step(C, B, T):
    """C moved so that the bone at B gets T's head."""
    out = C.copy()
    out[:3, 3] += T[:3, 3] - B[:3, 3]
    return out


def _twist_step(C, B, T):
    """C turned about its own axis by the twist, about the bone's axis, that takes the bone at B onto T."""
    axis = _unit(B[:3, 1])
    angle = _twist_angle(_rotation(B), _rotation(T), axis)
    own = _unit(C[:3, 1]) * (1.0 if np.dot(C[:3, 1], axis) >= 0 else -1.0)
    out = C.copy()
    out[:3, :3] = _axis_rotation(own, angle) @ C[:3, :3]
    return out


def _aim_step(C, B, T):
    """C turned about its head by the least rotation that takes the bone's head at B onto T's head."""
    a, b = _unit(B[:3, 3] - C[:3, 3]), _unit(T[:3, 3] - C[:3, 3])
    axis = np.cross(a, b)
    s = float(np.linalg.norm(axis))
    out = C.copy()
    if s > 1e-12:
        out[:3, :3] = _axis_rotation(axis / s, math.atan2(s, float(np.dot(a, b)))) @ C[:3, :3]
    return out


def _step(control, M, T, index, target_index):
    C = M[index[control.name]]
    if control.mode == "swivel":
        return _pole_step(C, M, T, control, index, target_index)
    B, G = M[index[control.owner]], T[target_index[control.owner]]
    step = {"full": _full_step, "rotation": _rotation_step, "location": _location_step, "aim": _aim_step,
            "twist": _twist_step}[control.mode]
    return step(C, B, G)


def _set_basis(pbs, basis) -> None:
    for pb, m in zip(pbs, basis, strict=False):
        pb.matrix_basis = Matrix(m.tolist())


def _followers(posed, pbs, layer) -> list[np.ndarray]:
    """Per control: indices of the bones that move rigidly with it (found by nudging it once)."""
    base = posed.read()
    def index_of(pb):
        return posed.index[pb.name]

    nudge = Matrix.Translation((0.011, 0.013, 0.017)) @ Matrix.Rotation(0.05, 4, (0.48, 0.6, 0.64))
    out = []
    for pb in pbs:
        keep = pb.matrix_basis.copy()
        pb.matrix_basis = keep @ nudge
        layer.update()
        now = posed.read()
        own = index_of(pb)
        delta = now[own] @ np.linalg.inv(base[own])
        moved = np.abs(now - base).max(axis=(1, 2)) > 1e-6
        rigid = np.abs(now - delta @ base).max(axis=(1, 2)) < 1e-5
        out.append(np.flatnonzero(moved & rigid))
        pb.matrix_basis = keep
    layer.update()
    return out


def _extrapolated(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(C, 4, 4) matrices one step on from ``a`` through ``b`` (rotation about the same axis again, same move)."""
    out = b.copy()
    ra, rb = _rotation(a), _rotation(b)
    out[:, :3, :3] = (rb @ np.swapaxes(ra, -1, -2)) @ b[:, :3, :3]
    out[:, :3, 3] = 2.0 * b[:, :3, 3] - a[:, :3, 3]
    return out


def _change(a: np.ndarray, b: np.ndarray) -> float:
    """How far two control matrices (C, 4, 4) are apart, in units of POSITION_EPS / ANGLE_EPS_DEG."""
    dist, angle = deform_errors(a, b)
    return max(float(dist.max()) / POSITION_EPS, float(angle.max()) / ANGLE_EPS_DEG)


def solve(obj, scene, controls, frames, target_names, targets) -> np.ndarray:
    """Each control's matrix_basis (F, C, 4, 4) that puts the deform bones on ``targets`` at ``frames``.

    One Blender evaluation per sweep: the controls are stepped stage by stage on a prediction (each
    step moves the bones that follow the control rigidly with it), then set together; a control whose
    parent is predicted to move is set relative to its current parent so that it lands after the update.
    The frame's solve ends when no control would move by more than POSITION_EPS / ANGLE_EPS_DEG.
    """
    posed = _Posed(obj)
    index = posed.index
    target_index = {n: i for i, n in enumerate(target_names)}
    bones = np.array([index[c.name] for c in controls])
    pbs = [obj.pose.bones[c.name] for c in controls]
    layer = bpy.context.view_layer
    out = np.empty((len(frames), len(controls), 4, 4))
    followers = None
    for i, f in enumerate(frames):
        whole = int(math.floor(f))
        scene.frame_set(whole, subframe=float(f) - whole)
        if i > 0:   # start from the previous frames' solution, carried on at its speed
            _set_basis(pbs, out[i - 1] if i == 1 else _extrapolated(out[i - 2], out[i - 1]))
            layer.update()
        if followers is None:
            followers = _followers(posed, pbs, layer)
        for _sweep in range(MAX_SWEEPS):
            evaluated = posed.read()
            M = evaluated.copy()
            change, writes = 0.0, []
            for k, control in enumerate(controls):   # sorted by stage
                if control.mode == "swivel" and not control.pole:
                    basis, degrees = _twisted_basis(pbs[k], M, targets[i], control, index, target_index)
                    writes.append((k, "matrix_basis", basis))
                    change = max(change, degrees / ANGLE_EPS_DEG)
                    continue
                before = M[bones[k]].copy()
                wanted = _step(control, M, targets[i], index, target_index)
                M[followers[k]] = (wanted @ np.linalg.inv(before)) @ M[followers[k]]
                writes.append((k, "matrix", evaluated[bones[k]] @ np.linalg.inv(before) @ wanted))
                change = max(change, _change(wanted[None], evaluated[bones[k]][None]))
            if change < 1.0:
                break   # what Blender evaluated is already the solution
            for k, attr, m in writes:
                setattr(pbs[k], attr, Matrix(m.tolist()))
            layer.update()
        out[i] = [np.array(pb.matrix_basis, dtype=np.float64) for pb in pbs]
    return out
