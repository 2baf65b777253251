"""training.quantize on the float32 training export: a smaller graph of standard operators that every bundled
onnxruntime loads, whose integer products are exact on every CPU, whose rows do not depend on each other,
close to the float32 model step by step (closer still with calibrated rounding), and accepted by the runtime
like any model."""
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
FLOAT32 = REPO / "phasebetween_addon" / "models" / "float32" / "phasebetween.onnx"
WALK, RUN, WAVE = (REPO / "tests" / "fixtures" / f"{n}.bvh" for n in ("walk", "run", "wave"))


@pytest.fixture(scope="module")
def int8_path(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("int8") / "phasebetween.onnx"
    quantize.quantize_model(FLOAT32, out)
    return out


def _walk_gaps(starts, frames=60, take=WALK):
    m = motion.from_bvh(bvh.read_bvh(take))
    q, hips = m.local_rot.astype(np.float64), m.world_pos[:, 0].astype(np.float64)
    return [GapRequest(q[s], hips[s], q[s + frames], hips[s + frames], frames / 30.0) for s in starts]


def _recorded(gaps):
    """The network inputs (steps, INPUT.size) of a real float32 fill of ``gaps``."""
    return quantize.recorded_fill(Inbetweener.load(FLOAT32, threads=1), gaps)[1].astype(np.float32)


@pytest.fixture(scope="module")
def walk_gap():
    return _walk_gaps([10])[0]


@pytest.fixture(scope="module")
def recorded_inputs(walk_gap):
    return _recorded([walk_gap])


def test_only_standard_operators_within_the_oldest_bundled_onnxruntime(int8_path):
    m = onnx.load(str(int8_path))
    assert m.ir_version <= 10                                   # onnxruntime 1.18 (Windows) loads IR <= 10
    assert {o.domain for o in m.opset_import} <= {"", "ai.onnx"}
    assert max(o.version for o in m.opset_import) <= 21
    ops = {n.op_type for n in m.graph.node}
    assert "MatMulInteger" in ops and all(n.domain in ("", "ai.onnx") for n in m.graph.node)


def test_the_chosen_layers_are_int8_and_the_file_is_smaller(int8_path):
    m = onnx.load(str(int8_path))
    types = {i.name: i.data_type for i in m.graph.initializer}
    for layer in ("l1", "l2", "l3"):
        if layer in quantize.DEFAULT_LAYERS:
            assert types[f"model.{layer}.W_q"] == onnx.TensorProto.INT8 and f"model.{layer}.W" not in types
        else:
            assert types[f"model.{layer}.W"] == onnx.TensorProto.FLOAT
    assert {"model.g1.weight", "model.g3.weight"} <= set(types)             # the gating stays float32
    assert int8_path.stat().st_size < 0.6 * FLOAT32.stat().st_size


def _layer_codes(x):
    """The graph's per-row 7-bit codes of x (n, in) and of their residual: [(codes, lo, scale)] * 2."""
    out = []
    for _ in range(2):
        lo = x.min(axis=1, keepdims=True)
        s = np.maximum(x.max(axis=1, keepdims=True) - lo, 1e-8) / quantize.LEVELS
        c = np.clip(np.round((x - lo) / s), 0, quantize.LEVELS)
        out.append((c, lo, s))
        x = x - (c * s + lo)
    return out


def test_the_integer_products_are_exact(int8_path, recorded_inputs):
    """The layer output equals the exact integer arithmetic of its codes and weights. With 8-bit codes,
    onnxruntime's u8s8 kernel on AVX2 CPUs saturates its int16 pair sums and gets about 1 % of the outputs
    wrong by up to 1e5 (integer units); 7-bit codes cannot overflow."""
    from onnx import numpy_helper as nh

    layer = quantize.DEFAULT_LAYERS[0]
    m = onnx.load(str(int8_path))
    inits = {i.name: nh.to_array(i) for i in m.graph.initializer}
    mm = next(n for n in m.graph.node if n.op_type == "MatMulInteger" and f"/{layer}/" in n.output[0])
    acc = mm.output[0]
    x_name = next(n.input[0] for n in onnx.load(str(FLOAT32)).graph.node if quantize._layer_of(n) == layer)
    for name, dtype in ((acc, onnx.TensorProto.INT32), (x_name, onnx.TensorProto.FLOAT)):
        m.graph.output.append(onnx.helper.make_tensor_value_info(name, dtype, None))
    import onnxruntime as ort
    s = ort.InferenceSession(m.SerializeToString(), providers=["CPUExecutionProvider"])
    got, x = s.run([acc, x_name], {s.get_inputs()[0].name: recorded_inputs})
    (c1, _, _), (c2, _, _) = _layer_codes(x.astype(np.float32))
    W_q = inits[f"model.{layer}.W_q"].astype(np.int64)
    exact = np.concatenate([c1, c2]).astype(np.int64) @ W_q
    assert c1.max() <= 127 and got.shape == exact.shape
    assert np.array_equal(got, exact)


def test_calibrated_rounding_is_closer_on_steps_it_was_not_calibrated_on(tmp_path, recorded_inputs):
    """GPTQ rounding fitted to the layer inputs of gaps of other takes (a run and a wave) beats rounding to
    nearest on the walk."""
    gaps = [g for n in (30, 45, 60) for take in (RUN, WAVE) for g in _walk_gaps(range(0, 100 - n, 8), n, take)]
    calib_inputs = _recorded(gaps)
    calibration = quantize.layer_inputs(FLOAT32, calib_inputs)
    assert set(calibration) == set(quantize.DEFAULT_LAYERS)
    nearest, gptq = tmp_path / "nearest.onnx", tmp_path / "gptq.onnx"
    quantize.quantize_model(FLOAT32, nearest)
    info = quantize.quantize_model(FLOAT32, gptq, calibration=calibration)
    assert "GPTQ" in info["precision"]
    y32 = ModelSession(FLOAT32, threads=1).run(recorded_inputs)
    std = np.std(y32, axis=0) + 1e-6
    err = {p.stem: (np.abs(ModelSession(p, threads=1).run(recorded_inputs) - y32) / std).mean()
           for p in (nearest, gptq)}
    assert err["gptq"] < 0.8 * err["nearest"], err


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
    fp32, int8 = ModelSession(FLOAT32, threads=1), ModelSession(int8_path, threads=1)
    y32, y8 = fp32.run(recorded_inputs), int8.run(recorded_inputs)
    err = np.abs(y8 - y32) / (np.std(y32, axis=0) + 1e-6)
    assert err.mean() < 0.01                    # measured 0.0013 (round to nearest) on validation rollouts
    assert not np.array_equal(y8, y32)                          # it really is another graph


def test_the_runtime_accepts_it_with_its_weights_hash(int8_path, walk_gap):
    ib = Inbetweener.load(int8_path, threads=1)
    assert ib.session.weights_verified and "int8" in ib.info["precision"]
    (res,) = ib.fill([walk_gap], 30.0)
    assert res.local_rot.shape == (59, 21, 4) and np.all(np.isfinite(res.local_rot))


def test_an_unknown_layer_is_refused(tmp_path):
    with pytest.raises(ValueError, match="no expert layer"):
        quantize.quantize_model(FLOAT32, tmp_path / "x.onnx", layers=("l9",))


@pytest.mark.parametrize("passes", [True, False])
def test_shipping_carries_out_the_verdict(tmp_path, int8_path, passes):
    """``tools/int8_gate.py --ship``: the int8 model when the gate passed, else the float32 one, with its card."""
    from tools import int8_gate

    shipped = tmp_path / "models" / "phasebetween.onnx"
    shipped.parent.mkdir()
    shipped.write_bytes(b"the previous model")
    int8_gate.ship(FLOAT32, int8_path, passes, shipped)
    assert shipped.read_bytes() == (int8_path if passes else FLOAT32).read_bytes()
    card = (shipped.parent / "MODEL_CARD.md").read_text()
    assert ("int8 ONNX" in card) == passes and ("fp32 ONNX" in card) != passes
    assert "Non-commercial" in card


def test_fine_tuning_refuses_a_quantized_model_and_names_the_float32_export(int8_path):
    from training import train_moe

    with pytest.raises(SystemExit, match="quantized model .* fine-tune from the float32 export .*float32/"):
        train_moe.starting_point(int8_path)
    state, info = train_moe.starting_point(FLOAT32)
    assert "l1.W" in state and info["epochs"] == 10
