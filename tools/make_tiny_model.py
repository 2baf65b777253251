"""Build a tiny, randomly initialised PhaseBetween model with the real layouts and ONNX contract.

    python tools/make_tiny_model.py --out PATH [--hidden 32 --experts 4 --seed 0]

Uses the ``onnx`` package and numpy only (no torch). The graph is the real
architecture at toy size: input normalisation, a gating network on
``features.GATING`` (-> softmax over experts, output ``G``), three expert-blended
layers with ELU on ``features.MAIN``, output de-normalisation (output ``Y``).

So that its outputs decode to a plausible motion, ``Y`` also gets a fixed linear
"hold the pose" skip from ``X``: the ego pose copies the current state, the goal
root/trajectory copy the input trajectory, the goal pose takes the target
rotations at the target positions, contacts copy the current contacts, phases
keep their vectors with A = 0.5 and f = 1 Hz. The random MoE adds noise of about
``--noise`` (0.01) in raw units. For runtime tests only: it has learnt nothing.
"""
from __future__ import annotations

import argparse
import pathlib

import numpy as np

from model_runtime import contract, features
from model_runtime.features import INPUT, OUTPUT

REPO = pathlib.Path(__file__).resolve().parents[1]

OPSET = 17


def _skip_and_bias() -> tuple[np.ndarray, np.ndarray]:
    """Linear skip P (INPUT.size, OUTPUT.size) and bias b (OUTPUT.size,) of the 'hold the pose' default."""
    P = np.zeros((INPUT.size, OUTPUT.size), np.float32)
    b = np.zeros(OUTPUT.size, np.float32)

    def copy(src: str, dst: str, src_items=None, dst_items=None, src_cols=None, dst_cols=None):
        ss, ds = INPUT.slot(src), OUTPUT.slot(dst)
        si = range(ss.count) if src_items is None else src_items
        di = range(ds.count) if dst_items is None else dst_items
        sc = range(ss.width) if src_cols is None else src_cols
        dc = range(ds.width) if dst_cols is None else dst_cols
        for i, o in zip(si, di, strict=False):
            for c, d in zip(sc, dc, strict=False):
                P[INPUT.offset(src) + i * ss.width + c, OUTPUT.offset(dst) + o * ds.width + d] = 1.0

    def bias(dst: str, values):
        s = OUTPUT.slot(dst)
        b[OUTPUT.offset(dst):OUTPUT.offset(dst) + s.size] = np.tile(np.asarray(values, np.float32), s.count)

    pivot = features.TRAJ_KEYS // 2
    # root.ego / traj.ego: stand still, facing forward (pos 0, fwd (0, 1), vel 0)
    bias("root.ego", [0, 0, 0, 1, 0, 0])
    bias("traj.ego", [0, 0, 0, 1, 0, 0])
    # root.goal / traj.goal: the input trajectory's pivot and future keys (already in G)
    pairs = [(pivot, 0, "root.goal")] + [(pivot + 1 + k, k, "traj.goal") for k in range(features.FUTURE_KEYS)]
    for k_in, k_out, dst in pairs:
        for j, src in enumerate(("traj.pos", "traj.dir", "traj.vel")):
            copy(src, dst, [k_in], [k_out], [0, 1], [2 * j, 2 * j + 1])
    for part in ("pos", "fwd", "up", "vel"):
        copy(f"state.{part}", f"pose.ego.{part}")
    copy("target.fwd", "pose.goal.fwd")
    copy("target.up", "pose.goal.up")
    copy("contacts", "contacts", [features.PAST_KEYS - 1], [0])
    C = features.PHASE_CHANNELS
    for k in range(features.PAST_KEYS):
        copy("phase", "phase", [(pivot + k) * C + c for c in range(C)], [k * C + c for c in range(C)], [0, 1], [0, 1])
    bias("phase", [0, 0, 0.5, 1.0])
    return P, b


def build(hidden: int = 32, experts: int = 4, gating_hidden: int | None = None, seed: int = 0,
          noise: float = 0.01):
    import onnx
    from onnx import TensorProto, helper, numpy_helper

    rng = np.random.default_rng(seed)
    gh = gating_hidden or hidden
    n_main, n_gate = features.MAIN.stop - features.MAIN.start, features.GATING.stop - features.GATING.start
    inits, nodes = [], []

    def const(name, arr):
        inits.append(numpy_helper.from_array(np.asarray(arr), name))
        return name

    def uniform(shape, fan_in, fan_out):
        bound = np.sqrt(6.0 / (fan_in + fan_out))
        return rng.uniform(-bound, bound, size=shape).astype(np.float32)

    def node(op, ins, outs, **kw):
        nodes.append(helper.make_node(op, ins, outs, **kw))
        return outs[0]

    const("x_mean", np.zeros(INPUT.size, np.float32))
    const("x_std", np.ones(INPUT.size, np.float32))
    xn = node("Div", [node("Sub", ["X", "x_mean"], ["x_centred"]), "x_std"], ["x_norm"])
    for name, sl in (("main", features.MAIN), ("gate", features.GATING)):
        const(f"{name}_starts", np.array([sl.start], np.int64))
        const(f"{name}_ends", np.array([sl.stop], np.int64))
    const("axis1", np.array([1], np.int64))
    xm = node("Slice", [xn, "main_starts", "main_ends", "axis1"], ["x_main"])
    xg = node("Slice", [xn, "gate_starts", "gate_ends", "axis1"], ["x_gate"])

    # gating network 130 -> gh -> gh -> experts, softmax
    h = xg
    dims = [n_gate, gh, gh, experts]
    for i in range(3):
        w = const(f"gate_w{i}", uniform((dims[i], dims[i + 1]), dims[i], dims[i + 1]))
        bb = const(f"gate_b{i}", np.zeros(dims[i + 1], np.float32))
        h = node("Add", [node("MatMul", [h, w], [f"gate_mm{i}"]), bb], [f"gate_lin{i}"])
        if i < 2:
            h = node("Elu", [h], [f"gate_h{i}"])
    g = node("Softmax", [h], ["G"], axis=-1)
    const("g_shape", np.array([0, experts, 1], np.int64))
    g3 = node("Reshape", [g, "g_shape"], ["g3"])

    # three expert-blended layers: sum_e g_e (z W_e + b_e), as one GEMM + reshape + weighted sum
    z = xm
    dims = [n_main, hidden, hidden, OUTPUT.size]
    for i in range(3):
        din, dout = dims[i], dims[i + 1]
        W = uniform((experts, din, dout), din, dout)
        w_all = const(f"exp_w{i}", np.ascontiguousarray(W.transpose(1, 0, 2).reshape(din, experts * dout)))
        b_all = const(f"exp_b{i}", np.zeros((experts, dout), np.float32))
        shape = const(f"exp_shape{i}", np.array([0, experts, dout], np.int64))
        zz = node("Reshape", [node("MatMul", [z, w_all], [f"exp_mm{i}"]), shape], [f"exp_r{i}"])
        zz = node("ReduceSum", [node("Mul", [zz, g3], [f"exp_g{i}"]), "axis1"], [f"exp_s{i}"], keepdims=0)
        z = node("Add", [zz, node("MatMul", [g, b_all], [f"exp_bias{i}"])], [f"exp_lin{i}"])
        if i < 2:
            z = node("Elu", [z], [f"exp_h{i}"])

    P, bias = _skip_and_bias()
    const("y_std", np.full(OUTPUT.size, noise, np.float32))
    const("y_mean", bias)
    const("skip", P)
    y = node("Add", [node("Mul", [z, "y_std"], ["y_scaled"]), "y_mean"], ["y_denorm"])
    node("Add", [y, node("MatMul", ["X", "skip"], ["y_skip"])], ["Y"])

    graph = helper.make_graph(
        nodes, "phasebetween_tiny",
        [helper.make_tensor_value_info("X", TensorProto.FLOAT, ["batch", INPUT.size])],
        [helper.make_tensor_value_info("Y", TensorProto.FLOAT, ["batch", OUTPUT.size]),
         helper.make_tensor_value_info("G", TensorProto.FLOAT, ["batch", experts])],
        inits)
    model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", OPSET)],
                              producer_name="phasebetween-tools-make_tiny_model")
    model.ir_version = 8
    info = {
        "name": "PhaseBetween tiny random model (tests only)",
        "licence": "Test model with random weights; no training data.",
        "fps": features.FPS,
        "max_gap_s": 10.0,
        "training_data": "none (random initialisation)",
        "training_config": {"hidden": hidden, "experts": experts, "gating_hidden": gh, "seed": seed,
                            "noise": noise},
        "validation_metrics": {},
    }
    for k, v in contract.metadata_for_export(info).items():
        entry = model.metadata_props.add()
        entry.key, entry.value = k, v
    onnx.checker.check_model(model)
    return model


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", type=pathlib.Path, required=True)
    ap.add_argument("--hidden", type=int, default=32)
    ap.add_argument("--experts", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--gating-hidden", type=int, default=None)
    ap.add_argument("--noise", type=float, default=0.01)
    a = ap.parse_args(argv)
    import onnx
    model = build(a.hidden, a.experts, gating_hidden=a.gating_hidden, seed=a.seed, noise=a.noise)
    a.out.parent.mkdir(parents=True, exist_ok=True)
    onnx.save(model, str(a.out))
    print(f"wrote {a.out} ({a.out.stat().st_size} bytes, hidden {a.hidden}, experts {a.experts})")


if __name__ == "__main__":
    main()
