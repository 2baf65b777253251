"""Build the PhaseBetween extension zip for one or more platforms.

    python tools/build_addon.py --platform linux-x64 --out dist/
    python tools/build_addon.py --platform linux-x64 --platform windows-x64 --platform macos-arm64 --out dist/
    python tools/build_addon.py --platform linux-x64 --model path/to/model.onnx --out dist/   # another model

Per platform it stages, under build/stage/<platform>/:
  the add-on (phasebetween_addon/, without models/), the runtime (model_runtime/)
  as the subpackage ``model_runtime``, the model as ``models/phasebetween.onnx`` (and the
  ``phase_init.onnx`` beside it, when there is one),
  and the PyPI wheels of onnxruntime (the version TARGETS gives the platform) and of
  its dependencies that inference imports (read from the onnxruntime wheel's METADATA;
  their versions pinned in requirements/dev.txt; downloaded once with
  ``pip download --no-deps --only-binary :all:`` into build/wheels/<platform>/), plus a
  staged blender_manifest.toml listing ``wheels`` and ``platforms`` (the tracked
  manifest at the root is never edited).
It checks the model's contract against the code and its ONNX IR version and opset
against the platform's onnxruntime, zips deterministically (sorted entries, fixed
timestamps) to <out>/<id>-<version>-<platform>.zip, refuses a zip without its
onnxruntime wheel, with a wheel the manifest does not list, or with a wheel that does
not fit the platform's oldest supported OS or Blender's Python, and validates the zip
with Blender's own extension tool from the bpy module.

Run it with the dev venv (it needs bpy for validation and onnxruntime for the
contract check): ``.venv/bin/python tools/build_addon.py ...``. Exit status 1 on failure.
"""
from __future__ import annotations

import argparse
import dataclasses
import email.parser
import re
import shutil
import subprocess
import sys
import tomllib
import zipfile
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
ADDON = REPO / "phasebetween_addon"
RUNTIME = REPO / "model_runtime"
MANIFEST = REPO / "blender_manifest.toml"
PINS = REPO / "requirements" / "dev.txt"
SHIPPED_MODEL = ADDON / "models" / "phasebetween.onnx"
MODEL_NAME = "phasebetween.onnx"
PHASE_INIT_NAME = "phase_init.onnx"   # model_runtime.phase_init.FILE
BLENDERS = {"4.5": "3.11", "5.0": "3.11"}
"""The Blenders the zips are built for -> the Python each bundles. Every zip serves all of them, so they
must share one Python (README.md, Using the add-on: which onnxruntime each platform gets and why)."""
PYTHON_VERSION, = set(BLENDERS.values())


@dataclasses.dataclass(frozen=True)
class Target:
    onnxruntime: str
    """The onnxruntime version the zip bundles: the newest that installs and runs in those Blenders there."""
    pip_platforms: tuple[str, ...]
    """pip platform tags to ask for (pip adds older macOS versions and universal2 by itself)."""
    oldest_os: tuple[int, int] | None = None
    """Oldest macOS version / glibc version those Blenders run on: a wheel must not need a newer one."""


TARGETS = {
    # glibc 2.28 is what Blender's own Linux builds need (bpy wheels: manylinux_2_28)
    "linux-x64": Target("1.32.0", ("manylinux_2_28_x86_64", "manylinux_2_17_x86_64", "manylinux2014_x86_64"), (2, 28)),
    "linux-arm64": Target("1.32.0", ("manylinux_2_28_aarch64", "manylinux_2_17_aarch64", "manylinux2014_aarch64"),
                          (2, 28)),
    # Blender 4.5 / 5.0 load their own MSVCP140 14.29 (VS2019) first; onnxruntime 1.19+ need the VS2022 one
    "windows-x64": Target("1.18.1", ("win_amd64",)),
    "windows-arm64": Target("1.32.0", ("win_arm64",)),   # onnxruntime's first win_arm64 wheel is 1.24.2
    # Blender 4.5 / 5.0 run on macOS 11; onnxruntime 1.20-1.23 need macOS 13, 1.24+ macOS 14
    "macos-arm64": Target("1.19.2", ("macosx_11_0_arm64",), (11, 0)),
    "macos-x64": Target("1.19.2", ("macosx_11_0_x86_64",), (11, 0)),   # Blender 4.5 only (5.0 has no Intel build)
}
"""Blender platform -> what its zip bundles."""
MODEL_LIMITS = {"1.18.1": (10, 21), "1.19.2": (10, 21)}
"""onnxruntime version -> (newest ONNX IR version, newest default-domain opset) it loads, measured
(tests/runtime/test_onnxruntime_versions.py); versions not listed load whatever the dev onnx writes."""
SKIP_PACKAGES = {"numpy", "coloredlogs", "sympy"}
"""Blender ships numpy; a bundled one would be shadowed (and pip would pick numpy 2). coloredlogs and sympy
(required by older releases, 1.18 and 1.19 among them) are imported only by onnxruntime's transformers and tools."""
FIXED_TIME = (1980, 1, 1, 0, 0, 0)
EXCLUDE = re.compile(r"(^|/)(__pycache__|\.pytest_cache)(/|$)|\.pyc$|\.blend\d*$")


class BuildError(Exception):
    pass


def read_manifest() -> dict:
    return tomllib.loads(MANIFEST.read_text())


def read_pins(path: Path = PINS) -> dict[str, str]:
    """name (normalised) -> exact version from a requirements file with ``name==version`` lines."""
    pins = {}
    for line in path.read_text().splitlines():
        m = re.match(r"^\s*([A-Za-z0-9_.-]+)\s*==\s*([^\s;#]+)", line)
        if m:
            pins[normalise(m[1])] = m[2]
    return pins


def normalise(name: str) -> str:
    return re.sub(r"[-_.]+", "-", name).lower()


def _wheel_name(path: Path) -> str:
    return normalise(path.name.split("-")[0])


def wheel_tags(filename: str) -> tuple[set[str], set[str], set[str]]:
    """(python tags, abi tags, platform tags) of a wheel file name (compressed tag sets split on '.')."""
    python, abi, plat = filename.removesuffix(".whl").split("-")[-3:]
    return set(python.split(".")), set(abi.split(".")), set(plat.split("."))


def _python_fits(pythons: set[str], abis: set[str]) -> bool:
    major, minor = (int(x) for x in PYTHON_VERSION.split("."))
    for tag in pythons:
        m = re.fullmatch(r"(cp|py)(\d)(\d*)", tag)
        if not m or int(m[2]) != major:
            continue
        tag_minor = int(m[3]) if m[3] else None
        if f"cp{major}{minor}" in abis and tag_minor == minor:
            return True
        if "abi3" in abis and m[1] == "cp" and tag_minor is not None and tag_minor <= minor:
            return True
        if "none" in abis and (tag_minor is None or tag_minor == minor or (m[1] == "py" and tag_minor <= minor)):
            return True
    return False


_LEGACY_MANYLINUX = {"manylinux1": (2, 5), "manylinux2010": (2, 12), "manylinux2014": (2, 17)}


def _platform_fits(tag: str, platform: str) -> bool:
    system, arch = platform.split("-")
    oldest = TARGETS[platform].oldest_os
    if tag == "any":
        return True
    if system == "windows":
        return tag == {"x64": "win_amd64", "arm64": "win_arm64"}[arch]
    if system == "linux":
        if m := re.fullmatch(r"manylinux_(\d+)_(\d+)_(\w+)", tag):
            glibc, machine = (int(m[1]), int(m[2])), m[3]
        else:
            legacy, _, machine = tag.partition("_")
            glibc = _LEGACY_MANYLINUX.get(legacy)
        return glibc is not None and glibc <= oldest and machine == {"x64": "x86_64", "arm64": "aarch64"}[arch]
    m = re.fullmatch(r"macosx_(\d+)_(\d+)_(\w+)", tag)
    return bool(m) and (int(m[1]), int(m[2])) <= oldest and m[3] in ({"x64": "x86_64", "arm64": "arm64"}[arch],
                                                                     "universal2")


def wheel_fits(filename: str, platform: str) -> bool:
    """The wheel installs in the target Blenders' Python on the platform's oldest OS they run on."""
    pythons, abis, plats = wheel_tags(filename)
    return _python_fits(pythons, abis) and any(_platform_fits(p, platform) for p in plats)


def _cached(name: str, version: str, platform: str, cache: Path) -> Path | None:
    for whl in sorted(cache.glob("*.whl")):
        if _wheel_name(whl) == normalise(name) and whl.name.split("-")[1] == version and wheel_fits(whl.name, platform):
            return whl
    return None


def download_wheel(name: str, version: str, platform: str, cache: Path) -> Path:
    """The wheel name==version for platform (fitting it: wheel_fits), from the cache or pip download."""
    cache.mkdir(parents=True, exist_ok=True)
    if (whl := _cached(name, version, platform, cache)) is not None:
        return whl
    cmd = [sys.executable, "-m", "pip", "download", f"{name}=={version}", "--no-deps", "--only-binary", ":all:",
           "--python-version", PYTHON_VERSION, "--dest", str(cache), "--quiet", "--disable-pip-version-check"]
    for tag in TARGETS[platform].pip_platforms:
        cmd += ["--platform", tag]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError(f"no {name}=={version} wheel for {platform} (Python {PYTHON_VERSION}{_oldest(platform)}) "
                         "could be downloaded:\n" + (proc.stderr.strip().splitlines() or ["pip failed"])[-1])
    if (whl := _cached(name, version, platform, cache)) is not None:
        return whl
    raise BuildError(f"pip reported success but no {name}=={version} wheel for {platform} is in {cache}")


def _oldest(platform: str) -> str:
    oldest = TARGETS[platform].oldest_os
    if oldest is None:
        return ""
    return f", {'macOS' if platform.startswith('macos') else 'glibc'} {oldest[0]}.{oldest[1]}"


def wheel_requirements(wheel: Path) -> list[str]:
    """Names of a wheel's unconditional dependencies (Requires-Dist without an extra marker)."""
    with zipfile.ZipFile(wheel) as z:
        meta_name = next(n for n in z.namelist() if n.endswith(".dist-info/METADATA"))
        meta = email.parser.Parser().parsestr(z.read(meta_name).decode())
    names = []
    for req in meta.get_all("Requires-Dist") or []:
        if "extra ==" in req.replace("extra==", "extra =="):
            continue
        names.append(normalise(re.match(r"[A-Za-z0-9_.-]+", req)[0]))
    return names


def collect_wheels(platform: str, pins: dict[str, str], wheel_root: Path) -> list[Path]:
    cache = wheel_root / platform
    ort = download_wheel("onnxruntime", TARGETS[platform].onnxruntime, platform, cache)
    wheels = [ort]
    for dep in wheel_requirements(ort):
        if dep in SKIP_PACKAGES:
            continue
        if dep not in pins:
            raise BuildError(f"onnxruntime needs {dep}, which is not pinned in {PINS.relative_to(REPO)}: pin it")
        wheels.append(download_wheel(dep, pins[dep], platform, cache))
    return wheels


def check_model(model: Path) -> None:
    """The model's contract must match this code (raises BuildError with the runtime's message)."""
    if not model.is_file():
        raise BuildError(f"model file {model} does not exist: the model has not been trained/shipped yet; "
                         "pass --model PATH (e.g. one made by tools/make_tiny_model.py)")
    from model_runtime.errors import PhaseBetweenError
    from model_runtime.session import ModelSession

    try:
        ModelSession(model, threads=1)
    except PhaseBetweenError as exc:
        raise BuildError(f"model {model} does not fit this code: {exc}") from None


def model_versions(model: Path) -> tuple[int, int]:
    """(ir_version, default-domain opset) of an ONNX file, read from the protobuf wire format (no onnx package).

    ModelProto field 1 is ir_version; each field 8 is an OperatorSetIdProto (domain = 1, version = 2).
    """
    data = model.read_bytes()

    def varint(pos):
        value = shift = 0
        while True:
            b = data[pos]
            pos += 1
            value |= (b & 0x7F) << shift
            shift += 7
            if b < 0x80:
                return value, pos

    def fields(pos, end):
        while pos < end:
            tag, pos = varint(pos)
            number, wire = tag >> 3, tag & 7
            if wire == 0:
                value, pos = varint(pos)
            elif wire == 2:
                size, pos = varint(pos)
                value, pos = (pos, pos + size), pos + size
            elif wire in (1, 5):
                value, pos = None, pos + (8 if wire == 1 else 4)
            else:
                raise BuildError(f"model {model} is not an ONNX file (protobuf wire type {wire})")
            yield number, value

    ir, opset = 0, 0
    try:
        for number, value in fields(0, len(data)):
            if number == 1 and isinstance(value, int):
                ir = value
            elif number == 8 and isinstance(value, tuple):
                entry = dict(fields(*value))
                domain = bytes(data[slice(*entry[1])]).decode() if 1 in entry else ""
                if domain in ("", "ai.onnx"):
                    opset = max(opset, entry.get(2, 0))
    except IndexError:
        raise BuildError(f"model {model} is truncated") from None
    return ir, opset


def check_model_versions(model: Path, platform: str) -> None:
    """The platform's onnxruntime must load the model (its IR version and opset: MODEL_LIMITS)."""
    version = TARGETS[platform].onnxruntime
    if version not in MODEL_LIMITS:
        return
    (ir, opset), (max_ir, max_opset) = model_versions(model), MODEL_LIMITS[version]
    if ir > max_ir or opset > max_opset:
        raise BuildError(f"model {model.name} has ONNX IR version {ir} and opset {opset}; the onnxruntime {version} "
                         f"of the {platform} zip loads IR version {max_ir} and opset {max_opset} at most: "
                         "export it with those (onnx.version_converter, model.ir_version)")


def shipped_models(model: Path) -> list[Path]:
    """The model and, when there is one, the phase initializer beside it (both go into the zip)."""
    init = model.with_name(PHASE_INIT_NAME)
    return [model, init] if init.is_file() else [model]


def staged_manifest(platform: str, wheels: list[Path]) -> str:
    """The tracked manifest with ``platforms`` and ``wheels`` for this build."""
    text = MANIFEST.read_text()
    text = re.sub(r"(?m)^platforms\s*=.*$", f'platforms = ["{platform}"]', text)
    wheel_lines = "wheels = [\n" + "".join(f'  "./wheels/{w.name}",\n' for w in wheels) + "]\n"
    first_table = re.search(r"(?m)^\[", text)
    text = text[:first_table.start()] + wheel_lines + "\n" + text[first_table.start():]
    parsed = tomllib.loads(text)
    assert parsed["platforms"] == [platform] and len(parsed["wheels"]) == len(wheels)
    return text


def _copy_tree(src: Path, dst: Path, skip_top: tuple[str, ...] = ()) -> None:
    for path in sorted(src.rglob("*")):
        rel = path.relative_to(src).as_posix()
        if path.is_dir() or EXCLUDE.search(rel) or rel.split("/")[0] in skip_top:
            continue
        (dst / rel).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(path, dst / rel)


def stage(platform: str, model: Path, wheels: list[Path], stage_root: Path) -> Path:
    root = stage_root / platform
    if root.exists():
        shutil.rmtree(root)
    _copy_tree(ADDON, root, skip_top=("models",))
    _copy_tree(RUNTIME, root / "model_runtime")
    (root / "models").mkdir()
    # the model, and its phase initializer with it
    for src, name in zip(shipped_models(model), (MODEL_NAME, PHASE_INIT_NAME), strict=False):
        shutil.copyfile(src, root / "models" / name)
    (root / "wheels").mkdir()
    for w in wheels:
        shutil.copyfile(w, root / "wheels" / w.name)
    (root / "blender_manifest.toml").write_text(staged_manifest(platform, wheels))
    return root


def zip_deterministic(src: Path, out: Path) -> None:
    """Sorted entries, fixed timestamps and permissions: the same inputs give the same bytes."""
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".zip.part")
    with zipfile.ZipFile(tmp, "w") as z:
        for path in sorted(p for p in src.rglob("*") if p.is_file()):
            rel = path.relative_to(src).as_posix()
            info = zipfile.ZipInfo(rel, date_time=FIXED_TIME)
            info.external_attr = 0o644 << 16
            info.create_system = 3
            info.compress_type = zipfile.ZIP_STORED if path.suffix in (".whl", ".onnx") else zipfile.ZIP_DEFLATED
            z.writestr(info, path.read_bytes())
    tmp.replace(out)


def check_zip(zip_path: Path, platform: str) -> None:
    with zipfile.ZipFile(zip_path) as z:
        names = z.namelist()
        manifest = tomllib.loads(z.read("blender_manifest.toml").decode())
    ort = [n for n in names if re.fullmatch(r"wheels/onnxruntime-[^/]+\.whl", n)]
    if not ort:
        raise BuildError(f"{zip_path.name} has no onnxruntime wheel for {platform}")
    missing = [w for w in manifest.get("wheels", []) if w.removeprefix("./") not in names]
    for required in ("__init__.py", "model_runtime/inbetween.py", f"models/{MODEL_NAME}"):
        if required not in names:
            missing.append(required)
    if missing:
        raise BuildError(f"{zip_path.name} lacks {missing}")
    held = sorted(n for n in names if n.startswith("wheels/"))
    if sorted(w.removeprefix("./") for w in manifest.get("wheels", [])) != held:
        raise BuildError(f"{zip_path.name} holds wheels its manifest does not list: {held}")
    misfits = [n.removeprefix("wheels/") for n in held if not wheel_fits(n, platform)]
    if misfits:
        raise BuildError(f"{zip_path.name}: {misfits} do not install in Blender's Python {PYTHON_VERSION} on "
                         f"{platform}{_oldest(platform)}")


VALIDATE = """
import sys
import bpy  # noqa: F401  (puts Blender's bundled add-ons on sys.path)
from bl_pkg.bl_extension_cli import cli_extension_handler
sys.exit(cli_extension_handler(sys.argv[sys.argv.index("--") + 1:]))
"""


def validate(zip_path: Path) -> None:
    """Blender's own ``extension validate`` (the code behind ``blender -c extension``), from the bpy module."""
    proc = subprocess.run([sys.executable, "-c", VALIDATE, "--", "validate", str(zip_path)],
                          capture_output=True, text=True)
    if proc.returncode != 0 or "error" in proc.stdout.lower():
        raise BuildError(f"Blender's validator rejected {zip_path.name}:\n{proc.stdout}{proc.stderr}")


def build(platform: str, out_dir: Path, model: Path, wheel_root: Path, stage_root: Path) -> Path:
    if platform not in TARGETS:
        raise BuildError(f"unknown platform {platform!r}; Blender's platforms: {', '.join(TARGETS)}")
    for shipped in shipped_models(model):
        check_model_versions(shipped, platform)
    manifest = read_manifest()
    wheels = collect_wheels(platform, read_pins(), wheel_root)
    root = stage(platform, model, wheels, stage_root)
    zip_path = out_dir / f"{manifest['id']}-{manifest['version']}-{platform.replace('-', '_')}.zip"
    zip_deterministic(root, zip_path)
    check_zip(zip_path, platform)
    validate(zip_path)
    return zip_path


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--platform", action="append", required=True, help="Blender platform, e.g. linux-x64 (repeatable)")
    p.add_argument("--out", type=Path, default=REPO / "dist", help="output folder (default dist/)")
    p.add_argument("--model", type=Path, default=SHIPPED_MODEL, help="ONNX model to ship (default: the shipped one)")
    p.add_argument("--wheels", type=Path, default=REPO / "build" / "wheels", help="wheel cache (default build/wheels/)")
    p.add_argument("--stage", type=Path, default=REPO / "build" / "stage", help="staging folder (default build/stage/)")
    a = p.parse_args(argv)
    platforms = [q for arg in a.platform for q in arg.split(",") if q]
    try:
        unknown = [q for q in platforms if q not in TARGETS]
        if unknown:
            raise BuildError(f"unknown platform(s) {unknown}; Blender's platforms: {', '.join(TARGETS)}")
        check_model(a.model)
        for platform in platforms:
            zip_path = build(platform, a.out, a.model, a.wheels, a.stage)
            print(f"built {zip_path} ({zip_path.stat().st_size / 1e6:.1f} MB)")
    except BuildError as exc:
        print(f"build_addon: error: {exc}", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
