"""Fixtures of the add-on tests: the add-on enabled from the repository (the tiny model: tests/conftest.py).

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
ADDON_MODULE = "phasebetween_addon"


def pytest_configure(config):
    config.addinivalue_line("markers", "needs_model: needs the trained (shipped) model; fails if it is missing")


@pytest.fixture(scope="module")
def addon():
    """phasebetween_addon of the repository enabled as Blender enables an add-on (addon_utils: registered, listed in
    the preferences with its AddonPreferences), for one test module; disabled at its end, so a module that resets
    to factory settings (which disables add-ons, as in Blender) leaves the next one unaffected, and nothing stays
    registered at exit (4.5 hangs)."""
    import addon_utils
    import bpy

    errors = []
    module = addon_utils.enable(ADDON_MODULE, default_set=True, handle_error=errors.append)
    assert module is not None and not errors, errors
    assert bpy.context.preferences.addons[ADDON_MODULE].preferences is not None
    yield module
    addon_utils.disable(ADDON_MODULE, default_set=True, handle_error=errors.append)
    assert not errors, errors
    assert ADDON_MODULE not in bpy.context.preferences.addons
    assert not hasattr(bpy.types.Object, "phasebetween")



@pytest.fixture()
def rigify_enabled(addon):
    """Blender's bundled Rigify add-on enabled for one test."""
    import bpy

    bpy.ops.preferences.addon_enable(module="rigify")
    yield
    bpy.ops.preferences.addon_disable(module="rigify")   # its load_post handler would outlive the test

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
        path = Path(choice) if choice else Path(runtime_bridge.session.default_model_path())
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
