"""PhaseBetween's runtime: numpy + onnxruntime only (never bpy or torch).

The public API is imported lazily, so ``import model_runtime`` does not import onnxruntime:

    from model_runtime import Inbetweener, GapRequest
    ib = Inbetweener.load()            # raises ModelError / RuntimeUnavailableError with a message
    results = ib.fill([GapRequest(...)], fps=24)
"""
from __future__ import annotations

import importlib

_EXPORTS = {
    "Inbetweener": "inbetween",
    "GapRequest": "types",
    "GapResult": "types",
    "FillOptions": "types",
    "PhaseBetweenError": "errors",
    "ModelError": "errors",
    "RuntimeUnavailableError": "errors",
    "InputError": "errors",
    "InferenceError": "errors",
    "ModelSession": "session",
    "DEFAULT_MODEL_PATH": "session",
    "default_model_path": "session",
    "SKELETON": "skeleton",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    mod = _EXPORTS.get(name)
    if mod is None:
        raise AttributeError(f"module 'model_runtime' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{mod}", __name__), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_EXPORTS))
