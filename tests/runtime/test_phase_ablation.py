"""The starting-phase ablation (tools/phase_ablation.py): the committed measurement is what the page shows."""
from __future__ import annotations

import json
import pathlib

import pytest

from model_runtime.types import FillOptions
from tools import phase_ablation

REPO = pathlib.Path(__file__).resolve().parents[2]
RESULT = REPO / "docs" / "phase_ablation.json"


@pytest.fixture(scope="module")
def result() -> dict:
    assert RESULT.is_file(), "run python tools/phase_ablation.py to measure the starting phases"
    return json.loads(RESULT.read_text(encoding="utf-8"))


def test_the_measurement_covers_both_modes_and_three_sources(result):
    assert set(result["modes"]) == {"history", "cold_start"}
    for by_len in result["modes"].values():
        for ms in by_len.values():
            assert {"model_phase_init", "model_zero_phase", "oracle_phase"} <= set(ms)
    assert FillOptions().phase_init is True, "docs/features.md §Starting phases says it is on; update both"


def test_the_page_shows_the_measured_numbers(result):
    page = (REPO / "docs" / "evaluation.md").read_text(encoding="utf-8")
    section = phase_ablation.section(RESULT)
    assert section.startswith("## Starting phases") and section in page
    l2q = result["modes"]["cold_start"]["60"]["model_phase_init"]["L2Q"]
    assert f"{l2q:.3f}" in section


def test_the_section_marks_the_best_source_and_the_change():
    res = {"takes": 2, "limit": None, "seconds": 1, "machine": "m", "modes": {"history": {"30": {
        "model_zero_phase": {"L2P": 2.0, "L2Q": 0.5, "foot_skate": 0.4},
        "model_phase_init": {"L2P": 1.5, "L2Q": 0.4, "foot_skate": 0.5},
        "oracle_phase": {"L2P": 1.0, "L2Q": 0.45, "foot_skate": 0.3},
        "interp": {"L2P": 3.0, "L2Q": 0.6, "foot_skate": 0.9}}}}}
    row = [line for line in phase_ablation.markdown(res).splitlines() if line.startswith("| history | 30 |")][0]
    l2p, l2q, skate = row.split(" | ")[2:5]
    assert l2p == "2.000 / 1.500 / **1.000** / 3.000 (-25 %)"
    assert l2q == "0.500 / **0.400** / 0.450 / 0.600 (-20 %)"
    assert skate.startswith("0.400 / 0.500 / **0.300** / 0.900 (+25 %)")
