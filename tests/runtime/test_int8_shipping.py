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
