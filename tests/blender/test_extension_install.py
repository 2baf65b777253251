"""The built linux-x64 zip installs into a fresh Blender (bpy module) and in-betweens with its bundled onnxruntime."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

HERE = Path(__file__).resolve().parent
FIXTURE = HERE.parent / "fixtures" / "walk.bvh"
BPY_DEPENDENCIES = ("bpy", "numpy", "numpy.libs", "requests", "urllib3", "idna", "certifi", "charset_normalizer",
                    "zstandard")
"""What the bpy module imports; onnxruntime deliberately not among them."""


def site_without_onnxruntime(tmp_path: Path) -> Path:
    """A site folder linking only bpy and what it needs, so the extension's own wheels must provide onnxruntime."""
    import numpy

    site_packages = Path(numpy.__file__).resolve().parents[1]  # bpy.__file__ points into bpy's own scripts
    site = tmp_path / "site"
    site.mkdir()
    for name in BPY_DEPENDENCIES:
        if (site_packages / name).exists():
            (site / name).symlink_to(site_packages / name)
    return site


@pytest.mark.allow_skip(reason="only the linux-x64 zip is built and installed by the tests")
@pytest.mark.skipif(sys.platform != "linux", reason="the test installs the linux-x64 zip")
def test_install_enable_and_inbetween_in_a_fresh_session(linux_zip, tmp_path):
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "user"),
               PYTHONPATH=str(site_without_onnxruntime(tmp_path)))
    proc = subprocess.run([sys.executable, "-S", str(HERE / "extension_smoke.py"), "--", str(linux_zip), str(FIXTURE)],
                          capture_output=True, text=True, timeout=300, env=env, cwd=tmp_path)
    out = proc.stdout
    assert proc.returncode == 0, out + proc.stderr[-3000:]
    assert "onnxruntime importable before install: False" in out
    assert "enabled: True" in out
    assert f"onnxruntime from: {tmp_path / 'user' / 'extensions'}" in out
    assert "result: {'FINISHED'} hips keys: 41" in out
    assert "threads default: 1" in out                  # one onnxruntime thread unless the user asks for more
    assert "session threads: 2" in out                  # ... and the preference reaches the session
    assert "bake command: 0 model: True threads: 3" in out   # the bake command honours both preferences
    # the add-on's static imports take the runtime vendored inside the extension, never a top-level one
    assert "runtime module: bl_ext.user_default.phasebetween.model_runtime.retarget " \
           "top-level model_runtime loaded: False" in out
