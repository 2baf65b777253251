"""Damaged copies of a real model file for the refusal tests (no onnx package needed)."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from model_runtime import integrity

HEADER = 256
"""Bytes at the start of each initializer left alone (its name and shape), so the file still parses."""


def bit_flipped_copy(src, dst, n_bytes: int = 4000, seed: int = 0, keep_hash: bool = True) -> Path:
    """``src`` with one random bit flipped in each of ``n_bytes`` random bytes of its weights, written to ``dst``.

    keep_hash False also removes its weights hash (a user-chosen model without one).
    """
    data = bytearray(Path(src).read_bytes())
    inside = np.concatenate([np.arange(a + HEADER, b) for a, b in integrity.initializer_spans(data)
                             if b - a > 4 * HEADER])
    rng = np.random.default_rng(seed)
    for i, bit in zip(rng.choice(inside, n_bytes, replace=False), rng.integers(0, 8, n_bytes), strict=False):
        data[int(i)] ^= 1 << int(bit)
    out = bytes(data) if keep_hash else integrity.with_metadata(bytes(data), integrity.KEY_WEIGHTS_SHA256, None)
    Path(dst).write_bytes(out)
    return Path(dst)
