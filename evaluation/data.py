"""Takes on the training skeleton and the LaFAN1-style test windows cut from them.

A window for transition length ``N`` holds ``N + 20`` frames of a take (the LaFAN1 benchmark rule):
frames ``0..9`` are the context (``9`` is the start key), ``10..9+N`` the transition
(what a method generates: the frames strictly inside the gap), ``10+N`` the target key,
and the rest the future context. Windows start every ``STRIDE = 40`` frames, at
``s = 0, 40, 80, ...`` while ``s + N + 20 < F`` (LaFAN1's ``range(0, F - window, 40)``),
so a take of ``F`` frames gives ``max(0, ceil((F - N - 20) / 40))`` windows.

Arrays are canonical: local_rot (..., J, 4) parent-local w-first rotations of
``SKELETON``, hips_pos (..., 3) metres, internal frame (Y up).
"""
from __future__ import annotations

import dataclasses
import math
import os
from pathlib import Path

import numpy as np

from model_runtime import quat
from model_runtime.skeleton import FPS, HIPS, SKELETON, TOE_JOINTS
from training import bvh

from . import metrics

CONTEXT = 10   # frames before the transition; the last one is the start key
FUTURE = 10    # frames from the target key on
STRIDE = 40
START_KEY = CONTEXT - 1
SKELETON_TOLERANCE_M = 0.01   # FK of our rest offsets must reproduce the file's joints this well
BVH_SCALE = 0.01              # the training takes are in centimetres


class DataError(ValueError):
    """A take cannot be evaluated (wrong skeleton, frame rate, unreadable file)."""


@dataclasses.dataclass(frozen=True, eq=False)
class Take:
    """One take: name (path below the data folder, no suffix), local_rot (F, J, 4), hips_pos (F, 3) m.

    floor: the lowest toe height of the take (m), the ground for foot skate of every window.
    """

    name: str
    local_rot: np.ndarray
    hips_pos: np.ndarray
    floor: float

    @property
    def n_frames(self) -> int:
        return len(self.local_rot)


def find_bvh_files(folder: str | os.PathLike) -> list[Path]:
    """Every ``*.bvh`` (any case) below ``folder``, subfolders included, sorted."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DataError(f"{folder} is not a folder; give a folder of BVH takes")
    return sorted(p for p in folder.rglob("*") if p.is_file() and p.suffix.lower() == ".bvh")


def take_from_bvh(path: str | os.PathLike, name: str | None = None, scale: float = BVH_SCALE) -> Take:
    """Read one BVH take on the training skeleton (extra joints allowed, 30 fps, ``scale`` -> metres)."""
    path = Path(path)
    try:
        b = bvh.read_bvh(path)
    except (OSError, ValueError) as e:
        raise DataError(f"{path}: cannot read it as BVH ({e})") from None
    missing = [n for n in SKELETON.names if n not in b.names]
    if missing:
        raise DataError(f"{path}: lacks joints {missing} of the training skeleton; "
                        "the evaluation needs takes on that skeleton (retarget them first)")
    if abs(b.fps - FPS) > 1e-3:
        raise DataError(f"{path}: {b.fps:.3f} fps; the evaluation needs {FPS} fps takes (resample them first)")
    wp, wr = b.world()
    idx = [b.names.index(n) for n in SKELETON.names]
    wp, wr = wp[:, idx] * scale, quat.normalize(wr[:, idx])
    local = quat.unroll(quat.ik_local(wr, SKELETON.parents), axis=0)
    hips = wp[:, HIPS]
    fk_pos, _ = quat.fk(local, hips, SKELETON.offsets, SKELETON.parents)
    err = float(np.max(np.abs(fk_pos - wp))) if len(wp) else 0.0
    if err > SKELETON_TOLERANCE_M:
        raise DataError(f"{path}: its bone lengths differ from the training skeleton's (joints off by up to "
                        f"{100 * err:.1f} cm); the evaluation needs takes on the training skeleton")
    floor = float(np.min(fk_pos[:, list(TOE_JOINTS), 1])) if len(wp) else 0.0
    return Take(name or path.stem, local, hips, floor)


def load_takes(folder: str | os.PathLike, names: set[str] | None = None) -> list[Take]:
    """Every BVH take below ``folder`` (named by its path below it, without ``.bvh``).

    names: keep only files whose stem is in this set (e.g. the validation split).
    """
    folder = Path(folder)
    files = find_bvh_files(folder)
    if names is not None:
        files = [p for p in files if p.stem in names]
    if not files:
        raise DataError(f"no BVH takes found below {folder}" + (" with the requested names" if names else ""))
    return [take_from_bvh(p, p.relative_to(folder).with_suffix("").as_posix()) for p in files]


def window_length(n: int) -> int:
    return n + CONTEXT + FUTURE


def window_starts(n_frames: int, n: int) -> list[int]:
    """First frames of the windows of transition length ``n`` in a take of ``n_frames``."""
    return metrics.window_starts(n_frames, window_length(n), STRIDE)


def count_windows(n_frames: int, n: int) -> int:
    """max(0, ceil((F - N - 20) / 40)): the closed form of ``len(window_starts(F, N))``."""
    return max(0, math.ceil((n_frames - window_length(n)) / STRIDE))


@dataclasses.dataclass(frozen=True, eq=False)
class Windows:
    """All windows of one transition length ``n`` (S windows of T = n + 20 frames).

    local_rot (S, T, J, 4), hips_pos (S, T, 3), floor (S,) metres; take (S,) index into the take
    list, start (S,) first frame in the take; labels: "take@frame" per window.
    """

    n: int
    local_rot: np.ndarray
    hips_pos: np.ndarray
    floor: np.ndarray
    take: np.ndarray
    start: np.ndarray
    labels: tuple[str, ...]

    start_key = START_KEY

    def __len__(self) -> int:
        return len(self.take)

    @property
    def transition(self) -> slice:
        """Frames strictly inside the gap: 10 .. 9 + n."""
        return slice(CONTEXT, CONTEXT + self.n)

    @property
    def target(self) -> int:
        return CONTEXT + self.n

    def with_transition(self, local_rot: np.ndarray, hips_pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The full windows with frames 10..9+n replaced by a method's (S, n, J, 4), (S, n, 3)."""
        lr, hp = self.local_rot.copy(), self.hips_pos.copy()
        lr[:, self.transition], hp[:, self.transition] = local_rot, hips_pos
        return lr, hp


def pick_evenly(count: int, limit: int | None) -> np.ndarray:
    """Indices of at most ``limit`` of ``count`` items, evenly spread and deterministic."""
    if limit is None or limit >= count:
        return np.arange(count)
    return np.unique(np.linspace(0, count - 1, max(int(limit), 1)).round().astype(int))


def make_windows(takes: list[Take], n: int, limit: int | None = None) -> Windows:
    """The windows of transition length ``n`` over all takes; ``limit``: at most that many, evenly picked."""
    if n < 1:
        raise DataError(f"transition lengths must be at least 1 frame, got {n}")
    pairs = [(i, s) for i, t in enumerate(takes) for s in window_starts(t.n_frames, n)]
    pairs = [pairs[k] for k in pick_evenly(len(pairs), limit)]
    T = window_length(n)
    if pairs:
        lr = np.stack([takes[i].local_rot[s:s + T] for i, s in pairs])
        hp = np.stack([takes[i].hips_pos[s:s + T] for i, s in pairs])
    else:
        lr, hp = np.zeros((0, T, SKELETON.n_joints, 4)), np.zeros((0, T, 3))
    ti = np.array([i for i, _ in pairs], dtype=int)
    st = np.array([s for _, s in pairs], dtype=int)
    floor = np.array([takes[i].floor for i, _ in pairs], dtype=np.float64)
    labels = tuple(f"{takes[i].name}@{s}" for i, s in pairs)
    return Windows(n, lr, hp, floor, ti, st, labels)
