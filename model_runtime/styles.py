"""Style vocabulary of the model (one-hot per sample; all zeros = "Auto").

dataset-2 of the training data has 7 styles; dataset-1 has 15, seven of which
are mapped onto dataset-2's names (``DATASET1_ALIASES``); the rest are added.
"""
from __future__ import annotations

import numpy as np

AUTO = "AUTO"

STYLES: tuple[str, ...] = (
    "normal", "active", "elderly", "exhausted", "feminine", "masculine", "youthful",
    "happy", "sad", "angry", "proud", "not-confident", "musical", "giant", "chimpira",
)

DATASET1_ALIASES = {
    "masculinity": "masculine",
    "old": "elderly",
    "tired": "exhausted",
    "childish": "youthful",
}


def canonical_style(label: str) -> str:
    """Dataset style label (either part) -> a name in :data:`STYLES`."""
    name = DATASET1_ALIASES.get(label, label)
    if name not in STYLES:
        raise KeyError(f"unknown style label {label!r}")
    return name


def style_vector(style: str | None, styles: tuple[str, ...] = STYLES) -> np.ndarray:
    """"AUTO"/None -> zeros; a style name -> one-hot (S,) float32."""
    v = np.zeros(len(styles), dtype=np.float32)
    if style is None or style.upper() == AUTO:
        return v
    if style not in styles:
        raise KeyError(style)
    v[styles.index(style)] = 1.0
    return v
