"""Whole-take gaps: gaps of N generated frames cut from every take, whatever its length, with content labels.

A gap of transition length ``N`` has its start key at take frame ``s`` and its target key at
``s + N + 1``; the N frames strictly inside are what a method generates (the gap is N + 1 frames,
(N + 1)/30 s, like the windows of :mod:`.data`). Start keys sit ``FIRST_KEY = 3`` frames into the
take and then every ``STRIDE = 40`` frames while the target key is inside the take:
``s = 3, 43, 83, ...`` with ``s + N + 1 <= F - 1``. Unlike the LaFAN1 windows no context is
needed around the gap, so short takes (fast runs, dashes) count too. Methods start cold (only the
two keys).

Content groups: the take's content label (the dataset's json + cfg/) folded into
``walk, run, dash, walk-back, walk-side, turns, gestures``.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from model_runtime.skeleton import SKELETON
from training.data_access import take_label

from .data import Take, pick_evenly

FIRST_KEY = 3
STRIDE = 40
LENGTHS = (30, 60)
GROUPS = ("walk", "run", "dash", "walk-back", "walk-side", "turns", "gestures")
_GROUP_OF = {"walk": "walk", "run": "run", "dash": "dash", "walk-back": "walk-back",
             "walk-left": "walk-side", "walk-right": "walk-side",
             "walk-turn-left": "turns", "walk-turn-right": "turns"}
UNLABELLED = "unlabelled"


def content_group(content: str) -> str:
    """A content label -> its group; every in-place content (waves, raised hands, bows, actions) is 'gestures'."""
    if not content:
        return UNLABELLED
    return _GROUP_OF.get(content, "gestures")


def content_label(bvh_path: str | Path) -> str:
    """The take's content label from its sibling ``.json`` and ``cfg/content_label.txt`` ('' if there is none)."""
    return take_label(bvh_path, "content")


def gap_starts(n_frames: int, n: int) -> list[int]:
    """Start keys of the gaps of transition length ``n`` in a take of ``n_frames``: 3, 43, ... while they fit."""
    return list(range(FIRST_KEY, n_frames - n - 1, STRIDE))


@dataclasses.dataclass(frozen=True, eq=False)
class Gaps:
    """All gaps of one transition length ``n`` (S gaps of T = n + 2 frames, both keys included).

    local_rot (S, T, J, 4), hips_pos (S, T, 3) metres; take (S,) index into the take list, start (S,)
    start-key frame in the take; groups (S,) content groups; labels: "take@start key" per gap.
    The method interface of :mod:`.methods`: start_key = 0, target = n + 1, transition = 1..n.
    """

    n: int
    local_rot: np.ndarray
    hips_pos: np.ndarray
    take: np.ndarray
    start: np.ndarray
    groups: tuple[str, ...]
    labels: tuple[str, ...]
    start_key = 0

    def __len__(self) -> int:
        return len(self.take)

    @property
    def target(self) -> int:
        return self.n + 1

    @property
    def transition(self) -> slice:
        return slice(1, self.n + 1)


def cut_gaps(takes: list[Take], n: int, groups: list[str] | None = None, limit: int | None = None) -> Gaps:
    """The gaps of transition length ``n`` over all takes; groups: per take (default unlabelled);
    ``limit``: at most that many gaps, evenly picked."""
    groups = groups if groups is not None else [UNLABELLED] * len(takes)
    pairs = [(i, s) for i, t in enumerate(takes) for s in gap_starts(t.n_frames, n)]
    pairs = [pairs[k] for k in pick_evenly(len(pairs), limit)]
    T = n + 2
    if pairs:
        lr = np.stack([takes[i].local_rot[s:s + T] for i, s in pairs])
        hp = np.stack([takes[i].hips_pos[s:s + T] for i, s in pairs])
    else:
        lr, hp = np.zeros((0, T, SKELETON.n_joints, 4)), np.zeros((0, T, 3))
    return Gaps(n, lr, hp, np.array([i for i, _ in pairs], dtype=int), np.array([s for _, s in pairs], dtype=int),
                tuple(groups[i] for i, _ in pairs), tuple(f"{takes[i].name}@{s}" for i, s in pairs))


def take_groups(folder: str | Path, takes: list[Take]) -> list[str]:
    """Content group of each take loaded from ``folder`` by :func:`.data.load_takes` (named by path, no suffix)."""
    folder = Path(folder)
    out = []
    for t in takes:
        stem = folder / t.name
        path = next((p for p in (stem.with_suffix(".bvh"), stem.with_suffix(".BVH")) if p.is_file()), stem)
        out.append(content_group(content_label(path)))
    return out
