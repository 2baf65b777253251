"""Run the Blender test tier inside a real Blender (or under the bpy module).

    blender -b --factory-startup --python tests/blender/run_in_blender.py [-- PYTEST ARGS]
    .venv/bin/python tests/blender/run_in_blender.py [-- PYTEST ARGS]

Runs pytest on tests/blender in this Blender's own Python and exits with
pytest's status, non-zero on any failure. The process always ends with
``os._exit(status)`` after flushing output: a Blender binary otherwise ignores
the status of a ``--python`` script, and bpy 4.5 can hang at exit.

A Blender binary's Python has no pytest. If it cannot import one, the driver
borrows pytest (and only pytest and its own dependencies) from a repository
venv made for the same Python version by ``python3.11 tools/dev_env.py``; it is
looked up after Blender's own modules, so Blender's numpy stays in use.
Set ``BLENDER_USER_RESOURCES`` to an empty folder to keep the run off your
Blender configuration.
"""
from __future__ import annotations

import importlib.machinery
import os
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
PYTEST_DISTRIBUTION = ("pytest", "_pytest", "pluggy", "iniconfig", "packaging", "pygments", "py")
"""Top-level modules of pytest 9 and its dependencies: all that is borrowed from a venv."""


def script_argv(argv: list[str]) -> list[str]:
    return argv[argv.index("--") + 1:] if "--" in argv else []


def venv_site_packages() -> list[Path]:
    """site-packages folders of the repository's venvs built for this Python version."""
    ver = f"python{sys.version_info[0]}.{sys.version_info[1]}"
    found = []
    for venv in sorted(REPO.glob(".venv*")):
        for sp in (venv / "lib" / ver / "site-packages", venv / "Lib" / "site-packages"):
            cfg = venv / "pyvenv.cfg"
            same_python = cfg.exists() and f"version = {sys.version_info[0]}.{sys.version_info[1]}." in cfg.read_text()
            if (sp / "pytest").is_dir() and same_python:
                found.append(sp)
    return found


class _BorrowPytest:
    """Meta-path finder that resolves only pytest's modules, from a venv's site-packages, as a last resort."""

    def __init__(self, site_packages: Path):
        self.path = [str(site_packages)]

    def find_spec(self, fullname, path=None, target=None):
        if path is None and fullname in PYTEST_DISTRIBUTION:
            return importlib.machinery.PathFinder.find_spec(fullname, self.path)
        return None


def ensure_pytest() -> None:
    try:
        import pytest  # noqa: F401
        return
    except ImportError:
        pass
    candidates = venv_site_packages()
    if not candidates:
        raise SystemExit(
            "run_in_blender: this Blender's Python has no pytest and no repository venv for Python "
            f"{sys.version_info[0]}.{sys.version_info[1]} has one.\n"
            "Run `python3.11 tools/dev_env.py` first, or install pytest into Blender's Python.")
    sys.meta_path.append(_BorrowPytest(candidates[0]))


def main(argv: list[str]) -> int:
    ensure_pytest()
    import pytest

    if str(REPO) not in sys.path:
        sys.path.insert(0, str(REPO))
    os.chdir(REPO)
    args = ["-c", str(REPO / "pytest.ini"), "--rootdir", str(REPO), str(REPO / "tests" / "blender"),
            *script_argv(argv)]
    return int(pytest.main(args))


if __name__ == "__main__":
    try:
        status = main(sys.argv)
    except SystemExit as e:  # our own error messages, and argparse-style exits
        if e.code is not None and not isinstance(e.code, int):
            print(e.code, file=sys.stderr)
        status = e.code if isinstance(e.code, int) else 1
    except BaseException:
        import traceback

        traceback.print_exc()
        status = 1
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(status)
