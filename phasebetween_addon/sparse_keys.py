"""Sparse output: the generated motion as few Bezier keys per channel, within a tolerance of the dense result.

Per bone and gap, the channels of one property (a rotation, or the hips location) share
their key frames. Keys are added greedily where the error is largest until every whole
frame of the gap is within tolerance: the rotation angle between the dense and the keyed
rotation (degrees), or the distance of the hips location (metres, through the armature's
scale). Each segment's two inner handle values are fitted by least squares to the dense
values, with handle times at thirds (so Blender's Bezier time solve is exact); the key
before a segment keeps the user's interpolation at the gap's start. The F-curves are then
written and evaluated as Blender does (``FCurve.evaluate``) at every frame; where that
exceeds the tolerance a key is added and the curve written again.
"""
from __future__ import annotations

import dataclasses
from collections import defaultdict

import numpy as np

from . import armature_io, fcurve_io, rig_math

ROTATION_TOLERANCE_DEG = 0.5
LOCATION_TOLERANCE_M = 0.002
MAX_ROUNDS = 8
"""Write-and-evaluate rounds at most (each adds keys where Blender's evaluation is off)."""


@dataclasses.dataclass(frozen=True)
class Tolerance:
    rotation_deg: float = ROTATION_TOLERANCE_DEG
    location_m: float = LOCATION_TOLERANCE_M
    units_per_m: float = 1.0   # location channel units per metre (1 / the armature's world scale)


@dataclasses.dataclass
class _Gap:
    """One bone property over one gap: dense frames (N,), values (N, C), chosen interior key indices."""

    start: float
    end: float
    frames: np.ndarray
    values: np.ndarray
    start_values: np.ndarray   # (C,) at the start key
    end_values: np.ndarray     # (C,)
    start_linear: np.ndarray   # (C,) bool: the start key's interpolation is not BEZIER (LINEAR assumed)
    chosen: set = dataclasses.field(default_factory=set)


def _bernstein(t: np.ndarray) -> np.ndarray:
    u = 1.0 - t
    return np.stack([u ** 3, 3 * u * u * t, 3 * u * t * t, t ** 3], -1)


def _segment(g: _Gap, x0, y0, x1, y1, first: bool):
    """One segment's fitted inner handle values (2, C), the dense frames' mask inside it (N,) and its values there.

    The handles are the straight line's (thirds) plus the minimum-norm least-squares deviation that fits the
    dense values; a segment after a non-Bezier start key stays the straight line.
    """
    inside = (g.frames > x0 + 1e-6) & (g.frames < x1 - 1e-6)
    t = (g.frames[inside] - x0) / (x1 - x0)
    B = _bernstein(t)
    line = np.stack([y0 + (y1 - y0) / 3.0, y0 + 2.0 * (y1 - y0) / 3.0])       # (2, C)
    straight = B[:, :1] * y0 + B[:, 1:3] @ line + B[:, 3:] * y1                # (M, C)
    handles = line.copy()
    if len(t):
        d, *_ = np.linalg.lstsq(B[:, 1:3], g.values[inside] - straight, rcond=None)
        handles += np.where(first & g.start_linear, 0.0, d)
    return handles, inside, straight + B[:, 1:3] @ (handles - line)


def _knots(g: _Gap, chosen):
    idx = sorted(chosen)
    kx = np.concatenate([[g.start], g.frames[idx], [g.end]])
    ky = np.concatenate([g.start_values[None], g.values[idx], g.end_values[None]])
    return idx, kx, ky


def fit(g: _Gap):
    """Keys of the current choice: frames (K+2,) incl. both ends, values (K+2, C), handles (K+1, 2, C) per segment
    (c1, c2), and the keyed curve's values at the dense frames (N, C)."""
    idx, kx, ky = _knots(g, g.chosen)
    handles = np.zeros((len(kx) - 1, 2, g.values.shape[1]))
    curve = g.values.copy()
    for s in range(len(kx) - 1):
        handles[s], inside, curve[inside] = _segment(g, kx[s], ky[s], kx[s + 1], ky[s + 1], s == 0)
    return kx, ky, handles, curve


def prune(g: _Gap, prop: str, mode: str, tol: Tolerance) -> None:
    """Drop every key whose two segments, fitted as one, stay within tolerance (in frame order, until none can go)."""
    changed = True
    while changed:
        changed = False
        idx = sorted(g.chosen)
        for k in idx:
            rest = g.chosen - {k}
            _i, kx, ky = _knots(g, rest)
            s = int(np.searchsorted(kx, g.frames[k])) - 1   # the merged segment kx[s]..kx[s + 1]
            _h, inside, curve = _segment(g, kx[s], ky[s], kx[s + 1], ky[s + 1], s == 0)
            if frame_errors(g.values[inside], curve, prop, mode, tol).max(initial=0.0) <= 1.0:
                g.chosen = rest
                changed = True


def frame_errors(dense: np.ndarray, keyed: np.ndarray, prop: str, mode: str, tol: Tolerance) -> np.ndarray:
    """Error per frame (N,) as a fraction of the tolerance: rotation angle or location distance."""
    if prop == "location":
        return np.linalg.norm(dense - keyed, axis=-1) / tol.units_per_m / tol.location_m
    a, b = rig_math.rotation_matrix(dense, mode), rig_math.rotation_matrix(keyed, mode)
    cos = (np.einsum("nij,nij->n", a, b) - 1.0) / 2.0
    return np.degrees(np.arccos(np.clip(cos, -1.0, 1.0))) / tol.rotation_deg


def choose(g: _Gap, prop: str, mode: str, tol: Tolerance, pruned: bool = True) -> None:
    """Add keys at the worst frame until the numpy model of the curve is within tolerance, then prune.

    A new key changes only the segment it splits: those two segments are refitted.
    """
    err = frame_errors(g.values, fit(g)[3], prop, mode, tol)
    while len(g.chosen) < len(g.frames):
        err[sorted(g.chosen)] = 0.0
        worst = int(np.argmax(err))
        if err[worst] <= 1.0:
            break
        g.chosen.add(worst)
        _i, kx, ky = _knots(g, g.chosen)
        k = int(np.flatnonzero(kx == g.frames[worst])[0])
        for s in (k - 1, k):
            _h, inside, curve = _segment(g, kx[s], ky[s], kx[s + 1], ky[s + 1], s == 0)
            err[inside] = frame_errors(g.values[inside], curve, prop, mode, tol)
    if pruned:
        prune(g, prop, mode, tol)


def _generated(kx, ky, handles, template, c):
    """Generated keys (K,) of channel c at kx[1:-1] with fitted FREE handles, BEZIER, type GENERATED."""
    frames, values = kx[1:-1], ky[1:-1, c]
    keys = fcurve_io.generated_keys(frames, values, template)
    keys["interpolation"][:] = fcurve_io.BEZIER
    keys["handle_left_type"][:] = fcurve_io.FREE
    keys["handle_right_type"][:] = fcurve_io.FREE
    left_x = kx[1:-1] - (kx[1:-1] - kx[:-2]) / 3.0
    right_x = kx[1:-1] + (kx[2:] - kx[1:-1]) / 3.0
    keys["handle_left"] = np.stack([left_x, handles[:-1, 1, c]], -1).astype(np.float32)
    keys["handle_right"] = np.stack([right_x, handles[1:, 0, c]], -1).astype(np.float32)
    return keys


def _key_index(keys, x) -> int:
    return int(np.flatnonzero(np.abs(keys["co"][:, 0] - x) < fcurve_io.FRAME_EPS)[0])


def curve_keys(base: dict, fitted: list, c: int) -> dict:
    """The base keys (gap insides cleared) plus each gap's fitted keys of channel c, end handles set."""
    parts = [base] + [_generated(kx, ky, h, base, c) for kx, ky, h in fitted]
    keys = {k: np.concatenate([p[k] for p in parts]) for k in base}
    order = np.argsort(keys["co"][:, 0], kind="stable")
    keys = {k: v[order] for k, v in keys.items()}
    for kx, _ky, h in fitted:
        a, b = _key_index(keys, kx[0]), _key_index(keys, kx[-1])
        keys["handle_right"][a] = (kx[0] + (kx[1] - kx[0]) / 3.0, h[0, 0, c])
        keys["handle_left"][b] = (kx[-1] - (kx[-1] - kx[-2]) / 3.0, h[-1, 1, c])
    return keys


def write(channelbag, fcurves: dict, rig, updates, muted, tol: Tolerance) -> tuple[int, int]:
    """Write the updates (see pipeline._channel_updates) as sparse keys; returns (curves written, keys written)."""
    groups = defaultdict(dict)
    for bone, prop, index, per_gap in updates:
        groups[(bone, prop)][index] = per_gap
    n_curves = n_keys = 0
    for (bone, prop), channels in groups.items():
        name = rig.names[bone]
        path = armature_io.bone_data_path(name, prop)
        indices = sorted(channels)
        curves = {i: fcurves.get((path, i)) or fcurve_io.ensure_fcurve(channelbag, path, i, name)
                  for i in indices if (path, i) not in muted}
        bases = {i: fcurve_io.merge_gaps(fcurve_io.read_keys(fc), [(a, b, (), (), ea, eb)
                                                                   for a, b, _f, _v, ea, eb in channels[i]])
                 for i, fc in curves.items()}
        mode = rig.rotation_modes[bone]
        gaps = []
        for g in range(len(channels[indices[0]])):
            a, b, frames, _v, _ea, _eb = channels[indices[0]][g]
            values = np.stack([channels[i][g][3] for i in indices], -1).astype(np.float64)
            linear = np.array([i in bases and bases[i]["interpolation"][_key_index(bases[i], a)] != fcurve_io.BEZIER
                               for i in indices])
            gap = _Gap(a, b, np.asarray(frames, np.float64), values,
                       np.array([channels[i][g][4] for i in indices], np.float64),
                       np.array([channels[i][g][5] for i in indices], np.float64), linear)
            choose(gap, prop, mode, tol)
            gaps.append(gap)
        for _round in range(MAX_ROUNDS):
            fitted = [fit(g)[:3] for g in gaps]
            for c, i in enumerate(indices):
                if i in curves:
                    fcurve_io.write_keys(curves[i], curve_keys(bases[i], fitted, c))
            worse = False
            for g in gaps:  # Blender's own evaluation of what was written, at every frame
                keyed = g.values.copy()
                for c, i in enumerate(indices):
                    if i in curves:
                        keyed[:, c] = [curves[i].evaluate(f) for f in g.frames]
                err = frame_errors(g.values, keyed, prop, mode, tol)
                err[sorted(g.chosen)] = 0.0
                if err.max() > 1.0:
                    g.chosen.add(int(np.argmax(err)))
                    choose(g, prop, mode, tol, pruned=False)  # pruning could take that key out again
                    worse = True
            if not worse:
                break
        else:  # still off after MAX_ROUNDS: a key on every frame, exact there
            for g in gaps:
                g.chosen = set(range(len(g.frames)))
            fitted = [fit(g)[:3] for g in gaps]
            for c, i in enumerate(indices):
                if i in curves:
                    fcurve_io.write_keys(curves[i], curve_keys(bases[i], fitted, c))
        n_curves += len(curves)
        n_keys += len(curves) * sum(len(g.chosen) for g in gaps)
    return n_curves, n_keys
