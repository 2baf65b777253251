"""tools/build_addon.py: what the zip holds, that it is deterministic, and what it refuses."""
from __future__ import annotations

import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest

from tests.blender.conftest import REPO, build_zip

BUILD = REPO / "tools" / "build_addon.py"


def test_zip_holds_addon_runtime_model_and_wheels(linux_zip, tiny_model):
    with zipfile.ZipFile(linux_zip) as z:
        names = set(z.namelist())
        manifest = tomllib.loads(z.read("blender_manifest.toml").decode())
        model = z.read("models/phasebetween.onnx")
    tracked = tomllib.loads((REPO / "blender_manifest.toml").read_text())
    assert manifest["id"] == tracked["id"] == "phasebetween" and manifest["version"] == tracked["version"]
    assert manifest["platforms"] == ["linux-x64"]
    wheels = [w.removeprefix("./") for w in manifest["wheels"]]
    assert set(wheels) <= names
    packages = {Path(w).name.split("-")[0] for w in wheels}
    assert packages == {"onnxruntime", "flatbuffers", "packaging", "protobuf"}  # never numpy
    assert any(w.endswith("manylinux_2_28_x86_64.whl") and "onnxruntime" in w for w in wheels)
    for module in ("__init__.py", "operators.py", "pipeline.py", "runtime_bridge.py", "model_runtime/inbetween.py",
                   "model_runtime/retarget.py", "model_runtime/skeleton.py"):
        assert module in names
    assert not any("__pycache__" in n or n.endswith(".pyc") for n in names)
    assert not any("style_recogniser" in n or "training" in n.split("/")[:-1] for n in names), \
        "the style recogniser is an evaluation instrument, never shipped"
    offline = ("evaluation/", "model_runtime/metrics.py", "model_runtime/baselines.py", "model_runtime/bvh.py")
    assert not [n for n in names if n.startswith(offline)], "metrics, baselines, BVH and evaluation are offline code"
    assert model == Path(tiny_model).read_bytes()
    assert "platforms = [\"windows-x64\"" in (REPO / "blender_manifest.toml").read_text()  # tracked file untouched


def test_build_is_deterministic(linux_zip, tiny_model, tmp_path):
    again = build_zip(tiny_model, tmp_path / "dist", tmp_path / "stage")
    assert again.read_bytes() == linux_zip.read_bytes()


def test_refuses_an_unknown_platform(tiny_model, tmp_path):
    proc = subprocess.run([sys.executable, str(BUILD), "--platform", "linux-amd64", "--model", tiny_model,
                           "--out", str(tmp_path), "--stage", str(tmp_path / "stage")],
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 1 and "unknown platform" in proc.stderr
    assert not list(tmp_path.glob("*.zip"))


def test_refuses_an_onnxruntime_without_a_wheel_for_the_oldest_macos(tmp_path):
    from tools import build_addon

    # onnxruntime 1.32's only macOS wheel is macosx_14_0_arm64; Blender 4.5 / 5.0 still run on macOS 11
    with pytest.raises(build_addon.BuildError, match=r"no onnxruntime==1\.32\.0 wheel for macos-arm64 .*macOS 11\.0"):
        build_addon.download_wheel("onnxruntime", "1.32.0", "macos-arm64", tmp_path)
    assert not list(tmp_path.glob("*.whl"))


def test_the_blender_python_is_the_one_the_wheels_are_for():
    import bpy

    from tools import build_addon

    blender = "{}.{}".format(*bpy.app.version[:2])
    assert build_addon.BLENDERS[blender] == "{}.{}".format(*sys.version_info[:2])


def test_refuses_a_model_that_does_not_fit(tmp_path):
    bad = tmp_path / "bad.onnx"
    bad.write_bytes(b"not a model")
    proc = subprocess.run([sys.executable, str(BUILD), "--platform", "linux-x64", "--model", str(bad),
                           "--out", str(tmp_path)], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 1 and "does not fit this code" in proc.stderr


def test_zip_checks_catch_a_missing_wheel_and_a_bad_manifest(linux_zip, tmp_path):
    from tools import build_addon

    broken = tmp_path / "broken.zip"
    with zipfile.ZipFile(linux_zip) as src, zipfile.ZipFile(broken, "w") as dst:
        for item in src.infolist():
            if "onnxruntime-" not in item.filename:
                dst.writestr(item, src.read(item.filename))
    with pytest.raises(build_addon.BuildError, match="no onnxruntime wheel"):
        build_addon.check_zip(broken, "linux-x64")
    bad_manifest = tmp_path / "badmanifest.zip"
    with zipfile.ZipFile(linux_zip) as src, zipfile.ZipFile(bad_manifest, "w") as dst:
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "blender_manifest.toml":
                data = data.replace(b'version = "0.1.0"', b'version = "0.1"')
            dst.writestr(item, data)
    with pytest.raises(build_addon.BuildError, match="validator rejected"):
        build_addon.validate(bad_manifest)


def test_the_oldest_os_of_the_targets_is_the_one_blender_is_built_for():
    """bpy is Blender built as a module: its wheel's platform tag names the oldest OS that Blender runs on."""
    import importlib.metadata
    import re

    from tools import build_addon

    tag = next(line for line in importlib.metadata.distribution("bpy").read_text("WHEEL").splitlines()
               if line.startswith("Tag:")).split("-")[-1]
    if m := re.fullmatch(r"manylinux_(\d+)_(\d+)_(x86_64|aarch64)", tag):
        platform, oldest = {"x86_64": "linux-x64", "aarch64": "linux-arm64"}[m[3]], (int(m[1]), int(m[2]))
    elif m := re.fullmatch(r"macosx_(\d+)_(\d+)_(arm64|x86_64)", tag):
        platform, oldest = {"arm64": "macos-arm64", "x86_64": "macos-x64"}[m[3]], (int(m[1]), int(m[2]))
    else:
        platform, oldest = {"win_amd64": "windows-x64", "win_arm64": "windows-arm64"}[tag], None
    assert build_addon.TARGETS[platform].oldest_os == oldest
