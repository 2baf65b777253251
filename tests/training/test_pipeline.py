"""The training pipeline end to end at toy size on the fixture takes laid out like the dataset:
prepare -> PAE (train, resume, extract) -> MoE (train, resume) -> ONNX export with parity.

Each training step is deterministic for a seed, and a run interrupted after an epoch and resumed
gives exactly the same losses and weights as an uninterrupted one.
"""
from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import numpy as np
import onnx
import onnxruntime as ort
import pytest
import torch

from model_runtime import contract, features as FT, motion
from model_runtime.session import ModelSession
from model_runtime.styles import STYLES
from training import bvh, export_onnx, phase_init, recipe, train_moe, train_pae
from training.common import validation_names
from training.prepare import code_fingerprint, find_takes, load_prepared, prepare, prepare_take
from tests.model_outputs import run_with_gating

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"

# (part, take name, fixture, content, style): the walk keeps its source take's name, which is in the
# committed validation split; the other names are not, so they form the training split.
LAYOUT = (
    ("dataset-2", "dataset-2_walk_normal_008", "walk", "walk", "normal"),
    ("dataset-2", "dataset-2_walk_normal_900", "walk", "walk", "normal"),
    ("dataset-2", "dataset-2_wave-right-hand_exhausted_900", "wave", "wave-right-hand", "exhausted"),
    ("dataset-1", "dataset-1_run_tired_900", "run", "run", "tired"),
)


def make_dataset(root: Path) -> Path:
    """Fixture BVHs in the dataset's layout: <part>/<take>.bvh + <take>.json labels indexing <part>/cfg/*.txt."""
    for part in {p for p, *_ in LAYOUT}:
        rows = [r for r in LAYOUT if r[0] == part]
        contents = sorted({r[3] for r in rows}) + ["unused"]
        styles = ["unused"] + sorted({r[4] for r in rows})
        cfg = root / part / "cfg"
        cfg.mkdir(parents=True)
        (cfg / "content_label.txt").write_text("".join(f"{part}_{c}\n" for c in contents))
        (cfg / "style_label.txt").write_text("".join(f"{part}_{s}\n" for s in styles))
        for _, name, fixture, content, style in rows:
            shutil.copy(FIXTURES / f"{fixture}.bvh", root / part / f"{name}.bvh")
            (root / part / f"{name}.json").write_text(
                json.dumps({"content": contents.index(content), "style": styles.index(style)}))
    return root


@pytest.fixture(scope="module")
def work(tmp_path_factory):
    return tmp_path_factory.mktemp("pipeline")


@pytest.fixture(scope="module")
def prepared(work):
    return prepare(make_dataset(work / "data"), work / "prepared", workers=1)


# ---------------------------------------------------------------- prepare
def test_prepare_reads_the_labels_and_the_split(prepared):
    assert {n for _, n, *_ in LAYOUT} & validation_names() == {"dataset-2_walk_normal_008"}
    takes = {t["name"]: t for t in json.loads((prepared / "takes.json").read_text())}
    assert set(takes) == {n for _, n, *_ in LAYOUT}
    for part, name, _, content, style in LAYOUT:
        assert (takes[name]["part"], takes[name]["content"], takes[name]["style"]) == (part, content, style)
    assert (prepared / "DONE").read_text() == code_fingerprint()


def test_prepared_arrays_are_the_motion_and_its_mirror(prepared):
    by_name = {str(t["name"]): t for t in load_prepared(prepared)}
    for _, name, fixture, *_ in LAYOUT:
        t = by_name[name]
        m = motion.from_bvh(bvh.read_bvh(FIXTURES / f"{fixture}.bvh"))
        mm = motion.mirror(m)
        for key, v in m.arrays().items():
            np.testing.assert_array_equal(t["std_" + key], v.astype(np.float32))
            np.testing.assert_array_equal(t["mir_" + key], getattr(mm, key).astype(np.float32))
        assert abs(float(t["fps"]) - 30.0) < 1e-3      # the files say Frame Time 0.0333333
    assert str(by_name["dataset-1_run_tired_900"]["style"]) == "exhausted"   # dataset-1 alias -> model style
    assert str(by_name["dataset-2_walk_normal_008"]["style"]) == "normal"


def test_prepare_resumes_and_skips_done_takes(prepared, work):
    data = work / "data"
    takes = find_takes(data)
    assert [prepare_take(t, prepared) for t in takes] == ["skip"] * len(takes)
    victim = prepared / "dataset-1_run_tired_900.npz"
    before = {p.name: p.stat().st_mtime_ns for p in prepared.glob("*.npz") if p != victim}
    victim.unlink()
    prepare(data, prepared, workers=1)
    assert victim.exists()
    assert {p.name: p.stat().st_mtime_ns for p in prepared.glob("*.npz") if p != victim} == before


# ---------------------------------------------------------------- PAE
def pae_args(**kw):
    a = dict(epochs=2, samples=64, batch=16, lr=1e-3, seed=5, threads=1, stop_after=None, extract_only=False)
    return argparse.Namespace(**{**a, **kw})


def pae_state(run_dir: Path):
    st = torch.load(run_dir / "checkpoint.pt", weights_only=True)
    return st["history"], st["model"]


def assert_same_state(a: dict, b: dict):
    assert list(a) == list(b)
    for k in a:
        assert torch.equal(a[k], b[k]), k


@pytest.fixture(scope="module")
def pae_run(prepared, work):
    run = work / "pae"
    assert train_pae.train(pae_args(), run, prepared)
    return run


def test_pae_resumed_run_equals_uninterrupted_run(prepared, work, pae_run):
    run = work / "pae_resumed"
    assert not train_pae.train(pae_args(stop_after=1), run, prepared)     # interrupted after epoch 1
    assert not (run / "final.json").exists()
    hist1, _ = pae_state(run)
    assert len(hist1) == 1
    assert train_pae.train(pae_args(), run, prepared)                    # the same command resumes
    hist, state = pae_state(run)
    ref_hist, ref_state = pae_state(pae_run)
    assert hist == ref_hist and len(hist) == 2
    assert_same_state(state, ref_state)
    assert json.loads((run / "final.json").read_text())["history"] == ref_hist


def test_pae_depends_on_the_seed(prepared, work, pae_run):
    run = work / "pae_seed"
    train_pae.train(pae_args(seed=6), run, prepared)
    assert pae_state(run)[0] != pae_state(pae_run)[0]


def test_pae_resume_refuses_other_settings(prepared, work, pae_run):
    st = torch.load(pae_run / "checkpoint.pt", weights_only=True)
    assert st["recipe"] == {"stage": None, "config": {"epochs": 2, "samples": 64, "batch": 16, "lr": 1e-3, "seed": 5}}
    run = work / "pae_refused"
    shutil.copytree(pae_run, run)
    with pytest.raises(SystemExit, match=r"checkpoint\.pt was trained with other settings than these.*"
                                         r"epochs: checkpoint 2, now 3; lr: checkpoint 0\.001, now 0\.002\."):
        train_pae.train(pae_args(epochs=3, lr=2e-3), run, prepared)
    assert train_pae.train(pae_args(threads=2), run, prepared)     # the thread count is no part of the recipe


@pytest.fixture(scope="module")
def phases(prepared, work, pae_run):
    return train_pae.extract(pae_args(), pae_run, prepared, work / "phases")


def test_pae_extracts_phases_of_every_take_and_mirror(phases, prepared):
    takes = {str(t["name"]): t for t in load_prepared(prepared)}
    assert (phases / "DONE").exists()
    for name, t in takes.items():
        with np.load(phases / f"{name}.npz") as z:
            for p in ("std_", "mir_"):
                ph = z[p + "phase"]
                assert ph.shape == (len(t[p + "world_pos"]), 5, 3) and ph.dtype == np.float32
                assert np.isfinite(ph).all()
                assert np.abs(ph[..., 0]).max() <= 0.5 + 1e-6          # phi in cycles, atan2 range
                assert (ph[..., 1] > 0).all() and (ph[..., 2] >= 0).all()   # f (Hz), A
    mtime = (phases / "dataset-2_walk_normal_008.npz").stat().st_mtime_ns
    train_pae.extract(pae_args(), phases.parent / "pae", prepared, phases)   # resumes: nothing to redo
    assert (phases / "dataset-2_walk_normal_008.npz").stat().st_mtime_ns == mtime


# ---------------------------------------------------------------- MoE
MOE_ARGS = ["--epochs", "2", "--samples", "1536", "--batch", "64", "--lr", "3e-3", "--experts", "2",
            "--hidden", "32", "--threads", "1", "--norm-samples", "4096", "--val-samples", "1024"]


@pytest.fixture(scope="module")
def banks(prepared, phases):
    return train_moe.load_banks(prepared, phases)


def moe_train(banks, run: Path, *extra: str) -> dict:
    a = train_moe.parser().parse_args(MOE_ARGS + list(extra))
    return train_moe.train(a, *banks, run)


def losses(history: dict) -> dict:
    return {k: v for k, v in history.items() if k != "epoch_s"}


@pytest.fixture(scope="module")
def moe_run(banks, work):
    run = work / "moe"
    moe_train(banks, run)
    return run


def test_banks_follow_the_split(banks):
    bank, vbank = banks
    assert len(bank.lens) == 2 * 3 and len(vbank.lens) == 2     # (standard, mirrored) per take
    assert vbank.n_frames == 2 * 120


def test_tiny_moe_learns(moe_run):
    hist = json.loads((moe_run / "history.json").read_text())
    assert len(hist["train"]) == 2 and len(hist["val"]) == 2 and len(hist["val_cold"]) == 2
    assert hist["train"][1] < hist["train"][0] < 1.5            # normalised MSE: 1 = predicting the mean
    assert hist["val"][1] < hist["val"][0]
    assert (moe_run / "epoch001.pt").exists() and (moe_run / "epoch002.pt").exists()
    st = torch.load(moe_run / "checkpoint.pt", weights_only=True)
    assert st["moe_config"]["experts"] == 2 and st["moe_config"]["hidden"] == 32 and st["epoch"] == 2


def test_moe_resumed_run_equals_uninterrupted_run(banks, work, moe_run):
    run = work / "moe_resumed"
    h1 = moe_train(banks, run, "--stop-after", "1")
    assert len(h1["train"]) == 1
    h = moe_train(banks, run)
    ref = torch.load(moe_run / "checkpoint.pt", weights_only=True)
    st = torch.load(run / "checkpoint.pt", weights_only=True)
    assert losses(h) == losses(ref["history"])
    assert_same_state(st["model"], ref["model"])


def test_moe_resume_refuses_other_settings(banks, work, moe_run):
    run = work / "moe_refused"
    moe_train(banks, run, "--stop-after", "1")
    st = torch.load(run / "checkpoint.pt", weights_only=True)
    assert st["recipe"]["config"] == recipe.config("train_moe", train_moe.parser().parse_args(MOE_ARGS))
    with pytest.raises(SystemExit, match=r"moe_refused/checkpoint\.pt was trained with other settings than these, "
                                         r"so it cannot resume: lr: checkpoint 0\.003, now 0\.001; fresh_share: "
                                         r"checkpoint 0\.0, now 0\.5\. Rerun with the checkpoint's settings"):
        moe_train(banks, run, "--lr", "1e-3", "--fresh-share", "0.5")
    with pytest.raises(SystemExit, match=r"init_from: checkpoint None, now 'x\.onnx'"):
        moe_train(banks, run, "--init-from", "x.onnx")
    assert torch.load(run / "checkpoint.pt", weights_only=True)["epoch"] == 1   # nothing was trained


def test_a_checkpoint_without_a_recorded_recipe_still_resumes(banks, work, moe_run, capsys):
    """Checkpoints written before recipes were recorded resume unchecked, as before, and then record it."""
    run = work / "moe_old_checkpoint"
    moe_train(banks, run, "--stop-after", "1")
    st = torch.load(run / "checkpoint.pt", weights_only=True)
    del st["recipe"]
    torch.save(st, run / "checkpoint.pt")
    h = moe_train(banks, run)
    assert "resumed at epoch 1 (its checkpoint records no recipe)" in capsys.readouterr().out
    ref = torch.load(moe_run / "checkpoint.pt", weights_only=True)
    assert losses(h) == losses(ref["history"])
    st = torch.load(run / "checkpoint.pt", weights_only=True)
    assert_same_state(st["model"], ref["model"])
    assert st["recipe"] == ref["recipe"]


def test_moe_depends_on_the_seed(banks, work, moe_run):
    h = moe_train(banks, work / "moe_seed", "--seed", "7")
    ref = torch.load(moe_run / "checkpoint.pt", weights_only=True)["history"]
    assert losses(h) != losses(ref)


# ---------------------------------------------------------------- export
@pytest.fixture(scope="module")
def exported(banks, work, moe_run):
    batch = banks[1].sample(np.random.default_rng(3), 128)[0]
    return export_onnx.export("tiny", work / "model.onnx", {"l2p": 1.0}, batch, moe_run / "checkpoint.pt")


def test_onnxruntime_matches_torch(exported, moe_run):
    model, _ = export_onnx.load_model("tiny", moe_run / "checkpoint.pt")
    rng = np.random.default_rng(11)
    X = (model.x_mean.numpy() + model.x_std.numpy() * rng.standard_normal((64, FT.INPUT.size))).astype(np.float32)
    sess = ort.InferenceSession(str(exported), providers=["CPUExecutionProvider"])
    y, g = sess.run(["Y", "G"], {"X": X})
    with torch.no_grad():
        yt, gt = model(torch.from_numpy(X))
    assert y.shape == (64, FT.OUTPUT.size) and g.shape == (64, 2)
    err = np.abs((y - yt.numpy()) / model.y_std.numpy()).max()
    assert err < 1e-4
    assert np.abs(g - gt.numpy()).max() < 1e-5
    assert np.abs(yt.numpy() - model.y_mean.numpy()).max() > 1e-3   # a real output, not the mean
    np.testing.assert_allclose(g.sum(-1), 1.0, atol=1e-5)


def test_export_metadata_is_the_contract(exported):
    meta = {p.key: p.value for p in onnx.load(str(exported)).metadata_props}
    assert meta["phasebetween.fingerprint"] == FT.fingerprint()
    assert json.loads(meta["phasebetween.contract"]) == json.loads(json.dumps(FT.contract()))
    assert json.loads(meta["phasebetween.styles"]) == list(STYLES)
    info = json.loads(meta["phasebetween.info"])
    assert "Non-commercial" in info["licence"] and "CC BY-NC 4.0" in info["licence"]
    assert "Bandai Namco Research Inc." in info["licence"] and info["licence_spdx"] == "CC-BY-NC-4.0"
    assert info["epochs"] == 2 and info["fps"] == FT.FPS and info["validation_metrics"] == {"l2p": 1.0}
    assert info["training_config"]["moe"]["experts"] == 2 and info["training_config"]["moe"]["hidden"] == 32
    assert len(info["history"]["train"]) == 2
    (stage,) = json.loads(meta[contract.KEY_RECIPE])      # a run of its own settings, from random weights
    assert stage == {"stage": None, "config": recipe.config("train_moe", train_moe.parser().parse_args(MOE_ARGS))}


def test_runtime_session_accepts_the_export(exported, banks):
    s = ModelSession(exported, threads=1)
    assert s.n_experts == 2 and s.styles == STYLES
    assert s.weights_verified  # the export carries the hash of its weights
    X = banks[1].sample(np.random.default_rng(4), 8)[0]
    y, g = run_with_gating(s, X)
    assert y.shape == (8, FT.OUTPUT.size) and np.isfinite(y).all()


def test_a_fine_tuning_run_starts_from_the_exported_weights(exported, banks, work, moe_run):
    """--init-from reads an exported model back exactly (weights and z-scores) and trains on from it, here with
    the runtime-like phase sampling."""
    ref_st = torch.load(moe_run / "checkpoint.pt", weights_only=True)
    ref, ref_hist = ref_st["model"], ref_st["history"]
    assert_same_state(train_moe.starting_point(exported)[0], ref)
    assert_same_state(train_moe.starting_point(moe_run / "checkpoint.pt")[0], ref)
    run = work / "moe_ft"
    h = moe_train(banks, run, "--init-from", str(exported), "--epochs", "1", "--lr", "1e-4",
                  "--fresh-share", "0.3", "--phaseless-history", "0.2")
    scratch = moe_train(banks, work / "moe_ft_scratch", "--epochs", "1", "--lr", "1e-4")
    assert h["val"][0] < scratch["val"][0]           # it did start from the trained weights
    st = torch.load(run / "checkpoint.pt", weights_only=True)
    assert st["sample_config"]["fresh_share"] == 0.3 and st["sample_config"]["phaseless_history"] == 0.2
    assert st["args"]["init_from"] == str(exported)
    assert st["base_info"]["epochs"] == 2 and st["base_info"]["history"]["train"] == ref_hist["train"]
    for k in ("x_mean", "x_std", "y_mean", "y_std"):
        assert torch.equal(st["model"][k], ref[k])


def test_the_fine_tuned_export_names_its_base_run_in_metadata_and_card(banks, work, exported):
    from training.model_card import write_card
    run = work / "moe_ft"                    # made by the fine-tuning test above
    if not (run / "checkpoint.pt").exists():
        moe_train(banks, run, "--init-from", str(exported), "--epochs", "1", "--lr", "1e-4",
                  "--fresh-share", "0.3", "--phaseless-history", "0.2")
    batch = banks[1].sample(np.random.default_rng(3), 64)[0]
    out = export_onnx.export("tiny_ft", work / "ft" / "model.onnx", None, batch, run / "checkpoint.pt")
    info = json.loads({p.key: p.value for p in onnx.load(str(out)).metadata_props}["phasebetween.info"])
    assert info["base_model"]["epochs"] == 2 and info["epochs"] == 1
    assert info["training_config"]["samples"]["fresh_share"] == 0.3
    base, ft = json.loads({p.key: p.value for p in onnx.load(str(out)).metadata_props}[contract.KEY_RECIPE])
    assert base["config"]["epochs"] == 2 and base["config"]["lr"] == 3e-3 and base["config"]["init_from"] is None
    assert ft["config"]["epochs"] == 1 and ft["config"]["fresh_share"] == 0.3
    assert ft["config"]["init_from"] == str(exported)
    card = write_card(out).read_text()
    assert "Fine-tuned from a base run of 2 epochs" in card and "3 epochs in all" in card
    assert "Non-commercial" in card and "Bandai Namco Research Inc." in card
    assert "- Recipe: settings of its own, then settings of its own (the settings are in its " \
           "`phasebetween.recipe`" in card


def test_a_fine_tuning_of_a_fine_tuned_export_keeps_every_run(banks, work, exported):
    """The shipped model's chain: base run -> fine-tuning -> longer gaps, each started from the previous export.
    The metadata nests every run under base_model, and the card counts every epoch."""
    from training.model_card import write_card
    batch = banks[1].sample(np.random.default_rng(3), 64)[0]
    ft = work / "chain_ft"
    moe_train(banks, ft, "--init-from", str(exported), "--epochs", "1", "--lr", "1e-4", "--fresh-share", "0.3")
    ft_model = export_onnx.export("chain_ft", work / "chain" / "ft.onnx", None, batch, ft / "checkpoint.pt")
    long = work / "chain_long"
    moe_train(banks, long, "--init-from", str(ft_model), "--epochs", "1", "--lr", "1e-4", "--fresh-share", "0.3",
              "--long-share", "0.3", "--long-target", "90")
    out = export_onnx.export("chain_long", work / "chain" / "long.onnx", None, batch, long / "checkpoint.pt")
    info = json.loads({p.key: p.value for p in onnx.load(str(out)).metadata_props}["phasebetween.info"])
    assert info["run"] == "chain_long" and info["trained_max_gap_frames"] == 90
    assert info["base_model"]["training_config"]["samples"]["fresh_share"] == 0.3
    assert info["base_model"]["training_config"]["samples"]["long_share"] == 0.0
    assert info["base_model"]["base_model"]["epochs"] == 2
    assert info["base_model"]["base_model"]["training_config"]["args"]["lr"] == 3e-3
    card = write_card(out).read_text()
    assert "Fine-tuned from a base run of 2 epochs" in card and "4 epochs in all, in 2 stages" in card
    assert "30 % of the samples with target offsets up to 90 frames" in card


# ---------------------------------------------------------------- phase initializer
PHASE_INIT_ARGS = ["--epochs", "2", "--samples", "4096", "--batch", "256", "--hidden", "32", "--threads", "1"]


@pytest.fixture(scope="module")
def phase_init_run(banks, work):
    from training import phase_init
    a = phase_init.parser().parse_args(PHASE_INIT_ARGS)
    phase_init.train(a, *banks, work / "phase_init")
    return work / "phase_init"


def test_phase_initializer_learns_and_resumes(banks, work, phase_init_run):
    from training import phase_init
    hist = json.loads((phase_init_run / "history.json").read_text())
    assert len(hist["train"]) == 2 and hist["train"][1] < hist["train"][0]
    assert hist["val"][-1] < hist["val_zero"]          # better than the zero phases the runtime fed before
    a = phase_init.parser().parse_args(PHASE_INIT_ARGS)
    resumed = work / "phase_init_resumed"
    phase_init.train(phase_init.parser().parse_args(PHASE_INIT_ARGS + ["--stop-after", "1"]), *banks, resumed)
    assert len(json.loads((resumed / "history.json").read_text())["train"]) == 1
    phase_init.train(a, *banks, resumed)
    assert_same_state(torch.load(resumed / "checkpoint.pt", weights_only=True)["model"],
                      torch.load(phase_init_run / "checkpoint.pt", weights_only=True)["model"])


def test_phase_initializer_resume_refuses_other_settings_and_export_records_them(banks, work, phase_init_run):
    with pytest.raises(SystemExit, match=r"hidden: checkpoint 32, now 64; seed: checkpoint 4711, now 1\."):
        phase_init.train(phase_init.parser().parse_args(PHASE_INIT_ARGS + ["--hidden", "64", "--seed", "1"]),
                         *banks, phase_init_run)
    out = phase_init.export(phase_init_run, work / "init_only" / "phase_init.onnx")
    (stage,) = json.loads({p.key: p.value for p in onnx.load(str(out)).metadata_props}[contract.KEY_RECIPE])
    assert stage["config"] == recipe.config("phase_init", phase_init.parser().parse_args(PHASE_INIT_ARGS))


def test_phase_initializer_export_runs_in_the_runtime(banks, work, phase_init_run, exported):
    """The exported initializer beside a model is loaded by Inbetweener.load and changes the first step's phases."""
    from model_runtime import Inbetweener, phase_init as rt_phase_init
    from model_runtime.types import FillOptions, GapRequest
    from training import phase_init
    folder = work / "with_init"
    folder.mkdir()
    shutil.copy(exported, folder / "model.onnx")
    phase_init.export(phase_init_run, folder / rt_phase_init.FILE)
    ib = Inbetweener.load(folder / "model.onnx", threads=1)
    assert ib.phase_init is not None
    X = banks[1].sample(np.random.default_rng(5), 4)[0]
    P = ib.phase_init.predict(X)
    assert P.shape == (4, FT.TRAJ_KEYS, FT.PHASE_CHANNELS, 3) and np.isfinite(P).all()
    buf = rt_phase_init.buffer_from_keys(P)
    np.testing.assert_allclose(buf[:, ::FT.KEY_STEP, :, 2], np.linalg.norm(P[..., :2], axis=-1), atol=1e-9)
    q = np.zeros((FT.J, 4))
    q[:, 0] = 1.0
    req = GapRequest(q, np.array([0.0, 0.9, 0.0]), q, np.array([0.0, 0.9, 1.0]), 1.0)
    with_init = ib.fill([req], 30.0, options=FillOptions(phase_init=True))[0]
    without = ib.fill([req], 30.0, options=FillOptions(phase_init=False))[0]
    assert np.abs(with_init.local_rot - without.local_rot).max() > 1e-6
