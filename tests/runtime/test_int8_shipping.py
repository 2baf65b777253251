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
