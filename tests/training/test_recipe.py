"""The training recipe (training/recipes/*.toml): it is what the shipped model was trained with, the scripts'
defaults are it, and the pipeline passes exactly it."""
from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import numpy as np
import onnx
import pytest

from model_runtime import contract
from training import phase_init, pipeline, recipe, train_moe, train_pae

REPO = Path(__file__).resolve().parents[2]
MODELS = REPO / "phasebetween_addon" / "models"
PARSERS = {"train_pae": train_pae.parser, "train_moe": train_moe.parser, "phase_init": phase_init.parser}
# train_moe options added after the shipped base run was trained: its metadata does not record them
NEWER_THAN_THE_BASE_RUN = {"fresh_share", "phaseless_history", "init_from", "norm_samples", "val_samples",
                           "long_share", "long_target"}
# ... and after the shipped fine-tuning: off in its recipe (long_share 0), as it was trained
NEWER_THAN_THE_FINE_TUNE = {"long_share", "long_target"}


def shipped_info(name: str) -> dict:
    meta = {p.key: p.value for p in onnx.load(str(MODELS / name), load_external_data=False).metadata_props}
    return json.loads(meta[contract.KEY_INFO])


def test_every_stage_has_a_file_of_its_scripts_settings():
    assert list(recipe.STAGES) == ["pae", "moe", "moe_ft", "phase_init"]
    for stage, script in recipe.STAGES.items():
        values = recipe.load(stage)
        assert set(values) == set(recipe.SCRIPTS[script])
        assert all(v is not None for k, v in values.items() if k != "init_from"), stage


@pytest.mark.parametrize("script", sorted(PARSERS))
def test_the_scripts_defaults_are_the_recipe(script):
    defaults = vars(PARSERS[script]().parse_args([]))
    assert recipe.config(script, argparse.Namespace(**defaults)) == recipe.defaults(script)
    assert recipe.stage_of(script, recipe.config(script, argparse.Namespace(**defaults))) in recipe.STAGES


def test_the_moe_recipes_are_what_the_shipped_model_was_trained_with():
    info = shipped_info("phasebetween.onnx")
    ft_args, base = info["training_config"]["args"], info["base_model"]
    ft = recipe.load("moe_ft")
    assert info["epochs"] == ft["epochs"] and info["run"] == pipeline.FINE_TUNE_RUN
    for key, value in ft.items():
        if key == "init_from":     # the shipped run started from the previous release's export of the base run
            assert ft_args[key] == "phasebetween_addon/models/phasebetween.onnx"
            assert value == "runs/moe/checkpoint.pt"
            continue
        if key in NEWER_THAN_THE_FINE_TUNE and key not in ft_args:
            assert ft["long_share"] == 0.0, key
            continue
        assert ft_args[key] == value, key
    base_args, moe = base["training_config"]["args"], recipe.load("moe")
    assert base["epochs"] == moe["epochs"]
    assert set(moe) - set(base_args) == NEWER_THAN_THE_BASE_RUN
    for key in set(moe) & set(base_args):
        assert base_args[key] == moe[key], key
    assert ft["fresh_share"] > 0 and ft["phaseless_history"] > 0 and moe["fresh_share"] == 0


def test_the_pae_recipe_is_the_committed_pae():
    with np.load(REPO / "training" / "assets" / "pae.npz") as z:
        args = json.loads(str(z["__meta__"]))["args"]
    assert {k: args[k] for k in recipe.SCRIPTS["train_pae"]} == recipe.load("pae")


def test_the_phase_init_recipe_is_the_shipped_initializer():
    info = shipped_info("phase_init.onnx")
    values = recipe.load("phase_init")
    assert (info["epochs"], info["hidden"]) == (values["epochs"], values["hidden"])
    assert len(info["history"]["train"]) == values["epochs"]


def test_the_pipeline_passes_each_stage_its_recipe(tmp_path, monkeypatch):
    """Each training command of the pipeline, parsed by its script, gives exactly its stage's file."""
    monkeypatch.setattr(pipeline, "RUNS", tmp_path)
    a = argparse.Namespace(
        data=None, pae_epochs=8, pae_samples=50_000, epochs=14, samples=None, ft_epochs=10, threads=2,
        ablation=False, skip_export=False, dry_run=True)
    seen = []
    for cmd in pipeline.commands(a):
        script = cmd[2].removeprefix("training.")
        if script in PARSERS:
            cfg = recipe.config(script, PARSERS[script]().parse_args(cmd[3:]))
            seen.append(recipe.stage_of(script, cfg))
    assert seen == list(recipe.STAGES)


def test_the_pipeline_reads_the_files(tmp_path, monkeypatch, capsys):
    recipes = tmp_path / "recipes"
    shutil.copytree(recipe.DIR, recipes)
    text = (recipes / "moe_ft.toml").read_text()
    (recipes / "moe_ft.toml").write_text(text.replace("lr = 2.5e-4", "lr = 1.25e-4").replace(
        "batch = 512", "batch = 256"))
    monkeypatch.setattr(recipe, "DIR", recipes)
    monkeypatch.setattr(pipeline, "RUNS", tmp_path)
    assert pipeline.main(["--dry-run"]) == 0
    (ft,) = [ln for ln in capsys.readouterr().out.splitlines() if "train_moe --run moe_ft" in ln]
    assert "--lr 1.25e-4" in ft and "--batch 256" in ft


def test_arguments_read_back_as_the_values():
    for v in (2.5e-4, 1e-7, 1.2345678e-4, 0.25, 0.0, 512, "runs/moe/checkpoint.pt"):
        text = recipe.arg_text(v)
        assert type(v)(text) == v, text
    assert recipe.arg_text(2.5e-4) == "2.5e-4" and recipe.arg_text(0.2) == "0.2"


def test_a_setting_the_script_does_not_have_is_refused(tmp_path, monkeypatch):
    shutil.copytree(recipe.DIR, tmp_path / "recipes")
    (tmp_path / "recipes" / "pae.toml").write_text("epochs = 8\nlearning_rate = 1e-3\n")
    monkeypatch.setattr(recipe, "DIR", tmp_path / "recipes")
    with pytest.raises(ValueError, match=r"pae\.toml: \['learning_rate'\] are not settings of train_pae"):
        recipe.load("pae")
