"""Write evaluated windows as BVH files on the training skeleton (centimetres, Y up, 30 fps)."""
from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from model_runtime.skeleton import FPS, SKELETON
from training import bvh

from .data import Windows

CM = 100.0


def write_motion_bvh(path: str | os.PathLike, local_rot: np.ndarray, hips_pos: np.ndarray) -> None:
    """local_rot (F, J, 4), hips_pos (F, 3) metres -> a BVH with SKELETON's names, parents and offsets in cm.

    The Hips carries position channels (its world position in cm) and every joint ZXY rotations.
    """
    bvh.write_bvh(path, list(SKELETON.names), list(SKELETON.parents), SKELETON.offsets * CM,
                  np.asarray(local_rot, dtype=np.float64), np.asarray(hips_pos, dtype=np.float64) * CM,
                  frame_time=1.0 / FPS)


def window_file(folder: Path, method: str, w: Windows, s: int) -> Path:
    """``folder/<method>/N<n>/<take>_f<first frame>.bvh`` (subfolders of the take name become ``__``)."""
    take, start = w.labels[s].rsplit("@", 1)
    return folder / method / f"N{w.n:03d}" / f"{take.replace('/', '__')}_f{int(start):05d}.bvh"


def dump_windows(folder: str | os.PathLike, method: str, w: Windows, pred_rot: np.ndarray,
                 pred_hips: np.ndarray) -> list[Path]:
    """Every window (all n + 20 frames; the transition replaced by the method's) as one BVH file."""
    lr, hp = w.with_transition(pred_rot, pred_hips)
    paths = []
    for s in range(len(w)):
        path = window_file(Path(folder), method, w, s)
        path.parent.mkdir(parents=True, exist_ok=True)
        write_motion_bvh(path, lr[s], hp[s])
        paths.append(path)
    return paths
