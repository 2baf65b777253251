"""Every onnxruntime version a zip bundles (tools/build_addon.py TARGETS) runs the shipped models.

For each bundled version other than the dev environment's, its Linux wheel (build/wheels/linux-x64/,
downloaded from PyPI on the first run) is installed into a temporary folder, and a fresh interpreter
with that folder first on sys.path runs model_runtime's ModelSession / PhaseInitializer on every
model in phasebetween_addon/models/ (bpy, torch, sympy and coloredlogs unimportable: the zips do not
carry them). Its outputs must match this process's onnxruntime. The IR version / opset limits the
build checks (build_addon.MODEL_LIMITS) are measured here with probe models on both sides of them.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import onnx
import onnx.helper
import onnxruntime
import pytest

from tests.model_outputs import run_with_gating
from tools import build_addon

REPO = Path(__file__).resolve().parents[2]

MODELS = sorted((REPO / "phasebetween_addon" / "models").glob("*.onnx"))
BUNDLED = sorted({t.onnxruntime for t in build_addon.TARGETS.values()} - {onnxruntime.__version__},
                 key=lambda v: tuple(map(int, v.split("."))))
BLOCKED = "bpy,torch,sympy,coloredlogs"

RUN = r"""
import importlib.util, json, pathlib, sys
import numpy as np
spec = importlib.util.spec_from_file_location("blocker", sys.argv[1])
blocker = importlib.util.module_from_spec(spec)
spec.loader.exec_module(blocker)
blocker.install(sys.argv[2].split(","))
import onnxruntime
from model_runtime.phase_init import KEY_ROLE, ROLE, PhaseInitializer
from model_runtime.session import ModelSession
from tests.model_outputs import run_with_gating
job = json.loads(sys.argv[3])
X = np.load(job["inputs"])
out = {"version": onnxruntime.__version__, "file": onnxruntime.__file__}
for model in job["models"]:
    meta = onnxruntime.InferenceSession(model, providers=["CPUExecutionProvider"]).get_modelmeta().custom_metadata_map
    if meta.get(KEY_ROLE) == ROLE:
        np.save(job["out"] + pathlib.Path(model).stem + ".P.npy", PhaseInitializer(model, threads=1).predict(X))
    else:
        Y, G = run_with_gating(ModelSession(model, threads=1), X)
        np.save(job["out"] + pathlib.Path(model).stem + ".Y.npy", Y)
        np.save(job["out"] + pathlib.Path(model).stem + ".G.npy", G)
print(json.dumps(out))
"""

PROBE = r"""
import json, sys
import onnxruntime
loads = {}
for path in json.loads(sys.argv[1]):
    try:
        onnxruntime.InferenceSession(path, providers=["CPUExecutionProvider"])
        loads[path] = True
    except Exception:
        loads[path] = False
print(json.dumps(loads))
"""


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """version -> a folder holding onnxruntime==version, installed from its Linux x64 wheel."""
    folders = {}

    def install(version: str) -> Path:
        if version not in folders:
            wheel = build_addon.download_wheel("onnxruntime", version, "linux-x64",
                                               REPO / "build" / "wheels" / "linux-x64")
            target = tmp_path_factory.mktemp(f"onnxruntime-{version}")
            subprocess.run([sys.executable, "-m", "pip", "install", "--no-deps", "--no-index", "--target",
                            str(target), "--quiet", "--disable-pip-version-check", str(wheel)],
                           check=True, capture_output=True, timeout=300)
            folders[version] = target
        return folders[version]

    return install


def python_with(folder: Path, *args: str) -> str:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(folder), str(REPO)])}
    env.pop("PHASEBETWEEN_BLOCK_IMPORTS", None)
    proc = subprocess.run([sys.executable, "-c", *args], capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    return proc.stdout.strip().splitlines()[-1]


def inputs(n: int = 16) -> np.ndarray:
    from model_runtime import features

    return np.random.default_rng(7).normal(0.0, 1.0, (n, features.INPUT.size)).astype(np.float32)


def test_the_shipped_models_are_there():
    names = {m.name for m in MODELS}
    assert {"phasebetween.onnx", "phase_init.onnx"} <= names
    assert BUNDLED, "every zip bundles the dev onnxruntime: this file checks nothing"


@pytest.mark.parametrize("version", BUNDLED)
def test_the_bundled_onnxruntime_runs_the_shipped_models_like_the_dev_one(installed, tmp_path, version):
    from model_runtime.phase_init import KEY_ROLE, ROLE, PhaseInitializer
    from model_runtime.session import ModelSession

    folder = installed(version)
    X = inputs()
    np.save(tmp_path / "X.npy", X)
    job = {"inputs": str(tmp_path / "X.npy"), "models": [str(m) for m in MODELS], "out": str(tmp_path) + os.sep}
    ran = json.loads(python_with(folder, RUN, str(REPO / "tests" / "import_blocker.py"), BLOCKED, json.dumps(job)))
    assert ran["version"] == version and Path(ran["file"]).is_relative_to(folder)
    for model in MODELS:
        meta = onnxruntime.InferenceSession(str(model), providers=["CPUExecutionProvider"]) \
            .get_modelmeta().custom_metadata_map
        if meta.get(KEY_ROLE) == ROLE:
            here = {"P": PhaseInitializer(model, threads=1).predict(X)}
        else:
            here = dict(zip("YG", run_with_gating(ModelSession(model, threads=1), X), strict=False))
        for name, ours in here.items():
            theirs = np.load(tmp_path / f"{model.stem}.{name}.npy")
            assert theirs.shape == ours.shape and np.isfinite(theirs).all()
            scale = max(1.0, float(np.abs(ours).max()))
            assert float(np.abs(theirs - ours).max()) <= 1e-4 * scale, (model.name, name, version)


def probe_model(path: Path, ir: int, opset: int) -> str:
    graph = onnx.helper.make_graph([onnx.helper.make_node("Add", ["a", "a"], ["b"])], "probe",
                                   [onnx.helper.make_tensor_value_info("a", onnx.TensorProto.FLOAT, [1])],
                                   [onnx.helper.make_tensor_value_info("b", onnx.TensorProto.FLOAT, [1])])
    model = onnx.helper.make_model(graph, opset_imports=[onnx.helper.make_opsetid("", opset)])
    model.ir_version = ir
    onnx.save(model, str(path))
    return str(path)


@pytest.mark.parametrize("version", BUNDLED)
def test_the_model_limits_are_what_that_onnxruntime_loads(installed, tmp_path, version):
    ir, opset = build_addon.MODEL_LIMITS[version]
    probes = {(ir, opset): True, (ir + 1, opset): False, (ir, opset + 1): False}
    paths = {k: probe_model(tmp_path / f"probe_{k[0]}_{k[1]}.onnx", *k) for k in probes}
    loads = json.loads(python_with(installed(version), PROBE, json.dumps(list(paths.values()))))
    assert {k: loads[p] for k, p in paths.items()} == probes


def test_the_build_reads_ir_and_opset_and_refuses_what_a_platform_cannot_load(tiny_model_path, tmp_path):
    for model in MODELS:
        proto = onnx.load(str(model), load_external_data=False)
        opset = max(o.version for o in proto.opset_import if o.domain in ("", "ai.onnx"))
        assert build_addon.model_versions(model) == (proto.ir_version, opset)
        for platform in build_addon.TARGETS:
            build_addon.check_model_versions(model, platform)
    newer = tmp_path / "newer.onnx"
    proto = onnx.load(str(tiny_model_path))
    proto.ir_version = 11
    onnx.save(proto, str(newer))
    assert build_addon.model_versions(newer) == (11, build_addon.model_versions(tiny_model_path)[1])
    build_addon.check_model_versions(newer, "linux-x64")
    for platform in ("windows-x64", "macos-arm64"):
        with pytest.raises(build_addon.BuildError, match="loads IR version 10 and opset 21 at most"):
            build_addon.check_model_versions(newer, platform)
