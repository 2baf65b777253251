"""Fixtures of the add-on tests: the add-on registered from the repository, a real tiny ONNX model.

Quality tests are marked ``@pytest.mark.needs_model`` and take the ``quality_model`` fixture: the
shipped model (``phasebetween_addon/models/phasebetween.onnx``); they FAIL saying so when it is
missing. ``PHASEBETWEEN_TEST_MODEL=tiny`` (or a model path) runs them on another model, to check that
they execute (the tiny model has learnt nothing: their quality assertions are expected to fail on it).
"""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
MODEL_ENV = "PHASEBETWEEN_TEST_MODEL"


def pytest_configure(config):
    config.addinivalue_line("markers", "needs_model: needs the trained (shipped) model; fails if it is missing")


def _python_with_onnx() -> str | None:
    """An interpreter that can run tools/make_tiny_model.py (needs the onnx package)."""
    try:
        import onnx  # noqa: F401

        return sys.executable
    except ImportError:
        dev = REPO / ".venv" / ("Scripts/python.exe" if os.name == "nt" else "bin/python")
        return str(dev) if dev.exists() else None


@pytest.fixture(scope="session")
def tiny_model(tmp_path_factory) -> str:
    """A real ONNX model with the real layouts and random weights (tools/make_tiny_model.py)."""
    python = _python_with_onnx()
    if python is None:
        pytest.fail("making the tiny model needs the onnx package: run `python3.11 tools/setup.py`")
    out = tmp_path_factory.mktemp("model") / "tiny.onnx"
    subprocess.run([python, str(REPO / "tools" / "make_tiny_model.py"), "--out", str(out)], check=True,
                   capture_output=True)
    return str(out)


@pytest.fixture(scope="session")
def addon():
    """phasebetween_addon registered as a package of the repository (unregistered at the end: 4.5 exit hang)."""
    import bpy

    import phasebetween_addon

    phasebetween_addon.register()
    yield phasebetween_addon
    phasebetween_addon.unregister()
    assert not hasattr(bpy.types.Object, "phasebetween")


@pytest.fixture()
def model(addon, tiny_model):
    """The cached Inbetweener the operator will use for ``model_path=tiny_model``."""
    from phasebetween_addon import runtime_bridge

    runtime_bridge.forget_model()
    yield runtime_bridge.load_inbetweener(tiny_model)
    runtime_bridge.forget_model()


def build_zip(model: str, out: Path, stage: Path) -> Path:
    """tools/build_addon.py for linux-x64 with ``model`` (wheels cached in build/wheels/)."""
    proc = subprocess.run([sys.executable, str(REPO / "tools" / "build_addon.py"), "--platform", "linux-x64",
                           "--model", model, "--out", str(out), "--stage", str(stage)],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    (zip_path,) = out.glob("phasebetween-*-linux_x64.zip")
    return zip_path


@pytest.fixture(scope="session")
def linux_zip(tiny_model, tmp_path_factory) -> Path:
    """The linux-x64 extension zip, shipping the tiny model."""
    root = tmp_path_factory.mktemp("build")
    return build_zip(tiny_model, root / "dist", root / "stage")


@pytest.fixture()
def quality_model(addon, tiny_model) -> str:
    """Model file for quality tests: the shipped one unless PHASEBETWEEN_TEST_MODEL says otherwise."""
    from phasebetween_addon import runtime_bridge

    choice = os.environ.get(MODEL_ENV, "")
    if choice == "tiny":
        path = Path(tiny_model)
    else:
        path = Path(choice) if choice else Path(runtime_bridge.runtime_module("session").default_model_path())
    if not path.is_file():
        pytest.fail(f"needs_model: the trained model is missing at {path}. Train and export it (training/), "
                    f"or set {MODEL_ENV}=tiny (or a model path) to only check that this test runs.", pytrace=False)
    runtime_bridge.forget_model()
    yield str(path)
    runtime_bridge.forget_model()


@pytest.fixture(autouse=True)
def _needs_model_guard(request):
    if request.node.get_closest_marker("needs_model") is not None and "quality_model" not in request.fixturenames:
        pytest.fail("a test marked needs_model must use the `quality_model` fixture", pytrace=False)
