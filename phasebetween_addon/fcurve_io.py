"""numpy -> bpy: merge generated keys into F-curves of a slotted action, in bulk.

Each written curve is rewritten once: its keys are read with ``foreach_get``,
keys strictly inside the gaps are dropped, one generated key per frame is added
(LINEAR, VECTOR handles, keyframe type GENERATED, unselected), and everything is
written back with one ``keyframe_points.add`` and ``foreach_set`` per attribute.

Outside the gaps every curve evaluates exactly as before:
- a key at a gap end keeps its frame, value, interpolation and outside handle
  bit for bit; both its handles become FREE (the inside one points a third of
  the way to the first generated key) so Blender's auto-handle recalculation
  cannot move the outside handle;
- where a curve has no key at a gap end, one is inserted on its old curve: a
  Bezier segment is split exactly (de Casteljau), linear/constant segments are
  split trivially; the two keys around the split get FREE handles.
No bpy.ops calls; the caller pushes the undo step.
"""
from __future__ import annotations

import bpy
import numpy as np

from .gaps import FRAME_EPS

_KEY = bpy.types.Keyframe.bl_rna.properties
FLOAT2 = ("co", "handle_left", "handle_right")
FLOAT1 = ("back", "amplitude", "period")
ENUMS = ("handle_left_type", "handle_right_type", "interpolation", "easing", "type")
BOOLS = ("select_control_point", "select_left_handle", "select_right_handle")


def enum_value(prop: str, identifier: str) -> int:
    return _KEY[prop].enum_items[identifier].value


FREE = enum_value("handle_left_type", "FREE")
VECTOR = enum_value("handle_left_type", "VECTOR")
BEZIER = enum_value("interpolation", "BEZIER")
LINEAR = enum_value("interpolation", "LINEAR")
GENERATED = enum_value("type", "GENERATED")


def read_keys(fc) -> dict[str, np.ndarray]:
    """All attributes of a curve's keys: 'co' etc. (K, 2) float32, enums (K,) int32, flags (K,) bool."""
    kps = fc.keyframe_points
    n = len(kps)
    keys = {}
    for name in FLOAT2:
        a = np.empty(2 * n, np.float32)
        kps.foreach_get(name, a)
        keys[name] = a.reshape(n, 2)
    for name, dtype in [(p, np.float32) for p in FLOAT1] + [(p, np.int32) for p in ENUMS] + [(p, bool) for p in BOOLS]:
        a = np.empty(n, dtype)
        kps.foreach_get(name, a)
        keys[name] = a
    return keys


def write_keys(fc, keys: dict[str, np.ndarray]) -> None:
    """Replace all keys of ``fc`` by ``keys`` (sorted by frame), then let Blender update handles."""
    kps = fc.keyframe_points
    n = len(keys["co"])
    kps.clear()
    kps.add(n)
    for name, a in keys.items():
        kps.foreach_set(name, np.ascontiguousarray(a).ravel())
    fc.update()


def _take(keys: dict, index) -> dict:
    return {k: v[index] for k, v in keys.items()}


def _concat(*parts: dict) -> dict:
    return {k: np.concatenate([p[k] for p in parts]) for k in parts[0]}


def corrected_handles(p0, p1, p2, p3):
    """Blender's BKE_fcurve_correct_bezpart: handles may not reach past the other key in time."""
    p1, p2 = np.array(p1, np.float64), np.array(p2, np.float64)
    span = p3[0] - p0[0]
    h1, h2 = p0 - p1, p3 - p2
    if abs(h1[0]) > span:
        p1 = p0 - h1 * (span / abs(h1[0]))
    if abs(h2[0]) > span:
        p2 = p3 - h2 * (span / abs(h2[0]))
    return p1, p2


def _bezier_param(x: float, p0, p1, p2, p3) -> float:
    """The parameter t in [0, 1] where the segment's time coordinate equals x."""
    c = np.array([p3[0] - p0[0] + 3 * (p1[0] - p2[0]), 3 * (p0[0] - 2 * p1[0] + p2[0]), 3 * (p1[0] - p0[0]), p0[0] - x])
    roots = np.roots(c) if np.any(np.abs(c[:3]) > 1e-12) else np.array([])
    real = [r.real for r in roots if abs(r.imag) < 1e-9 and -1e-9 <= r.real <= 1 + 1e-9]
    if not real:  # numerically degenerate: fall back to bisection on the monotonic x(t)
        lo, hi = 0.0, 1.0
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            u = 1 - mid
            xm = u**3 * p0[0] + 3 * u * u * mid * p1[0] + 3 * u * mid * mid * p2[0] + mid**3 * p3[0]
            lo, hi = (mid, hi) if xm < x else (lo, mid)
        return 0.5 * (lo + hi)
    return float(np.clip(min(real, key=lambda r: abs(r - 0.5)), 0.0, 1.0))


def split_key(keys: dict, x: float, value: float) -> dict:
    """Insert a key at frame x (strictly between two keys, or outside all of them) keeping the curve's shape.

    value: the old curve's value at x (used where the segment is not Bezier).
    """
    frames = keys["co"][:, 0].astype(np.float64)
    i = int(np.searchsorted(frames, x)) - 1  # segment (i, i+1) holds x
    n = len(frames)
    src = min(max(i, 0), n - 1)
    new = _take(keys, [src])
    new["co"] = np.array([[x, value]], np.float32)
    new["handle_left"] = np.array([[x - 1.0, value]], np.float32)
    new["handle_right"] = np.array([[x + 1.0, value]], np.float32)
    new["handle_left_type"][:] = FREE
    new["handle_right_type"][:] = FREE
    new["select_control_point"][:] = False
    new["select_left_handle"][:] = False
    new["select_right_handle"][:] = False
    keys = {k: v.copy() for k, v in keys.items()}
    if 0 <= i < n - 1 and keys["interpolation"][i] == BEZIER:
        p0 = keys["co"][i].astype(np.float64)
        p3 = keys["co"][i + 1].astype(np.float64)
        p1, p2 = corrected_handles(p0, keys["handle_right"][i], keys["handle_left"][i + 1], p3)
        t = _bezier_param(x, p0, p1, p2, p3)
        p01, p12, p23 = p0 + t * (p1 - p0), p1 + t * (p2 - p1), p2 + t * (p3 - p2)
        p012, p123 = p01 + t * (p12 - p01), p12 + t * (p23 - p12)
        mid = p012 + t * (p123 - p012)
        new["co"] = np.array([[x, mid[1]]], np.float32)
        new["handle_left"] = p012[None].astype(np.float32)
        new["handle_right"] = p123[None].astype(np.float32)
        keys["handle_right"][i] = p01
        keys["handle_left"][i + 1] = p23
    for j in (i, i + 1):  # the neighbours' handles must not be recalculated from the new neighbour
        if 0 <= j < n:
            keys["handle_left_type"][j] = FREE
            keys["handle_right_type"][j] = FREE
    return _concat(_take(keys, slice(0, i + 1)), new, _take(keys, slice(i + 1, n)))


def _key_at(keys: dict, x: float) -> int | None:
    hit = np.flatnonzero(np.abs(keys["co"][:, 0] - x) < FRAME_EPS)
    return int(hit[0]) if len(hit) else None


def generated_keys(frames: np.ndarray, values: np.ndarray, template: dict) -> dict:
    """Keys (N,) at frames with values: LINEAR, VECTOR handles, type GENERATED, unselected."""
    n = len(frames)
    co = np.stack([frames, values], -1).astype(np.float32)
    keys = {k: np.repeat(v[:1], n, axis=0) if len(v) else np.zeros((n,) + v.shape[1:], v.dtype)
            for k, v in template.items()}
    keys.update(co=co, handle_left=co.copy(), handle_right=co.copy())
    keys["handle_left_type"][:] = VECTOR
    keys["handle_right_type"][:] = VECTOR
    keys["interpolation"][:] = LINEAR
    keys["type"][:] = GENERATED
    for name in BOOLS:
        keys[name][:] = False
    return keys


def merge_gaps(keys: dict, gaps) -> dict:
    """keys with everything strictly inside each gap replaced by its generated keys.

    gaps: [(start, end, frames (N,), values (N,), old value at start, old value at end), ...], sorted, disjoint.
    """
    for start, end, _f, _v, value_start, value_end in gaps:  # a key at both ends of every gap (rarely missing)
        for x, value in ((start, value_start), (end, value_end)):
            if len(keys["co"]) == 0:
                keys = _lone_key(x, value)
            elif _key_at(keys, x) is None:
                keys = split_key(keys, x, value)
    x = keys["co"][:, 0]
    inside = np.zeros(len(x), bool)
    for start, end, *_ in gaps:
        inside |= (x > start + FRAME_EPS) & (x < end - FRAME_EPS)
    generated = [generated_keys(np.asarray(f, np.float64), np.asarray(v, np.float64), keys)
                 for _s, _e, f, v, _a, _b in gaps]
    keys = _concat(_take(keys, ~inside), *generated)
    keys = _take(keys, np.argsort(keys["co"][:, 0], kind="stable"))
    for start, end, *_ in gaps:
        a, b = _key_at(keys, start), _key_at(keys, end)
        for end_key, neighbour, side in ((a, a + 1, "handle_right"), (b, b - 1, "handle_left")):
            keys["handle_left_type"][end_key] = FREE
            keys["handle_right_type"][end_key] = FREE
            co = keys["co"][end_key].astype(np.float64)
            keys[side][end_key] = co + (keys["co"][neighbour] - co) / 3.0
    return keys


def _lone_key(x: float, value: float) -> dict:
    """A single key on an empty curve (what a freshly created curve starts from)."""
    keys = {name: np.array([[x, value]], np.float32) for name in FLOAT2}
    keys.update({name: np.zeros(1, np.float32) for name in FLOAT1})
    keys.update({name: np.zeros(1, np.int32) for name in ENUMS})
    keys.update({name: np.zeros(1, bool) for name in BOOLS})
    keys["interpolation"][:] = LINEAR
    keys["handle_left_type"][:] = FREE
    keys["handle_right_type"][:] = FREE
    keys["type"][:] = enum_value("type", "KEYFRAME")
    keys["easing"][:] = enum_value("easing", "AUTO")
    return keys


def ensure_fcurve(channelbag, data_path: str, index: int, group_name: str):
    """The channelbag's curve for (data_path, index), created in the bone's group if missing (4.5 and 5.0)."""
    fc = channelbag.fcurves.find(data_path, index=index)
    if fc is None:
        fc = channelbag.fcurves.new(data_path, index=index)
        group = next((g for g in channelbag.groups if g.name == group_name), None) or channelbag.groups.new(group_name)
        fc.group = group
    return fc
