"""Build the PhaseBetween extension zip for one or more platforms.

    python tools/build_addon.py --platform linux-x64 --out dist/
    python tools/build_addon.py --platform linux-x64 --platform windows-x64 --platform macos-arm64 --out dist/
    python tools/build_addon.py --platform linux-x64 --model path/to/model.onnx --out dist/   # another model

Per platform it stages, under build/stage/<platform>/:
  the add-on (phasebetween_addon/, without models/), the runtime (model_runtime/)
  as the subpackage ``model_runtime``, the model as ``models/phasebetween.onnx`` (and the
  ``phase_init.onnx`` beside it, when there is one),
  and the PyPI wheels of onnxruntime and of its non-numpy dependencies (read
  from the onnxruntime wheel's METADATA; versions pinned in requirements/dev.txt;
  downloaded once with ``pip download --no-deps --only-binary :all:`` into
  build/wheels/<platform>/), plus a staged blender_manifest.toml listing
  ``wheels`` and ``platforms`` (the tracked manifest at the root is never edited).
It checks the model's contract against the code, zips deterministically
(sorted entries, fixed timestamps) to <out>/<id>-<version>-<platform>.zip,
refuses a zip without its onnxruntime wheel, and validates the zip with
Blender's own extension tool from the bpy module.

Run it with the dev venv (it needs bpy for validation and onnxruntime for the
contract check): ``.venv/bin/python tools/build_addon.py ...``. Exit status 1 on failure.
"""
from __future__ import annotations

import argparse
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
PYTHON_VERSION = "3.11"  # Blender 4.5 / 5.0 Python

PIP_PLATFORMS = {
    "linux-x64": ("manylinux_2_28_x86_64", "manylinux_2_17_x86_64", "manylinux2014_x86_64"),
    "linux-arm64": ("manylinux_2_28_aarch64", "manylinux_2_17_aarch64", "manylinux2014_aarch64"),
    "windows-x64": ("win_amd64",),
    "windows-arm64": ("win_arm64",),
    "macos-arm64": ("macosx_14_0_arm64", "macosx_11_0_arm64", "macosx_10_9_universal2"),
    "macos-x64": ("macosx_10_15_x86_64", "macosx_10_9_x86_64", "macosx_10_9_universal2"),
}
"""Blender platform -> pip platform tags to ask for (a platform is built only if onnxruntime has a wheel for it)."""
SKIP_PACKAGES = {"numpy"}
"""Blender ships numpy; a bundled one would be shadowed (and pip would pick numpy 2)."""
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


def download_wheel(name: str, version: str, platform: str, cache: Path) -> Path:
    """The wheel name==version for platform, from the cache or pip download."""
    cache.mkdir(parents=True, exist_ok=True)
    for whl in sorted(cache.glob("*.whl")):
        if _wheel_name(whl) == normalise(name) and whl.name.split("-")[1] == version:
            return whl
    cmd = [sys.executable, "-m", "pip", "download", f"{name}=={version}", "--no-deps", "--only-binary", ":all:",
           "--python-version", PYTHON_VERSION, "--dest", str(cache), "--quiet", "--disable-pip-version-check"]
    for tag in PIP_PLATFORMS[platform]:
        cmd += ["--platform", tag]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise BuildError(f"no {name}=={version} wheel for {platform} (Python {PYTHON_VERSION}) could be downloaded:\n"
                         + (proc.stderr.strip().splitlines() or ["pip failed"])[-1])
    for whl in sorted(cache.glob("*.whl")):
        if _wheel_name(whl) == normalise(name) and whl.name.split("-")[1] == version:
            return whl
    raise BuildError(f"pip reported success but no {name}=={version} wheel is in {cache}")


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
    if "onnxruntime" not in pins:
        raise BuildError(f"onnxruntime is not pinned in {PINS.relative_to(REPO)}")
    ort = download_wheel("onnxruntime", pins["onnxruntime"], platform, cache)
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
    sys.path.insert(0, str(REPO))
    from model_runtime.errors import PhaseBetweenError
    from model_runtime.session import ModelSession

    try:
        ModelSession(model, threads=1)
    except PhaseBetweenError as exc:
        raise BuildError(f"model {model} does not fit this code: {exc}") from None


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
    shutil.copyfile(model, root / "models" / MODEL_NAME)
    init = model.with_name(PHASE_INIT_NAME)     # the model's phase initializer travels with it, when it has one
    if init.is_file():
        shutil.copyfile(init, root / "models" / PHASE_INIT_NAME)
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
    if platform not in PIP_PLATFORMS:
        raise BuildError(f"unknown platform {platform!r}; Blender's platforms: {', '.join(PIP_PLATFORMS)}")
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
        unknown = [q for q in platforms if q not in PIP_PLATFORMS]
        if unknown:
            raise BuildError(f"unknown platform(s) {unknown}; Blender's platforms: {', '.join(PIP_PLATFORMS)}")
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
