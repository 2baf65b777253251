"""Rules shared by every test tier.

- ``PHASEBETWEEN_BLOCK_IMPORTS=bpy,torch`` (set by tools/run_tests.py for the
  runtime tier) makes those modules unimportable for the whole session.
- A skipped test fails the run, so a missing dependency can never pass as a
  skip. Mark a test ``@pytest.mark.allow_skip(reason=...)`` where a skip is
  legitimate; ``PHASEBETWEEN_ALLOW_SKIPS=1`` relaxes this for a local run.
- Blender runs with ``BLENDER_USER_RESOURCES`` pointing at a temporary folder
  (unless already set), so tests never touch the user's config or extensions.
- bpy 4.5 can hang at interpreter exit (registered classes, timers, handlers):
  after the summary, a 4.5 session ends with ``os._exit(status)``.
- Every tier tests with one tiny model, ``tiny_model_path`` (``tiny_model``: the
  same file as a string, as bpy properties take it), made once per session by
  ``tools/make_tiny_model.py``.
"""
from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

_TESTS = Path(__file__).resolve().parent
_REPO = _TESTS.parent


def _load_blocker():
    spec = importlib.util.spec_from_file_location("_phasebetween_import_blocker", _TESTS / "import_blocker.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


if os.environ.get("PHASEBETWEEN_BLOCK_IMPORTS"):
    _load_blocker().install(os.environ["PHASEBETWEEN_BLOCK_IMPORTS"].split(","))

_blender_user_dir: str | None = None
if "bpy" not in sys.modules and "BLENDER_USER_RESOURCES" not in os.environ:
    _blender_user_dir = tempfile.mkdtemp(prefix="phasebetween-blender-user-")
    os.environ["BLENDER_USER_RESOURCES"] = _blender_user_dir

_bad_skips: list[tuple[str, str]] = []
_exit_status = 0


def _note_skip(report) -> None:
    if report.skipped and not hasattr(report, "wasxfail") and "allow_skip" not in getattr(report, "keywords", {}):
        reason = report.longrepr[2] if isinstance(report.longrepr, tuple) else str(report.longrepr)
        _bad_skips.append((report.nodeid or "<collection>", reason))


def pytest_runtest_logreport(report):
    _note_skip(report)


def pytest_collectreport(report):
    _note_skip(report)


@pytest.hookimpl(trylast=True)
def pytest_sessionfinish(session, exitstatus):
    global _exit_status
    if _bad_skips and not os.environ.get("PHASEBETWEEN_ALLOW_SKIPS") and session.exitstatus == 0:
        session.exitstatus = pytest.ExitCode.TESTS_FAILED
    _exit_status = int(session.exitstatus)


def pytest_terminal_summary(terminalreporter):
    if not _bad_skips:
        return
    allowed = bool(os.environ.get("PHASEBETWEEN_ALLOW_SKIPS"))
    tr = terminalreporter
    tr.section("skipped tests " + ("(allowed by PHASEBETWEEN_ALLOW_SKIPS)" if allowed else "fail this run"))
    for nodeid, reason in _bad_skips:
        tr.line(f"SKIPPED {nodeid}: {reason}")
    if not allowed:
        tr.line("A skip usually hides a missing dependency: run `python3.11 tools/dev_env.py`, fix the test, "
                "or mark it @pytest.mark.allow_skip(reason=...).")


def pytest_unconfigure(config):
    if _blender_user_dir:
        shutil.rmtree(_blender_user_dir, ignore_errors=True)
    bpy = sys.modules.get("bpy")
    if bpy is not None and getattr(getattr(bpy, "app", None), "version", (5, 0, 0)) < (5, 0, 0):
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(_exit_status)


def _python_with_onnx() -> str | None:
    """An interpreter that can run tools/make_tiny_model.py (it needs onnx): this one, else the dev venv's."""
    if importlib.util.find_spec("onnx") is not None:
        return sys.executable
    dev = _REPO / ".venv" / ("Scripts/python.exe" if os.name == "nt" else "bin/python")
    return str(dev) if dev.exists() else None


@pytest.fixture(scope="session")
def tiny_model_path(tmp_path_factory) -> Path:
    """A real ONNX model with the real layouts and contract and random weights (tools/make_tiny_model.py defaults:
    hidden 32, 4 experts, seed 0); it has learnt nothing."""
    python = _python_with_onnx()
    if python is None:
        pytest.fail("making the tiny model needs the onnx package: run `python3.11 tools/dev_env.py`")
    out = tmp_path_factory.mktemp("models") / "tiny.onnx"
    proc = subprocess.run([python, str(_REPO / "tools" / "make_tiny_model.py"), "--out", str(out)],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return out


@pytest.fixture(scope="session")
def tiny_model(tiny_model_path) -> str:
    """The tiny model's path as a string."""
    return str(tiny_model_path)
