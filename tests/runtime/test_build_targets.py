"""Every platform's zip (tools/build_addon.py TARGETS) carries wheels that install there.

The build runs as a program, as a user runs it (it validates each zip with Blender's validator from
the dev venv's bpy, in its own process; this process never imports bpy), with the tiny model; the
wheels come from build/wheels/ (downloaded from PyPI on the first run). Each wheel's tags, read with
``packaging``, must include one that the Python of every target Blender accepts on the oldest OS
those Blenders run on, and the staged manifest's ``wheels`` must be exactly the wheels in the zip.
"""
from __future__ import annotations

import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

import pytest
from packaging import tags
from packaging.utils import parse_wheel_filename

from tools import build_addon

REPO = Path(__file__).resolve().parents[2]

LEGACY_MANYLINUX = {"manylinux2014": 17, "manylinux2010": 12, "manylinux1": 5}


def platform_tags(platform: str) -> list[str]:
    """The wheel platform tags an interpreter on the platform's oldest supported OS accepts."""
    system, arch = platform.split("-")
    oldest = build_addon.TARGETS[platform].oldest_os
    if system == "windows":
        return [{"x64": "win_amd64", "arm64": "win_arm64"}[arch]]
    if system == "macos":
        return list(tags.mac_platforms(oldest, {"x64": "x86_64", "arm64": "arm64"}[arch]))
    machine = {"x64": "x86_64", "arm64": "aarch64"}[arch]
    assert oldest[0] == 2
    return ([f"manylinux_2_{minor}_{machine}" for minor in range(oldest[1], -1, -1)]
            + [f"{name}_{machine}" for name, minor in LEGACY_MANYLINUX.items() if minor <= oldest[1]])


def supported(platform: str, python: str) -> set[tags.Tag]:
    version = tuple(int(x) for x in python.split("."))
    plats = platform_tags(platform)
    return (set(tags.cpython_tags(version, platforms=plats))
            | set(tags.compatible_tags(version, f"cp{version[0]}{version[1]}", plats)))


@pytest.fixture(scope="module")
def zips(tiny_model_path, tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("dist")
    proc = subprocess.run([sys.executable, str(REPO / "tools" / "build_addon.py"),
                           "--platform", ",".join(build_addon.TARGETS), "--model", str(tiny_model_path),
                           "--out", str(out), "--stage", str(out / "stage")],
                          capture_output=True, text=True, timeout=900)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    found = {p: out / f"phasebetween-{build_addon.read_manifest()['version']}-{p.replace('-', '_')}.zip"
             for p in build_addon.TARGETS}
    assert all(z.is_file() for z in found.values()), sorted(out.iterdir())
    return found


def test_the_targets_cover_the_three_blender_platforms_and_one_python():
    assert {"linux-x64", "windows-x64", "macos-arm64"} <= set(build_addon.TARGETS)
    assert set(build_addon.BLENDERS) >= {"4.5", "5.0"}
    assert {build_addon.PYTHON_VERSION} == set(build_addon.BLENDERS.values())
    for platform, target in build_addon.TARGETS.items():
        assert (target.oldest_os is None) == platform.startswith("windows"), platform


@pytest.mark.parametrize("platform", list(build_addon.TARGETS))
def test_every_wheel_of_the_zip_installs_on_its_platform_in_blenders_python(zips, platform):
    with zipfile.ZipFile(zips[platform]) as z:
        names = z.namelist()
        manifest = tomllib.loads(z.read("blender_manifest.toml").decode())
    held = sorted(n for n in names if n.startswith("wheels/"))
    assert sorted(w.removeprefix("./") for w in manifest["wheels"]) == held
    assert manifest["platforms"] == [platform]
    wheels = {parse_wheel_filename(Path(n).name)[0]: Path(n).name for n in held}
    assert set(wheels) == {"onnxruntime", "flatbuffers", "packaging", "protobuf"}     # no numpy, sympy, coloredlogs
    assert parse_wheel_filename(wheels["onnxruntime"])[1].public == build_addon.TARGETS[platform].onnxruntime
    for blender, python in build_addon.BLENDERS.items():
        accepted = supported(platform, python)
        for name in wheels.values():
            assert parse_wheel_filename(name)[3] & accepted, (
                f"{name} does not install in Blender {blender} (Python {python}) on {platform}")


def test_the_tag_sets_tell_the_wheels_apart():
    """The check above refuses the wheels that would not install: newer macOS, newer glibc, other Python."""
    mac = supported("macos-arm64", "3.11")
    assert not parse_wheel_filename("onnxruntime-1.32.0-cp311-cp311-macosx_14_0_arm64.whl")[3] & mac
    assert not parse_wheel_filename("onnxruntime-1.23.2-cp311-cp311-macosx_13_0_arm64.whl")[3] & mac
    assert parse_wheel_filename("onnxruntime-1.19.2-cp311-cp311-macosx_11_0_universal2.whl")[3] & mac
    assert not parse_wheel_filename("onnxruntime-1.19.2-cp312-cp312-macosx_11_0_universal2.whl")[3] & mac
    linux = supported("linux-x64", "3.11")
    assert not parse_wheel_filename("x-1.0-cp311-cp311-manylinux_2_34_x86_64.whl")[3] & linux
    assert parse_wheel_filename("x-1.0-cp311-cp311-manylinux2014_x86_64.whl")[3] & linux
    assert not parse_wheel_filename("x-1.0-cp311-cp311-manylinux_2_28_aarch64.whl")[3] & linux


@pytest.mark.parametrize("name,platform", [
    ("onnxruntime-1.32.0-cp311-cp311-macosx_14_0_arm64.whl", "macos-arm64"),
    ("onnxruntime-1.19.2-cp312-cp312-macosx_11_0_universal2.whl", "macos-arm64"),
    ("onnxruntime-1.32.0-cp311-cp311-win_arm64.whl", "windows-x64"),
    ("onnxruntime-1.32.0-cp311-cp311-manylinux_2_34_x86_64.whl", "linux-x64"),
])
def test_the_build_refuses_a_zip_with_a_wheel_that_does_not_install(zips, tmp_path, name, platform):
    """build_addon.check_zip refuses what the tag check above refuses (the wheel renamed, manifest and entry)."""
    bad = tmp_path / "bad.zip"
    with zipfile.ZipFile(zips[platform]) as src, zipfile.ZipFile(bad, "w") as dst:
        ort = next(n for n in src.namelist() if n.startswith("wheels/onnxruntime-"))
        for item in src.infolist():
            data = src.read(item.filename)
            if item.filename == "blender_manifest.toml":
                data = data.replace(ort.encode(), f"wheels/{name}".encode())
            dst.writestr(f"wheels/{name}" if item.filename == ort else item.filename, data)
    build_addon.check_zip(zips[platform], platform)
    with pytest.raises(build_addon.BuildError, match="do not install in Blender's Python"):
        build_addon.check_zip(bad, platform)


def test_the_build_refuses_a_wheel_the_manifest_does_not_list(zips, tmp_path):
    extra = tmp_path / "extra.zip"
    with zipfile.ZipFile(zips["linux-x64"]) as src, zipfile.ZipFile(extra, "w") as dst:
        for item in src.infolist():
            dst.writestr(item, src.read(item.filename))
        dst.writestr("wheels/numpy-2.0.0-cp311-cp311-manylinux_2_28_x86_64.whl", b"")
    with pytest.raises(build_addon.BuildError, match="does not list"):
        build_addon.check_zip(extra, "linux-x64")
