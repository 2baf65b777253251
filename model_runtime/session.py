"""Load the ONNX model with onnxruntime (imported lazily) and check it against this code.

``DEFAULT_MODEL_PATH``: the shipped model, ``models/phasebetween.onnx`` beside the
vendored runtime inside the installed extension, else the repository layout
``phasebetween_addon/models/phasebetween.onnx``.
"""
from __future__ import annotations

import os
import pathlib

import numpy as np

from . import contract, features, integrity
from .errors import ModelError, RuntimeUnavailableError

_HERE = pathlib.Path(__file__).resolve().parent
MODEL_FILE = "phasebetween.onnx"
DEFAULT_THREADS = 1
"""onnxruntime intra-op threads unless the user asks for more: on a 2-core machine a second thread made the
99th-percentile step 1.5-3.5x slower (and beside a busy core far worse) for no gain in the median
(tools/bench_threads.py, docs/architecture.md §Threads)."""
_CANDIDATES = (
    _HERE.parent / "models" / MODEL_FILE,                         # installed: <extension>/model_runtime + models/
    _HERE.parent / "phasebetween_addon" / "models" / MODEL_FILE,  # repository layout
)


def default_model_path() -> pathlib.Path:
    """The first candidate that exists, else the repository location (for the error message)."""
    for c in _CANDIDATES:
        if c.is_file():
            return c
    return _CANDIDATES[-1]


DEFAULT_MODEL_PATH = default_model_path()


def require_model_file(path: str | os.PathLike | None = None) -> pathlib.Path:
    """The model file's path (None = the shipped model), or ModelError when there is no such file."""
    path = pathlib.Path(default_model_path() if path is None else path)
    if not path.is_file():
        raise ModelError(f"model file not found: {path}. Reinstall the extension (it ships the model) "
                         "or choose an existing .onnx model file.")
    return path


def import_onnxruntime():
    """Import onnxruntime or raise RuntimeUnavailableError saying how to get it."""
    try:
        import onnxruntime
    except ImportError as e:
        raise RuntimeUnavailableError(
            f"onnxruntime cannot be imported ({e}). PhaseBetween runs its model with onnxruntime: "
            "reinstall the extension for your platform (it bundles the onnxruntime wheel) or "
            "`pip install onnxruntime` into Blender's Python.") from None
    return onnxruntime


def session_options(ort, threads: int):
    """The onnxruntime SessionOptions of every PhaseBetween graph: ``threads`` intra-op threads, sequential."""
    so = ort.SessionOptions()
    so.intra_op_num_threads = max(1, int(threads))
    so.inter_op_num_threads = 1
    so.execution_mode = ort.ExecutionMode.ORT_SEQUENTIAL
    so.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
    so.log_severity_level = 3
    # no busy-waiting worker threads: each run is followed by numpy work on the calling thread (and Blender
    # shares the machine); measured no slower at 1-2 threads, much faster when the CPU is contended
    so.add_session_config_entry("session.intra_op.allow_spinning", "0")
    return so


class ModelSession:
    """An onnxruntime session over a checked PhaseBetween model.

    run(X (B, INPUT.size) float32) -> Y (B, OUTPUT.size) float32.
    Attributes: path, styles (tuple), info (dict), contract (dict), n_experts, weights_verified (bool: the
    file carries a weights hash and its weights match it; a file whose weights do not match is refused).
    """

    def __init__(self, path: str | os.PathLike | None = None, threads: int = DEFAULT_THREADS):
        self.path = path = require_model_file(path)
        ort = import_onnxruntime()
        so = session_options(ort, threads)
        try:
            self._sess = ort.InferenceSession(str(path), sess_options=so, providers=["CPUExecutionProvider"])
        except Exception as e:  # onnxruntime raises its own exception types (InvalidProtobuf, Fail, ...)
            msg = str(e).strip().splitlines()[0][:300] if str(e).strip() else type(e).__name__
            raise ModelError(f"model file {path} is not a loadable ONNX model (corrupt, truncated or not ONNX): "
                             f"{msg}. Reinstall the extension or re-export the model.") from None
        meta = dict(self._sess.get_modelmeta().custom_metadata_map)
        checked = contract.check_metadata(meta, where=f"model {path.name}")
        self.styles: tuple[str, ...] = checked["styles"]
        self.info: dict = checked["info"]
        self.contract: dict = checked["contract"]
        self.weights_verified = self._check_weights(meta.get(integrity.KEY_WEIGHTS_SHA256))
        self._check_io()

    def _check_weights(self, expected: str | None) -> bool:
        """Compare the file's weights with the hash it carries; False when it carries none."""
        if expected is None:
            return False
        try:
            actual = integrity.weights_sha256(self.path.read_bytes())
        except (OSError, integrity.WireFormatError) as e:
            raise ModelError(f"model {self.path.name}: its weights cannot be read ({e}); the file is damaged. "
                             "Reinstall the extension or re-export the model.") from None
        if actual != expected:
            raise ModelError(f"model {self.path.name} is damaged: its weights do not match the hash it was exported "
                             f"with (sha256 {actual[:12]}... instead of {expected[:12]}...). Reinstall the extension "
                             "(it ships the model) or export the model again.")
        return True

    def _check_io(self):
        ins = {i.name: i for i in self._sess.get_inputs()}
        outs = {o.name: o for o in self._sess.get_outputs()}
        where = f"model {self.path.name}"
        if list(ins) != [contract.INPUT_NAME]:
            raise ModelError(f"{where}: inputs {list(ins)}, expected ['{contract.INPUT_NAME}']; re-export the model.")
        for name in (contract.OUTPUT_NAME, contract.GATING_NAME):
            if name not in outs:
                raise ModelError(f"{where}: no output '{name}' (has {list(outs)}); re-export the model.")
        for name, obj, size in ((contract.INPUT_NAME, ins[contract.INPUT_NAME], features.INPUT.size),
                                (contract.OUTPUT_NAME, outs[contract.OUTPUT_NAME], features.OUTPUT.size)):
            shape = obj.shape
            if len(shape) != 2 or shape[1] != size:
                raise ModelError(f"{where}: '{name}' has shape {shape}, expected (batch, {size}); re-export the model.")
        g = outs[contract.GATING_NAME].shape
        self.n_experts = g[1] if len(g) == 2 and isinstance(g[1], int) else None

    def run(self, X: np.ndarray) -> np.ndarray:
        """(B, INPUT.size) -> (B, OUTPUT.size) float32."""
        return self._sess.run([contract.OUTPUT_NAME], {contract.INPUT_NAME: np.ascontiguousarray(X, np.float32)})[0]
