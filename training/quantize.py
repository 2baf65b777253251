"""Quantize the exported in-betweener: int8 weights and activations for the hidden expert layers.

    python -m training.quantize [--src phasebetween_addon/models/phasebetween.onnx]
                                [--out build/int8/phasebetween.onnx] [--layers l1,l2]

The network is memory-bound on a CPU: every step reads all experts' weights. Each chosen expert-blended layer
``y = x @ W`` (x (B, in) float32, W (in, experts*out), docs/network.md §Training speed on a CPU) becomes

    s   = max(|x|, axis=1) / 127                          (B, 1)   one scale per row
    x_q = round(x / s) + 128                              (B, in)  uint8, zero point 128 (symmetric)
    y   = MatMulInteger(x_q, W_q, 128) * s * w            (B, experts*out)

with ``W_q = round(W / w)`` int8 and ``w = max(|W|, axis=0) / 127`` one scale per output column. Only standard
ONNX operators (opset 17), so every onnxruntime the extension bundles runs it; uint8 activations with a
constant zero point take onnxruntime's fast u8s8 kernel. The scale is per row, never per batch, so a gap's
result does not depend on the other gaps filled with it (onnxruntime's ``quantize_dynamic`` uses one scale
for the whole batch). The output layer ``l3`` stays float32 by default: its quantization noise goes straight
into the pose and shows as foot skate (docs/evaluation.md §int8 model). The gating network stays float32.

The quantized file keeps the source's metadata, adds ``precision`` to its info and is stamped with its
weights hash (model_runtime.integrity). ``tools/int8_gate.py`` decides whether it may ship: today it does not
(docs/evaluation.md §int8 model), so the extension ships the float32 model.
"""
from __future__ import annotations

import argparse
import json
import pathlib

import numpy as np

REPO = pathlib.Path(__file__).resolve().parents[1]
MODELS = REPO / "phasebetween_addon" / "models"
SHIPPED_MODEL = MODELS / "phasebetween.onnx"
DEFAULT_OUT = REPO / "build" / "int8" / "phasebetween.onnx"
DEFAULT_LAYERS = ("l1", "l2")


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


def _int8_nodes(oh, tp, x: str, weight: str, out: str, p: str) -> list:
    """The nodes computing ``out = x @ weight`` from ``weight + '_q'`` (int8) and ``weight + '_scale'``."""
    return [
        oh.make_node("Abs", [x], [p + "abs"]),
        oh.make_node("ReduceMax", [p + "abs"], [p + "amax"], axes=[1], keepdims=1),
        oh.make_node("Max", [p + "amax", p + "eps"], [p + "amax_eps"]),
        oh.make_node("Div", [p + "amax_eps", p + "c127"], [p + "scale"]),
        oh.make_node("Div", [x, p + "scale"], [p + "x_scaled"]),
        oh.make_node("Round", [p + "x_scaled"], [p + "x_round"]),
        oh.make_node("Clip", [p + "x_round", p + "cm127", p + "c127"], [p + "x_clip"]),
        oh.make_node("Add", [p + "x_clip", p + "c128"], [p + "x_shift"]),
        oh.make_node("Cast", [p + "x_shift"], [p + "x_q"], to=tp.UINT8),
        oh.make_node("MatMulInteger", [p + "x_q", weight + "_q", p + "zero"], [p + "acc"]),
        oh.make_node("Cast", [p + "acc"], [p + "acc_f"], to=tp.FLOAT),
        oh.make_node("Mul", [p + "acc_f", p + "scale"], [p + "row_scaled"]),
        oh.make_node("Mul", [p + "row_scaled", weight + "_scale"], [out]),
    ]


def quantize_model(src: pathlib.Path, out: pathlib.Path, layers=DEFAULT_LAYERS) -> dict:
    """Write the int8 version of the model ``src`` to ``out``; returns its info dict. Raises ValueError when a
    layer is not in the model."""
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
        W_q, w = quantize_weights(nh.to_array(inits[weight]))
        p = f"/int8/{layer}/"
        m.graph.initializer.remove(inits[weight])
        m.graph.initializer.extend([
            nh.from_array(W_q, weight + "_q"), nh.from_array(w, weight + "_scale"),
            nh.from_array(np.array(127.0, np.float32), p + "c127"),
            nh.from_array(np.array(-127.0, np.float32), p + "cm127"),
            nh.from_array(np.array(128.0, np.float32), p + "c128"),
            nh.from_array(np.array(1e-8, np.float32), p + "eps"),
            nh.from_array(np.array(128, np.uint8), p + "zero")])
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
    info["precision"] = (f"int8 weights and per-row int8 activations in {', '.join(found)}; "
                         "float32 elsewhere (gating, output layer)")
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
    ap.add_argument("--src", type=pathlib.Path, default=SHIPPED_MODEL, help="float32 model (default: the shipped one)")
    ap.add_argument("--out", type=pathlib.Path, default=DEFAULT_OUT)
    ap.add_argument("--layers", default=",".join(DEFAULT_LAYERS), help="expert layers to quantize (l1,l2,l3)")
    a = ap.parse_args(argv)
    info = quantize_model(a.src, a.out, tuple(x for x in a.layers.split(",") if x))
    print(f"{a.out}: {a.out.stat().st_size / 1e6:.1f} MB ({info['precision']})")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
