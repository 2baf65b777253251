"""Make named top-level modules unimportable, to prove a tier does not depend on them.

Standard library only; loaded by file path (tests/conftest.py, the import-wall
probe), so it works before anything else is importable.
"""
from __future__ import annotations

import importlib.abc
import sys
from collections.abc import Iterable


class ImportBlocker(importlib.abc.MetaPathFinder):
    """Meta-path finder that raises ModuleNotFoundError for ``names`` and their submodules."""

    def __init__(self, names: Iterable[str]):
        self.names = frozenset(names)

    def find_spec(self, fullname, path=None, target=None):
        if fullname.partition(".")[0] in self.names:
            raise ModuleNotFoundError(f"import of {fullname!r} is blocked in this test tier", name=fullname)
        return None


def install(names: Iterable[str]) -> ImportBlocker:
    """Put a blocker first on ``sys.meta_path``; refuse if a blocked module is already imported."""
    blocker = ImportBlocker(n.strip() for n in names if n.strip())
    already = sorted(m for m in sys.modules if m.partition(".")[0] in blocker.names)
    if already:
        raise RuntimeError(f"cannot block modules that are already imported: {', '.join(already)}")
    sys.meta_path.insert(0, blocker)
    return blocker
