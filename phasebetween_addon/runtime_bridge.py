"""The add-on's one import of the runtime, and the cached in-betweener.

Every add-on module takes the runtime's modules from here (``from .runtime_bridge import quat``). In the
built extension the runtime is vendored beside the add-on's modules as ``<extension>/model_runtime``
(tools/build_addon.py) and imported relatively, as extensions must; in the repository it is the top-level
package ``model_runtime``. Either way the same module objects serve the whole process.

onnxruntime is imported by the runtime on first use (``Inbetweener.load``), so
enabling the add-on stays fast and a broken wheel becomes a clear error.
"""
from __future__ import annotations

import os

try:  # the built extension
    from .model_runtime import errors, floor, inbetween, quat, resample, retarget, rigs, session, skeleton, styles
    from .model_runtime import path as path_fit, types as runtime_types
except ModuleNotFoundError as exc:  # the repository: only the vendored runtime may be missing
    if exc.name != f"{__package__}.model_runtime":
        raise
    from model_runtime import errors, floor, inbetween, quat, resample, retarget, rigs, session, skeleton, styles
    from model_runtime import path as path_fit, types as runtime_types

__all__ = ["errors", "floor", "inbetween", "path_fit", "quat", "resample", "retarget", "rigs", "runtime_types",
           "session", "skeleton", "styles", "PhaseBetweenError", "InputError", "GapRequest", "DEFAULT_THREADS",
           "load_inbetweener", "loaded_inbetweener", "forget_model", "model_status"]

PhaseBetweenError = errors.PhaseBetweenError
InputError = errors.InputError
GapRequest = runtime_types.GapRequest
DEFAULT_THREADS: int = session.DEFAULT_THREADS


_cache: dict = {"key": None, "model": None, "error": None}


def _model_key(path: str | None, threads: int):
    """What identifies a loaded model: the file (the shipped one for None), its version, the thread count."""
    resolved = os.path.abspath(path) if path else str(session.default_model_path())
    try:
        stat = os.stat(resolved) if resolved else None
    except OSError:
        stat = None
    return resolved, threads, (stat.st_mtime_ns, stat.st_size) if stat else None


def load_inbetweener(path: str | None = None, threads: int = DEFAULT_THREADS):
    """The runtime's ``Inbetweener`` for ``path`` (None = shipped model), cached while the file is unchanged.

    Raises the runtime's ModelError / RuntimeUnavailableError unchanged.
    """
    key = _model_key(path, threads)
    if _cache["key"] == key and _cache["model"] is not None:
        return _cache["model"]
    try:
        model = inbetween.Inbetweener.load(path, threads=threads)
    except PhaseBetweenError as exc:
        _cache.update(key=key, model=None, error=str(exc))
        raise
    _cache.update(key=key, model=model, error=None)
    return model


def loaded_inbetweener():
    """The cached in-betweener or None; never loads (safe to call while drawing)."""
    return _cache["model"]


def forget_model() -> None:
    """Drop the cached session (next use reloads the file)."""
    _cache.update(key=None, model=None, error=None)


def model_status(path: str | None = None, threads: int = DEFAULT_THREADS, load: bool = False):
    """(model, None), (None, error message), or (None, None) while this file version was not loaded yet.

    Never loads unless ``load`` (safe to call while drawing: a missing file is reported without loading);
    with ``load`` it loads at most once per file version.
    """
    key = _model_key(path, threads)
    if _cache["key"] == key:
        return _cache["model"], _cache["error"]
    if not load:
        try:
            session.require_model_file(path)
        except PhaseBetweenError as exc:
            return None, str(exc)
        return None, None
    try:
        return load_inbetweener(path, threads), None
    except PhaseBetweenError as exc:
        return None, str(exc)
