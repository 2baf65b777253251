"""BVH reading and writing (numpy only).

The reader accepts any joint order and any channel order per joint (position
and rotation channels in any combination); End Sites are skipped.  Rotations
are returned as w-first quaternions composed in the channel order written in
the file (intrinsic: R = R_c0 @ R_c1 @ R_c2).
"""
from __future__ import annotations

import dataclasses
import os

import numpy as np

from model_runtime import quat


@dataclasses.dataclass
class Bvh:
    names: list[str]
    parents: list[int]              # -1 for the root
    offsets: np.ndarray             # (J, 3) file units, parent-local rest offsets
    channels: list[list[str]]       # per joint, e.g. ["Xposition", ..., "Zrotation", ...]
    local_pos: np.ndarray           # (F, J, 3) file units: position channels, or the offset where absent
    local_rot: np.ndarray           # (F, J, 4) parent-local rotations, w-first
    frame_time: float               # seconds

    @property
    def n_frames(self) -> int:
        return self.local_rot.shape[0]

    @property
    def fps(self) -> float:
        return 1.0 / self.frame_time

    def world(self) -> tuple[np.ndarray, np.ndarray]:
        """FK over all joints with their own position channels -> world pos (F,J,3), rot (F,J,4)."""
        F, Jn = self.local_rot.shape[:2]
        wp = np.zeros((F, Jn, 3))
        wr = np.zeros((F, Jn, 4))
        for j, p in enumerate(self.parents):
            if p < 0:
                wp[:, j] = self.local_pos[:, j]
                wr[:, j] = self.local_rot[:, j]
            else:
                wp[:, j] = wp[:, p] + quat.rotate(wr[:, p], self.local_pos[:, j])
                wr[:, j] = quat.mul(wr[:, p], self.local_rot[:, j])
        return wp, wr


class BvhError(ValueError):
    pass


def _tokens(text: str):
    for line_no, line in enumerate(text.splitlines(), 1):
        for tok in line.split():
            yield line_no, tok


def read_bvh(path: str | os.PathLike) -> Bvh:
    """Parse a BVH file. Raises BvhError with the line number on malformed input."""
    with open(path, "r", encoding="utf-8", errors="replace") as fh:
        text = fh.read()
    head, sep, motion = text.partition("MOTION")
    if not sep:
        raise BvhError(f"{path}: no MOTION section")
    names, parents, offsets, channels = [], [], [], []
    stack: list[int] = []
    toks = list(_tokens(head))
    i = 0
    in_end = 0

    def take(n=1):
        nonlocal i
        if i + n > len(toks):
            raise BvhError(f"{path}: unexpected end of HIERARCHY")
        out = toks[i:i + n]
        i += n
        return out

    last = -1
    while i < len(toks):
        ln, tok = take()[0]
        up = tok.upper()
        if up == "HIERARCHY":
            continue
        if up in ("ROOT", "JOINT"):
            name = take()[0][1]
            names.append(name)
            parents.append(stack[-1] if stack else -1)
            offsets.append([0.0, 0.0, 0.0])
            channels.append([])
            last = len(names) - 1
        elif up == "END":
            take()  # "Site"
            in_end += 1
            last = -2
        elif tok == "{":
            stack.append(last if last != -2 else -2)
        elif tok == "}":
            if not stack:
                raise BvhError(f"{path}:{ln}: unbalanced braces")
            stack.pop()
            # the enclosing joint becomes 'last' again for a following OFFSET (never happens in valid files)
        elif up == "OFFSET":
            vals = [float(t) for _, t in take(3)]
            if stack and stack[-1] >= 0:
                offsets[stack[-1]] = vals
        elif up == "CHANNELS":
            n = int(take()[0][1])
            chans = [t for _, t in take(n)]
            if not stack or stack[-1] < 0:
                raise BvhError(f"{path}:{ln}: CHANNELS outside a joint")
            channels[stack[-1]] = chans
        else:
            raise BvhError(f"{path}:{ln}: unexpected token {tok!r}")
    # -2 markers (End Site) never enter names; fix parents referencing them (cannot happen)
    lines = motion.strip().splitlines()
    if len(lines) < 2:
        raise BvhError(f"{path}: MOTION section too short")
    try:
        n_frames = int(lines[0].split(":")[1])
        frame_time = float(lines[1].split(":")[1])
    except (IndexError, ValueError) as exc:
        raise BvhError(f"{path}: bad Frames/Frame Time lines") from exc
    n_ch = sum(len(c) for c in channels)
    data = np.array(" ".join(lines[2:2 + n_frames]).split(), dtype=np.float64)
    if data.size != n_frames * n_ch:
        raise BvhError(f"{path}: expected {n_frames} x {n_ch} motion values, found {data.size}")
    data = data.reshape(n_frames, n_ch)
    Jn = len(names)
    offsets = np.array(offsets, dtype=np.float64).reshape(Jn, 3)
    local_pos = np.broadcast_to(offsets, (n_frames, Jn, 3)).copy()
    local_rot = quat.identity((n_frames, Jn))
    col = 0
    for j, chans in enumerate(channels):
        rot_order, rot_cols = "", []
        for c in chans:
            cu = c.upper()
            if cu.endswith("POSITION"):
                local_pos[:, j, "XYZ".index(cu[0])] = data[:, col]
            elif cu.endswith("ROTATION"):
                rot_order += cu[0]
                rot_cols.append(col)
            else:
                raise BvhError(f"{path}: unknown channel {c!r}")
            col += 1
        if rot_order:
            q = quat.identity((n_frames,))
            axes = {"X": np.array([1.0, 0, 0]), "Y": np.array([0, 1.0, 0]), "Z": np.array([0, 0, 1.0])}
            for ax, cc in zip(rot_order, rot_cols, strict=False):
                q = quat.mul(q, quat.from_axis_angle(axes[ax], np.radians(data[:, cc])))
            local_rot[:, j] = q
    return Bvh(names, parents, offsets, channels, local_pos, local_rot, frame_time)


def write_bvh(path, names, parents, offsets, local_rot, root_pos, frame_time=1 / 30, order="ZXY",
              decimals=6) -> None:
    """Write a BVH with position channels on the root and ``order`` rotation channels everywhere.

    offsets (J,3) and root_pos (F,3) in the file's units; local_rot (F,J,4).
    """
    J = len(names)
    children = {j: [c for c in range(J) if parents[c] == j] for j in range(J)}
    rot_ch = " ".join(f"{a}rotation" for a in order)
    out = ["HIERARCHY"]

    def emit(j, depth):
        ind = "\t" * depth
        kind = "ROOT" if parents[j] < 0 else "JOINT"
        out.append(f"{ind}{kind} {names[j]}")
        out.append(f"{ind}{{")
        o = offsets[j]
        out.append(f"{ind}\tOFFSET {o[0]:.{decimals}f} {o[1]:.{decimals}f} {o[2]:.{decimals}f}")
        if parents[j] < 0:
            out.append(f"{ind}\tCHANNELS 6 Xposition Yposition Zposition {rot_ch}")
        else:
            out.append(f"{ind}\tCHANNELS 3 {rot_ch}")
        if children[j]:
            for c in children[j]:
                emit(c, depth + 1)
        else:
            out.append(f"{ind}\tEnd Site")
            out.append(f"{ind}\t{{")
            out.append(f"{ind}\t\tOFFSET 0.0 0.0 0.0")
            out.append(f"{ind}\t}}")
        out.append(f"{ind}}}")

    for r in [j for j in range(J) if parents[j] < 0]:
        emit(r, 0)
    F = local_rot.shape[0]
    eul = quat.to_euler(quat.normalize(local_rot), order)  # (F, J, 3)
    out += ["MOTION", f"Frames: {F}", f"Frame Time: {frame_time:.7f}"]
    fmt = f"%.{decimals}f"
    rows = np.concatenate([root_pos.reshape(F, 3), eul.reshape(F, -1)], axis=1)
    for row in rows:
        out.append(" ".join(fmt % v for v in row))
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("\n".join(out) + "\n")
