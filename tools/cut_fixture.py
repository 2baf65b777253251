"""Cut short BVH test fixtures out of training takes, byte for byte.

    python tools/cut_fixture.py                          # (re)make every fixture in FIXTURES
    python tools/cut_fixture.py TAKE START COUNT OUT     # cut any take: frames START..START+COUNT-1

The header (hierarchy, channels, ``Frame Time``) is copied unchanged; only the
``Frames:`` count is rewritten and the motion lines outside the range dropped.
Frames are 0-based. Takes are found with training.data_access, which unpacks
the training archive on first use.
"""
from __future__ import annotations

import argparse
import re
import sys
from pathlib import Path

from training.data_access import dataset_root, list_takes

REPO = Path(__file__).resolve().parents[1]

FIXTURE_DIR = REPO / "tests" / "fixtures"

FIXTURES = (
    # (file in tests/fixtures, take, first frame, frame count); all takes are in the validation split
    ("walk.bvh", "dataset-2_walk_normal_008", 30, 120),
    ("wave.bvh", "dataset-2_wave-right-hand_normal_005", 0, 120),
    ("run.bvh", "dataset-1_run_sad_001", 15, 105),
)

_FRAMES = re.compile(rb"^(Frames:\s*)(\d+)(\s*)$")


def cut(bvh: bytes, start: int, count: int) -> bytes:
    """The BVH text ``bvh`` with only frames ``start .. start+count-1`` (0-based), header unchanged."""
    lines = bvh.splitlines(keepends=True)
    try:
        i = next(k for k, ln in enumerate(lines) if ln.strip() == b"MOTION")
    except StopIteration:
        raise ValueError("not a BVH file: no MOTION line") from None
    m = _FRAMES.match(lines[i + 1])
    if not m or not lines[i + 2].lstrip().startswith(b"Frame Time:"):
        raise ValueError("malformed BVH: MOTION must be followed by 'Frames:' and 'Frame Time:' lines")
    frames = [ln for ln in lines[i + 3:] if ln.strip()]
    if int(m.group(2)) != len(frames):
        raise ValueError(f"BVH says {int(m.group(2))} frames but has {len(frames)} motion lines")
    if start < 0 or count < 1 or start + count > len(frames):
        raise ValueError(f"frames {start}..{start + count - 1} are outside the take's 0..{len(frames) - 1}")
    return b"".join([*lines[: i + 1], m.group(1) + str(count).encode() + m.group(3), lines[i + 2],
                     *frames[start:start + count]])


def cut_take(take: str, start: int, count: int, out: Path, root: Path | None = None) -> Path:
    """Write frames of training take ``take`` (file stem) to ``out``; returns ``out``."""
    takes = {t.name: t for t in list_takes(root or dataset_root())}
    if take not in takes:
        raise SystemExit(f"cut_fixture: no take named {take!r} in the training data")
    out.write_bytes(cut(takes[take].path.read_bytes(), start, count))
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="tools/cut_fixture.py", description=__doc__.split("\n")[0])
    p.add_argument("take", nargs="?", help="take name (file stem), e.g. dataset-2_walk_normal_008")
    p.add_argument("start", nargs="?", type=int, help="first frame (0-based)")
    p.add_argument("count", nargs="?", type=int, help="number of frames")
    p.add_argument("out", nargs="?", type=Path, help="output .bvh file")
    a = p.parse_args(argv)
    jobs = [(FIXTURE_DIR / f, t, s, c) for f, t, s, c in FIXTURES]
    if a.take is not None:
        if a.out is None:
            p.error("give TAKE START COUNT OUT, or no argument to remake every fixture")
        jobs = [(a.out, a.take, a.start, a.count)]
    root = dataset_root()
    for out, take, start, count in jobs:
        cut_take(take, start, count, out, root)
        print(f"{out}: {take} frames {start}-{start + count - 1} ({out.stat().st_size // 1024} KB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
