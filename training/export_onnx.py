"""Export a trained in-betweener checkpoint to ONNX with its contract, and check ORT-vs-torch parity.

    python -m training.export_onnx   # runs/moe/checkpoint.pt -> phasebetween_addon/models/float32/phasebetween.onnx
    python -m training.export_onnx [--run moe] [--out phasebetween_addon/models/float32/phasebetween.onnx]
                                   [--metrics runs/moe/validation.json] [--checkpoint PATH]

The graph takes raw features ``X`` (batch, INPUT.size) and returns raw outputs
``Y`` (batch, OUTPUT.size) and gate weights ``G`` (batch, experts).  Metadata:
fingerprint, contract (skeleton + layouts + fps + styles), styles, an info
JSON with the name, licence, training data, training config and validation
metrics, the training recipe of every stage the weights went through (from the
checkpoint), and the sha256 of the weights (model_runtime.integrity), all under
the names of model_runtime.contract.  Refuses to
write a model whose onnxruntime outputs differ from torch by 1e-4 or more on
normalised outputs of a batch of real samples.

The default output is the float32 model; ``python tools/int8_gate.py --ship`` makes it, or its int8 version
when that passes the quality gate, the shipped ``phasebetween_addon/models/phasebetween.onnx``.
"""
from __future__ import annotations

import argparse
import json
import pathlib

import numpy as np
import torch

from model_runtime import contract, integrity
from model_runtime import features as FT
from training import recipe
from training.common import REPO, RUNS
from training.moe import MoE, MoEConfig, n_parameters

SHIPPED = REPO / "phasebetween_addon" / "models" / "phasebetween.onnx"
DEFAULT_OUT = SHIPPED.parent / "float32" / SHIPPED.name
LICENCE = ("Non-commercial use only (CC BY-NC 4.0): trained on the Bandai Namco Research Motion Dataset "
           "by Bandai Namco Research Inc.")
MAX_GAP_S = 10.0


class _Export(torch.nn.Module):
    def __init__(self, model):
        super().__init__()
        self.model = model

    def forward(self, X):
        return self.model(X)


def load_model(run: str, checkpoint: pathlib.Path | None = None) -> tuple[MoE, dict]:
    """The run's checkpoint (``runs/<run>/checkpoint.pt``, or ``checkpoint``) -> (model in eval mode, state)."""
    st = torch.load(checkpoint or RUNS / run / "checkpoint.pt", weights_only=True)
    model = MoE(MoEConfig(**st["moe_config"]))
    model.load_state_dict(st["model"])
    model.eval()
    return model, st


def trained_max_gap(sample_config: dict) -> int:
    """The longest target offset (frames) the run's samples had."""
    long = sample_config.get("long_share", 0.0) > 0.0
    return max(FT.MAX_TARGET_FRAMES, int(sample_config.get("long_target", 0))) if long else FT.MAX_TARGET_FRAMES


def info_dict(st: dict, model: MoE, metrics: dict | None, run: str) -> dict:
    return {
        "name": "PhaseBetween MoE in-betweener" + (" (no-phase ablation)" if st["moe_config"]["zero_gating"] else ""),
        "run": run,
        "licence": LICENCE,
        "licence_spdx": "CC-BY-NC-4.0",
        "training_data": "Bandai Namco Research Motion Dataset (Bandai Namco Research Inc., 2022; "
                         "github.com/BandaiNamcoResearchInc/Bandai-Namco-Research-Motiondataset), "
                         "training part minus the validation split in training/validation_split.txt",
        "fps": FT.FPS,
        "max_gap_s": MAX_GAP_S,
        "trained_max_gap_frames": trained_max_gap(st["sample_config"]),
        "parameters": n_parameters(model),
        "epochs": st["epoch"],
        "training_config": {"moe": st["moe_config"], "samples": st["sample_config"], "args": st["args"]},
        "history": st["history"],
        # a fine-tuning run: the run it started from (else None); its recipe is in the recipe metadata
        "base_model": recipe.base_run(st),
        "validation_metrics": metrics or {},
    }


def save_with_metadata(m, meta: dict[str, str], path: pathlib.Path) -> None:
    """Replace the ONNX model's metadata_props by ``meta``, name the producer, save it to ``path``."""
    import onnx
    del m.metadata_props[:]
    for k, v in meta.items():
        p = m.metadata_props.add()
        p.key, p.value = k, v
    m.producer_name = "phasebetween-training"
    onnx.save(m, str(path))


def export(run: str, out: pathlib.Path, metrics: dict | None = None, check_batch: np.ndarray | None = None,
           checkpoint: pathlib.Path | None = None) -> pathlib.Path:
    import onnx
    import onnxruntime as ort

    model, st = load_model(run, checkpoint)
    out.parent.mkdir(parents=True, exist_ok=True)
    dummy = torch.zeros(2, FT.INPUT.size)
    tmp = out.with_suffix(".tmp.onnx")
    torch.onnx.export(_Export(model).eval(), (dummy,), str(tmp), input_names=["X"], output_names=["Y", "G"],
                      dynamic_axes={"X": {0: "batch"}, "Y": {0: "batch"}, "G": {0: "batch"}},
                      opset_version=17, dynamo=False)
    model.eval()  # the exporter restores the wrapper's mode recursively
    m = onnx.load(str(tmp))
    meta = contract.metadata_for_export(info_dict(st, model, metrics, run), recipe.stages(st))
    save_with_metadata(m, meta, tmp)
    tmp.write_bytes(integrity.stamped(tmp.read_bytes()))  # the weights hash, checked on every load
    # parity on a batch of real (or random) inputs
    X = check_batch if check_batch is not None else (
        model.x_mean.numpy() + model.x_std.numpy() * np.random.default_rng(0).standard_normal((64, FT.INPUT.size)))
    X = X.astype(np.float32)
    sess = ort.InferenceSession(str(tmp), providers=["CPUExecutionProvider"])
    y_ort, g_ort = sess.run(["Y", "G"], {"X": X})
    with torch.no_grad():
        y_t, g_t = model(torch.from_numpy(X))
    ys = model.y_std.numpy()
    err = float(np.abs((y_ort - y_t.numpy()) / ys).max())
    gerr = float(np.abs(g_ort - g_t.numpy()).max())
    print(f"export: ORT vs torch max abs error on normalised outputs {err:.2e}, gates {gerr:.2e}")
    if not err < 1e-4:
        tmp.unlink()
        raise SystemExit(f"parity check failed ({err:.2e} >= 1e-4); model not written")
    tmp.replace(out)
    print(f"export: wrote {out} ({out.stat().st_size / 1e6:.1f} MB)")
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--run", default="moe")
    ap.add_argument("--out", type=pathlib.Path, default=DEFAULT_OUT)
    ap.add_argument("--metrics", type=pathlib.Path, default=None)
    ap.add_argument("--checkpoint", type=pathlib.Path, default=None, help="default runs/<run>/checkpoint.pt")
    a = ap.parse_args(argv)
    metrics = json.loads(a.metrics.read_text()) if a.metrics and a.metrics.exists() else None
    batch = None
    try:
        from training.train_moe import load_banks
        _, vbank = load_banks()
        batch = vbank.sample(np.random.default_rng(3), 256)[0]
    except SystemExit:
        pass
    out = export(a.run, a.out, metrics, batch, a.checkpoint)
    if out.resolve() == SHIPPED.resolve():
        from training.model_card import write_card
        print(f"export: wrote {write_card(out)}")


if __name__ == "__main__":
    main()
