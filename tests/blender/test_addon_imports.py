"""The add-on's imports: the runtime through ordinary static imports in one module, no lookups by string."""
from __future__ import annotations

import ast

from tests.blender.conftest import REPO

ADDON = REPO / "phasebetween_addon"
BRIDGE = "runtime_bridge.py"


def _imports(path):
    """(module, level, names) of every import statement of a source file."""
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, 0, ()
        elif isinstance(node, ast.ImportFrom):
            yield node.module or "", node.level, tuple(a.name for a in node.names)


def test_only_the_bridge_imports_the_runtime_and_nothing_looks_modules_up_by_string():
    sources = sorted(ADDON.glob("*.py"))
    assert len(sources) > 20
    for path in sources:
        for module, _level, _names in _imports(path):
            assert module.split(".")[0] != "importlib", f"{path.name} imports importlib"
            if path.name != BRIDGE:
                assert module.split(".")[0] != "model_runtime", f"{path.name} imports the runtime directly"
        text = path.read_text()
        for lookup in ("import_module(", "find_spec(", "__import__("):
            assert lookup not in text, f"{path.name} looks a module up by string ({lookup})"


def test_the_bridge_imports_the_same_modules_in_the_extension_and_the_repository():
    imports = [(m, level, names) for m, level, names in _imports(ADDON / BRIDGE) if "model_runtime" in m]
    vendored = sorted(n for m, level, names in imports if level == 1 for n in names)
    top_level = sorted(n for m, level, names in imports if level == 0 for n in names)
    assert vendored == top_level and "retarget" in vendored


def test_the_runtime_modules_the_addon_uses_are_the_runtime_package(addon):
    import model_runtime.quat
    import model_runtime.retarget

    from phasebetween_addon import rig_io, rig_math, runtime_bridge

    assert rig_math.quat is model_runtime.quat and rig_io.retarget is model_runtime.retarget
    assert runtime_bridge.InputError is model_runtime.errors.InputError    # one exception class, caught everywhere
