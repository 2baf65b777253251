"""The path curve: its points in world space and the stretch of it each gap follows, in canonical space.

    path_world(settings, depsgraph=None) -> (P, 3) | None           # the settings' curve, None without one or at tau 0
    curve_world_points(curve_obj, depsgraph=None) -> (P, 3)        # world space, Blender units, Z up
    gap_paths(polyline, starts, ends, n) -> [(n, 3), ...]           # world space, per gap
    canonical_gap_paths(polyline, retargeter, hips_pos, n) -> [(n, 3), ...]   # fitted to each gap's keys

Arc lengths, even resampling and fitting a curve to the keys are ``model_runtime.path``'s; here the curve is
only read, cut per gap and oriented from start to target.
"""
from __future__ import annotations

import bpy
import numpy as np

from .runtime_bridge import InputError, path_fit

CURVE_SAMPLES_PER_SEGMENT = 64


def _bezier(spline, per_segment: int) -> np.ndarray:
    pts = list(spline.bezier_points)
    pairs = list(zip(pts[:-1], pts[1:], strict=False)) + ([(pts[-1], pts[0])] if spline.use_cyclic_u else [])
    if not pairs:
        raise InputError("The path curve needs at least two points.")
    P = np.array([[a.co, a.handle_right, b.handle_left, b.co] for a, b in pairs], np.float64)  # (S, 4, 3)
    t = np.linspace(0.0, 1.0, per_segment + 1)[:-1, None]
    u = 1.0 - t
    seg = u**3 * P[:, None, 0] + 3 * u * u * t * P[:, None, 1] + 3 * u * t * t * P[:, None, 2] + t**3 * P[:, None, 3]
    return np.concatenate([seg.reshape(-1, 3), P[-1:, 3]])


def _evaluated_polyline(obj, depsgraph) -> np.ndarray:
    ev = obj.evaluated_get(depsgraph or bpy.context.evaluated_depsgraph_get())
    mesh = ev.to_mesh()
    try:
        if len(mesh.polygons):
            raise InputError(f"Path '{obj.name}' has a bevel or extrusion: turn them off or use a Bezier curve.")
        co = np.empty(3 * len(mesh.vertices))
        mesh.vertices.foreach_get("co", co)
    finally:
        ev.to_mesh_clear()
    return co.reshape(-1, 3)


def curve_world_points(obj, depsgraph=None, per_segment: int = CURVE_SAMPLES_PER_SEGMENT) -> np.ndarray:
    """Curve object -> (P, 3) dense points along its first spline, world space (Blender units, Z up).

    Bezier splines are evaluated exactly (cubic segments); poly splines use their points; NURBS
    splines use the evaluated curve (bevel/extrude must be off).  Feed the result to
    ``Retargeter.points_to_canonical`` and ``model_runtime.path.fit_path``.
    """
    if obj is None or obj.type != "CURVE" or not obj.data.splines:
        raise InputError(f"Path '{getattr(obj, 'name', obj)}' is not a curve with a spline: "
                         "pick a Bezier or NURBS curve.")
    spline = obj.data.splines[0]
    if spline.type == "BEZIER":
        local = _bezier(spline, per_segment)
    elif spline.type == "POLY":
        local = np.array([p.co[:3] for p in spline.points], np.float64)
        if spline.use_cyclic_u and len(local):
            local = np.concatenate([local, local[:1]])
    else:
        local = _evaluated_polyline(obj, depsgraph)
    if len(local) < 2:
        raise InputError(f"Path '{obj.name}' has fewer than two points.")
    M = np.array(obj.matrix_world, dtype=np.float64)
    return local @ M[:3, :3].T + M[:3, 3]


def path_world(settings, depsgraph=None) -> np.ndarray | None:
    """The points of the settings' path curve (world space), or None without one or at tau 0 (ignored there).

    Raises InputError when the named object does not exist or is not a usable curve.
    """
    if not settings.path_object:
        return None
    curve = bpy.data.objects.get(settings.path_object)
    if curve is None:
        raise InputError(f"Path object '{settings.path_object}' does not exist.")
    return curve_world_points(curve, depsgraph) if settings.tau > 0 else None


def gap_paths(polyline: np.ndarray, starts: np.ndarray, ends: np.ndarray, n: int) -> list[np.ndarray]:
    """Per gap the stretch of a path polyline (P, 3) it follows, resampled to (n, 3); world space, Z up.

    starts, ends: (G, 3) Hips positions at each gap's keys. One gap follows the whole
    curve (walked from its end nearer the start); several gaps follow the stretches
    between the curve points nearest their keys (on the ground plane).
    """
    if len(starts) == 1:
        near_start = np.linalg.norm(polyline[0, :2] - starts[0, :2]) <= np.linalg.norm(polyline[-1, :2] - starts[0, :2])
        return [path_fit.resample_path(polyline if near_start else polyline[::-1], n)]
    out = []
    for start, end in zip(starts, ends, strict=False):
        i = int(np.argmin(np.linalg.norm(polyline[:, :2] - start[:2], axis=-1)))
        j = int(np.argmin(np.linalg.norm(polyline[:, :2] - end[:2], axis=-1)))
        part = polyline[i:j + 1] if i <= j else polyline[j:i + 1][::-1]
        if len(part) < 2 or path_fit.path_length(part) < 1e-9:
            part = np.stack([start, end])
        out.append(path_fit.resample_path(part, n))
    return out


def canonical_gap_paths(polyline: np.ndarray, retargeter, hips_pos: np.ndarray, n: int) -> list[np.ndarray]:
    """Per gap its stretch of the path, on the floor, bent to run from the start key's root to the target key's.

    hips_pos: (2G, 3) canonical Hips positions at the keys, start and target of each gap in turn.
    """
    hips_world = retargeter.points_from_canonical(hips_pos)
    cut = gap_paths(polyline, hips_world[0::2], hips_world[1::2], n)
    return [path_fit.fit_path(retargeter.points_to_canonical(p), hips_pos[2 * g], hips_pos[2 * g + 1], n)
            for g, p in enumerate(cut)]
