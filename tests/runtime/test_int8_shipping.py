"""The int8 model ships only when its quality gate passed: the committed gate result (docs/int8_gate.json,
tools/int8_gate.py) decides the shipped model's precision, and the report shows that result."""
from __future__ import annotations

import json
from pathlib import Path

import onnx

from evaluation import int8_report

REPO = Path(__file__).resolve().parents[2]
GATE = REPO / "docs" / "int8_gate.json"
SHIPPED = REPO / "phasebetween_addon" / "models" / "phasebetween.onnx"
FLOAT32 = SHIPPED.parent / "float32" / SHIPPED.name


def test_the_shipped_precision_follows_the_gate():
    gate = json.loads(GATE.read_text())
    ops = {n.op_type for n in onnx.load(str(SHIPPED), load_external_data=False).graph.node}
    assert ("MatMulInteger" in ops) == gate["passes"]
    every = [b / a - 1 for by_len in gate["metrics"].values() for ms in by_len.values() for a, b in ms.values()]
    assert gate["passes"] == all(r <= gate["tolerance"] for r in every)   # the verdict is the numbers'


def test_the_report_shows_the_committed_gate():
    page = (REPO / "docs" / "evaluation.md").read_text(encoding="utf-8")
    assert int8_report.section(GATE).strip() in page


def test_the_gate_compares_models_that_start_from_the_same_phases(tmp_path):
    """The gate's int8 model gets the float32 model's phase initializer beside it (without one its gaps would
    start from zero phases, and the gate would measure that instead of the quantization), and a pair whose
    initializers differ is refused."""
    import pytest

    from tools import int8_gate

    fp32_dir, int8_dir = tmp_path / "fp32", tmp_path / "int8"
    fp32_dir.mkdir()
    int8_dir.mkdir()
    fp32, int8 = fp32_dir / "phasebetween.onnx", int8_dir / "phasebetween.onnx"
    fp32.write_bytes(b"fp32")
    int8.write_bytes(b"int8")
    (fp32_dir / "phase_init.onnx").write_bytes(b"initializer")
    with pytest.raises(SystemExit, match="same phase initializer"):
        int8_gate.same_initializer(fp32, int8)
    int8_gate.with_initializer(fp32, int8)
    assert (int8_dir / "phase_init.onnx").read_bytes() == b"initializer"
    int8_gate.same_initializer(fp32, int8)
    (int8_dir / "phase_init.onnx").write_bytes(b"another")
    with pytest.raises(SystemExit, match="same phase initializer"):
        int8_gate.same_initializer(fp32, int8)


def test_the_shipped_model_is_the_float32_export_or_its_int8_version():
    """The float32 training export beside it is the gate's reference: the shipped model is that export or its
    quantization (same training metadata, same contract), and an int8 one names how it was quantized."""
    import json as _json

    from model_runtime import contract

    def meta(path):
        return {p.key: p.value for p in onnx.load(str(path), load_external_data=False).metadata_props}

    shipped, fp32 = meta(SHIPPED), meta(FLOAT32)
    info, ref = _json.loads(shipped[contract.KEY_INFO]), _json.loads(fp32[contract.KEY_INFO])
    assert "precision" not in ref
    assert {k: v for k, v in info.items() if k not in ("precision", "quantized_from")} == ref
    assert shipped[contract.KEY_FINGERPRINT] == fp32[contract.KEY_FINGERPRINT]
    gate = json.loads(GATE.read_text())
    if gate["passes"]:
        assert info["precision"] == gate["int8_precision"] and info["quantized_from"] == FLOAT32.name
    assert (SHIPPED.parent / "phase_init.onnx").read_bytes() == (FLOAT32.parent / "phase_init.onnx").read_bytes()
