"""Typed errors of the runtime; every message says what went wrong and what to do."""
from __future__ import annotations


class PhaseBetweenError(Exception):
    """Base class of every error the runtime raises on purpose."""


class ModelError(PhaseBetweenError):
    """The model file is missing, corrupt, or was made for other features (names the differing slots)."""


class RuntimeUnavailableError(PhaseBetweenError):
    """onnxruntime cannot be imported."""


class InputError(PhaseBetweenError, ValueError):
    """A bad request: NaN/inf values, a gap too short or too long, an unknown style, wrong shapes ..."""


class InferenceError(PhaseBetweenError):
    """The model produced invalid values (NaN/inf) for a request; nothing is returned."""
