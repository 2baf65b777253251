"""The one-way wall: every model_runtime module imports with bpy, torch, training and evaluation
unimportable; evaluation needs no bpy or torch; training never imports evaluation.

Modules are discovered by walking the package folder, so a new module is
checked without touching this file. Each probe runs in a fresh, isolated
interpreter (``python -I``) with tests/import_blocker.py installed first.
"""
from __future__ import annotations

import ast
import json
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
BLOCKER = REPO / "tests" / "import_blocker.py"
RUNTIME_BLOCKED = ("bpy", "bmesh", "mathutils", "bpy_extras", "torch", "training", "evaluation", "phasebetween_addon")
"""model_runtime needs numpy and onnxruntime only, and imports neither the offline packages nor the add-on."""
EVALUATION_BLOCKED = ("bpy", "bmesh", "mathutils", "bpy_extras", "torch", "phasebetween_addon")
"""evaluation runs outside Blender and without torch (its training imports are the torch-free modules, lazily)."""
TORCH_FREE_TRAINING = ("training.bvh", "training.data_access", "training.make_split", "training.style_recogniser")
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


def imported_names(path: Path, package: str) -> set[str]:
    """Absolute names of every module that ``path`` imports anywhere (function bodies too), relative
    imports resolved against ``package`` (the dotted package the file belongs to)."""
    names = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = package.split(".")[:len(package.split(".")) - node.level + 1] if node.level else []
            mod = ".".join([*base, node.module] if node.module else base)
            names |= {mod} | {f"{mod}.{a.name}" for a in node.names}
    return names


def static_imports(package_dir: Path, package: str) -> dict[str, set[str]]:
    """{module file (relative to the repository): top-level packages it imports}, over a package's files."""
    out = {}
    for f in sorted(package_dir.rglob("*.py")):
        if "__pycache__" in f.parts:
            continue
        pkg = ".".join((package, *f.relative_to(package_dir).parent.parts))
        out[f.relative_to(package_dir.parent).as_posix()] = {n.partition(".")[0] for n in imported_names(f, pkg)}
    return out


RUNTIME_MODULES = package_modules(REPO / "model_runtime", "model_runtime")
EVALUATION_MODULES = package_modules(REPO / "evaluation", "evaluation")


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


@pytest.mark.parametrize("package, forbidden", [
    ("model_runtime", {"bpy", "bmesh", "mathutils", "bpy_extras", "torch", "training", "evaluation",
                       "phasebetween_addon", "tools", "tests"}),
    ("training", {"evaluation", "phasebetween_addon", "tools", "tests"}),
    ("evaluation", {"phasebetween_addon", "tools", "tests"}),
])
def test_no_import_against_the_direction(package, forbidden):
    """Also the imports inside functions, which the probes never run: the arrows point one way only."""
    found = {f: sorted(names & forbidden) for f, names in static_imports(REPO / package, package).items()}
    assert {f: n for f, n in found.items() if n} == {}


def test_the_static_scan_sees_lazy_and_relative_imports(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "sub" / "m.py").write_text("def f():\n    import torch.nn\n    from ..other import x\n    from . import y\n")
    assert static_imports(pkg, "pkg") == {"pkg/sub/m.py": {"torch", "pkg"}}
    assert {"pkg.other", "pkg.other.x", "pkg.sub.y"} <= imported_names(pkg / "sub" / "m.py", "pkg.sub")


@pytest.fixture(scope="module")
def evaluation_probe(tmp_path_factory):
    return probe(REPO, EVALUATION_BLOCKED, EVALUATION_MODULES, tmp_path_factory.mktemp("cwd"))


def test_walk_finds_the_evaluation_modules():
    assert {"evaluation.metrics", "evaluation.baselines", "evaluation.scoring"} <= set(EVALUATION_MODULES)


@pytest.mark.parametrize("module", EVALUATION_MODULES)
def test_evaluation_module_imports_without_bpy_and_torch(evaluation_probe, module):
    assert evaluation_probe["errors"][module] is None, evaluation_probe["errors"][module]
    assert evaluation_probe["leaked"] == []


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
