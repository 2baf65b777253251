"""Quantize the exported in-betweener: int8 weights and activations for the hidden expert layers.

    python -m training.quantize [--src phasebetween_addon/models/float32/phasebetween.onnx]
                                [--out build/int8/phasebetween.onnx] [--layers l1,l2] [--no-calibration]

The network is memory-bound on a CPU: every step reads all experts' weights. Each chosen expert-blended layer
``y = x @ W`` (x (B, in) float32, W (in, experts*out), docs/network.md §Training speed on a CPU) becomes

    lo = min(x, axis=1);  s = (max(x, axis=1) - lo) / 127                  (B, 1)   per row
    c  = round((x - lo) / s)                              (B, in)  uint8 codes 0..127, zero point 0
    r  = x - (lo + s * c)                                 (B, in)  what the codes leave over; coded the same
                                                                   way: lo_r, s_r, c_r
    x @ W ≈ (s * (c @ W_q) + s_r * (c_r @ W_q)) * w + (lo + lo_r) * colsum(W_q * w)

with ``W_q`` int8 and ``w = max(|W|, axis=0) / 127`` one scale per output column. ``c`` and ``c_r`` go through
one MatMulInteger as 2B rows, so the int8 weights are read once.

- **7-bit codes.** On x86 CPUs without VNNI (AVX2), onnxruntime's fast u8s8 kernel adds pairs of
  uint8 × int8 products in int16 and saturates: with 8-bit codes about 1 % of the outputs came out wrong, by
  up to 10^5 in integer units. Codes up to 127 cannot overflow (2 · 127 · 127 < 2^15), so every CPU computes
  the same exact integer product.
- **Residual codes.** One set of 7-bit codes leaves an activation error as large as the weights' (the
  per-row range is set by a few large channels); the second set makes the activations about 14-bit for
  the price of a second row in the same MatMulInteger.
- **GPTQ rounding** (Frantar et al. 2023, with ``calibration``): the weights are rounded one input channel at
  a time and each channel's rounding error is spread over the channels not yet rounded, weighted by the
  inverse of the calibration inputs' second moment ``H = xᵀx / n``. On steps of other training takes it
  cut the weights' share of the layer error 3-5x.
- **Layers** (``DEFAULT_LAYERS``): ``l1`` and ``l2``. Quantizing the output layer ``l3`` as well halves the
  file again and the network step again, but moved the output 3.5x further from float32 (0.0023 against
  0.0007 output standard deviations) and failed the gate on 120-frame gaps (L2Q +1.0 % with history).

Calibration (``calibrate``): the float32 model's network inputs over 120-frame gaps the runtime fills on
training takes (never the validation split), two per take, and the input of each layer they lead to.
Without calibration (``--no-calibration``, ``calibration=None``) the weights are rounded to nearest.

Only standard ONNX operators (opset 17), so every onnxruntime the extension bundles runs it. The scale is per
row, never per batch, so a gap's result does not depend on the other gaps filled with it (onnxruntime's
``quantize_dynamic`` uses one scale for the whole batch). The gating network stays float32.

The quantized file keeps the source's metadata, adds ``precision`` to its info and is stamped with its
weights hash (model_runtime.integrity). ``tools/int8_gate.py`` decides whether it may ship
(docs/evaluation.md §int8 model).
"""
from __future__ import annotations

import argparse
import json
import pathlib

import numpy as np

REPO = pathlib.Path(__file__).resolve().parents[1]
MODELS = REPO / "phasebetween_addon" / "models"
FLOAT32_MODEL = MODELS / "float32" / "phasebetween.onnx"   # the training export (training.export_onnx)
DEFAULT_OUT = REPO / "build" / "int8" / "phasebetween.onnx"
DEFAULT_LAYERS = ("l1", "l2")
LEVELS = 127          # 7-bit activation codes 0..127 (module doc: why not 255)


def _layer_of(node) -> str | None:
    """'l1' for the node '/model/l1/MatMul' (the wide expert MatMul of layer l1), else None."""
    parts = node.name.split("/")
    if node.op_type == "MatMul" and len(parts) == 4 and parts[1] == "model" and parts[3] == "MatMul":
        return parts[2]
    return None


def quantize_weights(W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """W (in, out) float -> (W_q (in, out) int8, w (1, out) float32) with W ≈ W_q * w, symmetric per column."""
    w = np.maximum(np.abs(W).max(axis=0, keepdims=True), 1e-12) / 127.0
    return np.clip(np.round(W / w), -127, 127).astype(np.int8), w.astype(np.float32)


def gptq_round(W: np.ndarray, X: np.ndarray, w: np.ndarray, damp: float = 0.01) -> np.ndarray:
    """W (in, out), X (n, in) the layer's (quantized) calibration inputs, w (1, out) the column scales ->
    W_q (in, out) int8, rounded one input channel at a time with the error spread onto the later channels."""
    W = W.astype(np.float64).copy()
    H = X.T.astype(np.float64) @ X.astype(np.float64) / max(len(X), 1)
    H += damp * max(float(np.mean(np.diag(H))), 1e-12) * np.eye(len(H))
    U = np.linalg.cholesky(np.linalg.inv(H)).T          # upper factor of H^-1
    scale = w[0].astype(np.float64)
    Q = np.empty(W.shape, np.int8)
    for i in range(W.shape[0]):
        q = np.clip(np.round(W[i] / scale), -127, 127)
        Q[i] = q
        W[i + 1:] -= np.outer(U[i, i + 1:], (W[i] - q * scale) / U[i, i])
    return Q


def _codes(x: np.ndarray) -> np.ndarray:
    """x (n, in) -> what its per-row 7-bit codes stand for (n, in)."""
    lo = x.min(axis=1, keepdims=True)
    s = np.maximum(x.max(axis=1, keepdims=True) - lo, 1e-8) / LEVELS
    return np.round((x - lo) / s) * s + lo


def row_codes(x: np.ndarray) -> np.ndarray:
    """x (n, in) -> the value the graph's per-row codes and residual codes stand for (n, in) float64."""
    x = x.astype(np.float64)
    first = _codes(x)
    return first + _codes(x - first)


def layer_inputs(src: pathlib.Path, X: np.ndarray, layers=DEFAULT_LAYERS) -> dict:
    """X (n, INPUT.size) network inputs -> {layer: (n, in) float32 input of that expert layer}."""
    import onnx
    import onnxruntime as ort

    m = onnx.load(str(src))
    names = {_layer_of(n): n.input[0] for n in m.graph.node if _layer_of(n) in layers}
    for v in names.values():
        m.graph.output.append(onnx.helper.make_tensor_value_info(v, onnx.TensorProto.FLOAT, None))
    so = ort.SessionOptions()
    so.intra_op_num_threads = 1
    s = ort.InferenceSession(m.SerializeToString(), so, providers=["CPUExecutionProvider"])
    outs = s.run(list(names.values()), {s.get_inputs()[0].name: X.astype(np.float32)})
    return dict(zip(names, outs, strict=True))


def long_gaps(names: list[str]) -> list:
    """Two 120-frame GapRequests (3 frames in, and in the middle) of each prepared take in ``names`` that is at
    least 130 frames long (training.prepare's data)."""
    from model_runtime import GapRequest
    from training.prepare import default_out, load_prepared

    reqs = []
    for t in load_prepared(default_out(), names):
        q, h = t["std_local_rot"].astype(np.float64), t["std_world_pos"][:, 0].astype(np.float64)
        for s in ((3, len(q) // 2 - 60) if len(q) >= 130 else ()):
            reqs.append(GapRequest(q[s], h[s], q[s + 120], h[s + 120], 4.0))
    return reqs


def recorded_fill(ib, reqs: list) -> tuple[list, np.ndarray]:
    """(the results of ``ib.fill(reqs, 30.0)``, the network inputs it ran (steps, INPUT.size))."""
    recorded, run = [], ib.session.run
    ib.session.run = lambda X: (recorded.append(np.array(X)), run(X))[1]
    try:
        results = ib.fill(reqs, 30.0)
    finally:
        ib.session.run = run
    return results, np.concatenate(recorded)


def calibrate(src: pathlib.Path, n_takes: int = 30, seed: int = 1, layers=DEFAULT_LAYERS) -> dict:
    """{layer: (n, in) inputs} of the float32 model ``src`` over the ``long_gaps`` the runtime fills on
    ``n_takes`` training takes (prepared data, training.prepare; the validation split is never used)."""
    from model_runtime import Inbetweener
    from training.common import validation_names
    from training.prepare import default_out

    out = default_out()
    if not (out / "takes.json").is_file():
        raise SystemExit(f"quantize: calibration needs the prepared training data in {out} "
                         "(python -m training.prepare), or pass --no-calibration")
    val = validation_names()
    names = sorted(t["name"] for t in json.loads((out / "takes.json").read_text()) if t["name"] not in val)
    pick = [names[i] for i in np.random.default_rng(seed).choice(len(names), n_takes, replace=False)]
    ib = Inbetweener.load(src, threads=1)
    ib.max_gap_s = max(ib.max_gap_s, 4.0)
    _, X = recorded_fill(ib, long_gaps(pick))
    return layer_inputs(src, X, layers)


def _code_nodes(oh, tp, v: str, p: str, c: str) -> list:
    """Nodes for the per-row 7-bit codes of ``v`` (B, n): ``p+'q'`` uint8, ``p+'lo'`` and ``p+'scale'`` (B, 1),
    and ``p+'rec'`` = lo + scale * codes, the value they stand for; the constants are ``c+'levels'``, ``c+'c0'``
    and ``c+'eps'``."""
    return [
        oh.make_node("ReduceMin", [v], [p + "lo"], axes=[1], keepdims=1),
        oh.make_node("ReduceMax", [v], [p + "hi"], axes=[1], keepdims=1),
        oh.make_node("Sub", [p + "hi", p + "lo"], [p + "range"]),
        oh.make_node("Max", [p + "range", c + "eps"], [p + "range_eps"]),
        oh.make_node("Div", [p + "range_eps", c + "levels"], [p + "scale"]),
        oh.make_node("Sub", [v, p + "lo"], [p + "shift"]),
        oh.make_node("Div", [p + "shift", p + "scale"], [p + "scaled"]),
        oh.make_node("Round", [p + "scaled"], [p + "round"]),
        oh.make_node("Clip", [p + "round", c + "c0", c + "levels"], [p + "codes"]),
        oh.make_node("Cast", [p + "codes"], [p + "q"], to=tp.UINT8),
        oh.make_node("Mul", [p + "codes", p + "scale"], [p + "codes_scaled"]),
        oh.make_node("Add", [p + "codes_scaled", p + "lo"], [p + "rec"]),
    ]


def _int8_nodes(oh, tp, x: str, weight: str, out: str, p: str) -> list:
    """The nodes computing ``out = x @ W`` (module doc) from the initializers ``weight + '_q'`` (int8),
    ``weight + '_scale'`` and ``weight + '_colsum'``. The codes of x and those of what they leave over go
    through one MatMulInteger as 2B rows, so the int8 weights are read once per step."""
    a, b = p + "a/", p + "b/"
    nodes = _code_nodes(oh, tp, x, a, p)
    nodes += [oh.make_node("Sub", [x, a + "rec"], [p + "residual"])]
    nodes += _code_nodes(oh, tp, p + "residual", b, p)
    nodes += [
        oh.make_node("Concat", [a + "q", b + "q"], [p + "x_q"], axis=0),
        oh.make_node("MatMulInteger", [p + "x_q", weight + "_q", p + "zero"], [p + "acc"]),
        oh.make_node("Cast", [p + "acc"], [p + "acc_f"], to=tp.FLOAT),
        oh.make_node("Split", [p + "acc_f"], [a + "acc", b + "acc"], axis=0),
        oh.make_node("Mul", [a + "acc", a + "scale"], [a + "y"]),
        oh.make_node("Mul", [b + "acc", b + "scale"], [b + "y"]),
        oh.make_node("Add", [a + "y", b + "y"], [p + "y_codes"]),
        oh.make_node("Mul", [p + "y_codes", weight + "_scale"], [p + "dequant"]),
        oh.make_node("Add", [a + "lo", b + "lo"], [p + "lo"]),
        oh.make_node("Mul", [p + "lo", weight + "_colsum"], [p + "offset"]),
        oh.make_node("Add", [p + "dequant", p + "offset"], [out]),
    ]
    return nodes


def quantize_model(src: pathlib.Path, out: pathlib.Path, layers=DEFAULT_LAYERS,
                   calibration: dict | None = None) -> dict:
    """Write the int8 version of the model ``src`` to ``out``; returns its info dict. With ``calibration``
    ({layer: (n, in) inputs of the layer}, ``calibrate``) the weights are rounded by GPTQ, without it to
    nearest. Raises ValueError when a layer is not in the model."""
    import onnx
    from onnx import TensorProto, helper as oh, numpy_helper as nh

    from model_runtime import contract, integrity

    m = onnx.load(str(src))
    inits = {i.name: i for i in m.graph.initializer}
    found, nodes = [], []
    for node in m.graph.node:
        layer = _layer_of(node)
        if layer not in layers:
            nodes.append(node)
            continue
        x, weight = node.input
        W = nh.to_array(inits[weight])
        p = f"/int8/{layer}/"
        consts = {"levels": np.array(LEVELS, np.float32), "c0": np.array(0.0, np.float32),
                  "eps": np.array(1e-8, np.float32), "zero": np.array(0, np.uint8)}
        W_q, w = quantize_weights(W)
        if calibration is not None and layer in calibration:
            W_q = gptq_round(W, row_codes(calibration[layer]), w)
        colsum = (W_q.astype(np.float64) * w).sum(axis=0, keepdims=True).astype(np.float32)
        m.graph.initializer.remove(inits[weight])
        m.graph.initializer.extend([nh.from_array(W_q, weight + "_q"), nh.from_array(w, weight + "_scale"),
                                    nh.from_array(colsum, weight + "_colsum")]
                                   + [nh.from_array(v, p + k) for k, v in consts.items()])
        nodes += _int8_nodes(oh, TensorProto, x, weight, node.output[0], p)
        found.append(layer)
    missing = sorted(set(layers) - set(found))
    if missing:
        has = sorted(set(filter(None, map(_layer_of, m.graph.node))))
        raise ValueError(f"{src.name}: no expert layer {missing} (has {has})")
    del m.graph.node[:]
    m.graph.node.extend(nodes)
    meta = {p.key: p.value for p in m.metadata_props}
    info = json.loads(meta[contract.KEY_INFO])
    rounding = "GPTQ-rounded" if calibration is not None else "round-to-nearest"
    rest = ", ".join(n for n, skip in (("gating", False), ("output layer", "l3" in found)) if not skip)
    info["precision"] = (f"{rounding} int8 weights and per-row 7-bit codes plus residual codes of the "
                         f"activations in {', '.join(found)}; float32 elsewhere ({rest})")
    info["quantized_from"] = src.name
    for p in m.metadata_props:
        if p.key == contract.KEY_INFO:
            p.value = json.dumps(info, sort_keys=True)
    onnx.checker.check_model(m)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".tmp")
    tmp.write_bytes(integrity.stamped(m.SerializeToString()))
    tmp.replace(out)
    return info


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--src", type=pathlib.Path, default=FLOAT32_MODEL,
                    help="float32 model (default: the training export)")
    ap.add_argument("--out", type=pathlib.Path, default=DEFAULT_OUT)
    ap.add_argument("--layers", default=",".join(DEFAULT_LAYERS), help="expert layers to quantize (l1,l2,l3)")
    ap.add_argument("--no-calibration", action="store_true",
                    help="quantize every channel and round to nearest (needs no training data)")
    a = ap.parse_args(argv)
    layers = tuple(x for x in a.layers.split(",") if x)
    cal = None if a.no_calibration else calibrate(a.src, layers=layers)
    info = quantize_model(a.src, a.out, layers, cal)
    print(f"{a.out}: {a.out.stat().st_size / 1e6:.1f} MB ({info['precision']})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
