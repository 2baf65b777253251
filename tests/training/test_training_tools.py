"""tools/plot_training.py draws both figures; training.pipeline runs the steps in order and resumes."""
from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from training import pipeline

REPO = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("plot_training", REPO / "tools" / "plot_training.py")
plot_training = importlib.util.module_from_spec(spec)
spec.loader.exec_module(plot_training)


def is_png(path: Path) -> bool:
    return path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_phase_plot_from_the_committed_weights(tmp_path):
    path = plot_training.plot_phases(plot_training.WEIGHTS, tmp_path)
    assert path == tmp_path / "pae_phases.png" and is_png(path) and path.stat().st_size > 50_000


def test_loss_plot_reads_the_histories_of_finished_and_running_runs(tmp_path, monkeypatch):
    runs = tmp_path / "runs"
    (runs / "moe").mkdir(parents=True)
    (runs / "pae").mkdir()
    (runs / "moe" / "history.json").write_text(json.dumps(
        {"train": [0.3, 0.2], "val": [0.1, 0.08], "val_cold": [0.12, 0.09], "epoch_s": [1, 1]}))
    (runs / "moe.log").write_text("moe: 7531760 parameters, 14 epochs x 500000 samples\n")
    (runs / "pae" / "final.json").write_text(json.dumps({"history": [0.05, 0.03], "args": {"samples": 50000}}))
    monkeypatch.setattr(plot_training, "RUNS", runs)            # runs/moe_nophase is missing: not started yet
    assert plot_training.planned_epochs("moe") == 14 and plot_training.planned_epochs("moe_nophase") is None
    path = plot_training.plot_loss(tmp_path)
    assert is_png(path) and path.stat().st_size > 20_000


def test_pipeline_runs_the_steps_in_order(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(pipeline, "RUNS", tmp_path)
    assert pipeline.main(["--dry-run", "--ablation"]) == 0
    lines = [ln.removeprefix("pipeline: ") for ln in capsys.readouterr().out.splitlines()]
    assert lines == [
        "python -m training.prepare --workers 2",
        "python -m training.train_pae --epochs 8 --samples 50000 --threads 2",
        "python -m training.train_moe --epochs 14 --samples 500000 --threads 2",
        "python -m training.train_moe --run moe_ft --init-from runs/moe/checkpoint.pt --epochs 10 --samples 500000 "
        "--lr 2.5e-4 --seed 34567 --fresh-share 0.25 --phaseless-history 0.2 --threads 2",
        "python -m training.train_moe --zero-phase --epochs 14 --samples 500000 --threads 2",
        # the ablation gets the shipped model's whole budget: the same fine-tuning, from its own base run
        "python -m training.train_moe --zero-phase --run moe_nophase_ft --init-from runs/moe_nophase/checkpoint.pt "
        "--epochs 10 --samples 500000 --lr 2.5e-4 --seed 34567 --fresh-share 0.25 --phaseless-history 0.2 --threads 2",
        "python -m training.export_onnx --run moe_nophase_ft --out runs/moe_nophase/nophase.onnx",
        "python -m training.export_onnx --run moe_ft",
        "python -m training.phase_init --epochs 6 --samples 400000 --threads 2",
        "python tools/int8_gate.py --ship",
    ]


@pytest.mark.parametrize("epochs,extract_only", [(8, True), (12, False)])
def test_pipeline_skips_a_finished_pae(tmp_path, monkeypatch, capsys, epochs, extract_only):
    (tmp_path / "pae").mkdir()
    (tmp_path / "pae" / "final.json").write_text(json.dumps({"args": {"epochs": 8, "samples": 50000}}))
    monkeypatch.setattr(pipeline, "RUNS", tmp_path)
    pipeline.main(["--dry-run", "--skip-export", "--pae-epochs", str(epochs)])
    out = capsys.readouterr().out
    assert ("--extract-only" in out) == extract_only
    assert "export_onnx" not in out
    assert "training.phase_init --epochs 6 --samples 400000 --threads 2 --no-export" in out
