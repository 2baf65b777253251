"""Checks of the bake command's arguments that must pass before any work (opening files, loading the model)."""
from __future__ import annotations

import os
import tempfile

from .runtime_bridge import PhaseBetweenError


def check_output(path: str) -> str:
    """The absolute output path, or PhaseBetweenError when a .blend cannot be written there.

    Its folder may be missing (it is created at the end) but the nearest existing folder above it
    must be a writable folder; this is tried by creating and removing a file there.
    """
    out = os.path.abspath(path)
    if os.path.isdir(out):
        raise PhaseBetweenError(f"--output {path} is a folder: give a file name, "
                                f"e.g. {os.path.join(path, 'baked.blend')}.")
    folder = os.path.dirname(out)
    while not os.path.exists(folder):
        folder = os.path.dirname(folder)
    if not os.path.isdir(folder):
        raise PhaseBetweenError(f"--output {path} cannot be written: {folder} is a file, not a folder. "
                                "Choose another output path.")
    try:
        with tempfile.NamedTemporaryFile(dir=folder, prefix=".phasebetween-write-test-"):
            pass
    except OSError as e:
        raise PhaseBetweenError(f"--output {path} cannot be written: the folder {folder} is not writable "
                                f"({e.strerror or e}). Choose another output path.") from None
    return out
