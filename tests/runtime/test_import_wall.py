"""The one-way wall: every model_runtime module imports with bpy and torch unimportable.

Modules are discovered by walking the package folder, so a new module is
checked without touching this file. Each probe runs in a fresh, isolated
interpreter (``python -I``) with tests/import_blocker.py installed first.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
BLOCKER = REPO / "tests" / "import_blocker.py"
RUNTIME_BLOCKED = ("bpy", "bmesh", "mathutils", "bpy_extras", "torch", "training", "phasebetween_addon")
"""model_runtime needs numpy and onnxruntime only, and nothing imports training or the add-on."""
TORCH_FREE_TRAINING = ("training.data_access", "training.make_split", "training.style_recogniser")
"""training modules documented not to need torch (tools and runtime tests use them)."""

PROBE = textwrap.dedent(r"""
    import importlib, importlib.util, json, sys, traceback
    blocker_file, root, blocked, *modules = sys.argv[1:]
    spec = importlib.util.spec_from_file_location("_blocker", blocker_file)
    blocker = importlib.util.module_from_spec(spec); spec.loader.exec_module(blocker)
    blocker.install(blocked.split(","))
    sys.path.insert(0, root)
    errors = {}
    for name in modules:
        try:
            importlib.import_module(name)
            errors[name] = None
        except BaseException as e:
            errors[name] = "".join(traceback.format_exception_only(type(e), e)).strip()
    leaked = sorted(m for m in sys.modules if m.partition(".")[0] in blocked.split(","))
    print(json.dumps({"errors": errors, "leaked": leaked}))
""")


def package_modules(package_dir: Path, package: str) -> list[str]:
    """Dotted names of every module under ``package_dir`` (``__init__`` as the package itself)."""
    names = []
    for f in sorted(package_dir.rglob("*.py")):
        if "__pycache__" in f.parts:
            continue
        parts = (package, *f.relative_to(package_dir).with_suffix("").parts)
        names.append(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return names


def probe(root: Path, blocked: tuple[str, ...], modules: list[str], cwd: Path) -> dict:
    """Import ``modules`` from ``root`` in an isolated interpreter; {"errors": {name: msg|None}, "leaked": [...]}."""
    out = subprocess.run(
        [sys.executable, "-I", "-c", PROBE, str(BLOCKER), str(root), ",".join(blocked), *modules],
        capture_output=True, text=True, cwd=cwd, timeout=300,
    )
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout.strip().splitlines()[-1])


RUNTIME_MODULES = package_modules(REPO / "model_runtime", "model_runtime")


@pytest.fixture(scope="module")
def runtime_probe(tmp_path_factory):
    return probe(REPO, RUNTIME_BLOCKED, RUNTIME_MODULES, tmp_path_factory.mktemp("cwd"))


def test_walk_finds_the_runtime_modules():
    assert {"model_runtime.skeleton", "model_runtime.quat"} <= set(RUNTIME_MODULES)


@pytest.mark.parametrize("module", RUNTIME_MODULES)
def test_module_imports_without_bpy_and_torch(runtime_probe, module):
    assert runtime_probe["errors"][module] is None, runtime_probe["errors"][module]


def test_no_blocked_module_was_loaded(runtime_probe):
    assert runtime_probe["leaked"] == []


def test_the_blocker_blocks(tmp_path):
    """bpy and torch are installed in the dev venv: the probe must still fail to import them."""
    result = probe(REPO, ("bpy", "torch"), ["bpy", "torch", "numpy"], tmp_path)
    assert "blocked" in result["errors"]["bpy"]
    assert "blocked" in result["errors"]["torch"]
    assert result["errors"]["numpy"] is None


def test_a_forbidden_import_is_caught(tmp_path):
    """The probe reports a module that imports torch, even indirectly through a sibling."""
    pkg = tmp_path / "src" / "fake_runtime"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "clean.py").write_text("import numpy\n")
    (pkg / "helper.py").write_text("import torch\n")
    (pkg / "uses_helper.py").write_text("from . import helper\n")
    mods = package_modules(pkg, "fake_runtime")
    result = probe(tmp_path / "src", RUNTIME_BLOCKED, mods, tmp_path)
    assert result["errors"]["fake_runtime.clean"] is None
    assert "torch" in result["errors"]["fake_runtime.helper"]
    assert "torch" in result["errors"]["fake_runtime.uses_helper"]


def test_runtime_imports_when_vendored_under_another_package(tmp_path):
    """The extension ships model_runtime as a subpackage: only relative imports work there."""
    vendor = tmp_path / "src" / "bl_ext_vendor"
    vendor.mkdir(parents=True)
    (vendor / "__init__.py").write_text("")
    shutil.copytree(REPO / "model_runtime", vendor / "model_runtime",
                    ignore=shutil.ignore_patterns("__pycache__"))
    mods = package_modules(vendor / "model_runtime", "bl_ext_vendor.model_runtime")
    result = probe(tmp_path / "src", RUNTIME_BLOCKED + ("model_runtime",), mods, tmp_path)
    assert {m: e for m, e in result["errors"].items() if e} == {}


def test_data_access_needs_no_torch(tmp_path):
    result = probe(REPO, ("bpy", "torch"), list(TORCH_FREE_TRAINING), tmp_path)
    assert {m: e for m, e in result["errors"].items() if e} == {}
    assert result["leaked"] == []
