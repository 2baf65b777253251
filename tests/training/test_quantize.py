"""training.quantize on the shipped model: a smaller graph of standard operators that every bundled
onnxruntime loads, whose rows do not depend on each other, close to the float32 model step by step, and
accepted by the runtime like any model."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import onnx
import pytest

from model_runtime import GapRequest, motion
from model_runtime.inbetween import Inbetweener
from model_runtime.session import ModelSession
from training import bvh
from training import quantize

REPO = Path(__file__).resolve().parents[2]
SHIPPED = REPO / "phasebetween_addon" / "models" / "phasebetween.onnx"
WALK = REPO / "tests" / "fixtures" / "walk.bvh"


@pytest.fixture(scope="module")
def int8_path(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("int8") / "phasebetween.onnx"
    quantize.quantize_model(SHIPPED, out)
    return out


@pytest.fixture(scope="module")
def walk_gap():
    m = motion.from_bvh(bvh.read_bvh(WALK))
    q, hips = m.local_rot.astype(np.float64), m.world_pos[:, 0].astype(np.float64)
    return GapRequest(q[10], hips[10], q[70], hips[70], 2.0)


@pytest.fixture(scope="module")
def recorded_inputs(walk_gap):
    """The network inputs (steps, INPUT.size) of a real float32 fill of the fixture walk."""
    ib = Inbetweener.load(SHIPPED, threads=1)
    rec, run = [], ib.session.run
    ib.session.run = lambda X: (rec.append(np.array(X)), run(X))[1]
    ib.fill([walk_gap], 30.0)
    return np.concatenate(rec).astype(np.float32)


def test_only_standard_operators_within_the_oldest_bundled_onnxruntime(int8_path):
    m = onnx.load(str(int8_path))
    assert m.ir_version <= 10                                   # onnxruntime 1.18 (Windows) loads IR <= 10
    assert {o.domain for o in m.opset_import} <= {"", "ai.onnx"}
    assert max(o.version for o in m.opset_import) <= 21
    ops = {n.op_type for n in m.graph.node}
    assert "MatMulInteger" in ops and all(n.domain in ("", "ai.onnx") for n in m.graph.node)


def test_the_hidden_layers_are_int8_and_the_file_is_smaller(int8_path):
    m = onnx.load(str(int8_path))
    types = {i.name: i.data_type for i in m.graph.initializer}
    assert types["model.l1.W_q"] == types["model.l2.W_q"] == onnx.TensorProto.INT8
    assert types["model.l3.W"] == onnx.TensorProto.FLOAT and "model.l1.W" not in types
    assert int8_path.stat().st_size < 0.6 * SHIPPED.stat().st_size


def test_rows_do_not_depend_on_each_other(int8_path, recorded_inputs):
    """One scale per row: a gap's result is the same whichever other gaps share the batch."""
    s = ModelSession(int8_path, threads=1)
    X = recorded_inputs[::7][:16]
    batched = s.run(X)
    single = np.concatenate([s.run(X[i:i + 1]) for i in range(len(X))])
    assert np.abs(batched - single).max() <= 1e-5
    shuffled = s.run(X[::-1])[::-1]
    assert np.abs(batched - shuffled).max() <= 1e-5


def test_each_step_is_close_to_float32(int8_path, recorded_inputs):
    fp32, int8 = ModelSession(SHIPPED, threads=1), ModelSession(int8_path, threads=1)
    y32, y8 = fp32.run(recorded_inputs), int8.run(recorded_inputs)
    err = np.abs(y8 - y32) / (np.std(y32, axis=0) + 1e-6)
    assert err.mean() < 0.02                                    # measured 0.006 on validation rollouts
    assert not np.array_equal(y8, y32)                          # it really is another graph


def test_the_runtime_accepts_it_with_its_weights_hash(int8_path, walk_gap):
    ib = Inbetweener.load(int8_path, threads=1)
    assert ib.session.weights_verified and "int8" in ib.info["precision"]
    (res,) = ib.fill([walk_gap], 30.0)
    assert res.local_rot.shape == (59, 21, 4) and np.all(np.isfinite(res.local_rot))


def test_an_unknown_layer_is_refused(tmp_path):
    with pytest.raises(ValueError, match="no expert layer"):
        quantize.quantize_model(SHIPPED, tmp_path / "x.onnx", layers=("l9",))
