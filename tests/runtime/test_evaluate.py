"""tools/evaluate.py on the test fixtures and on synthetic takes with known answers (tiny real model)."""
from __future__ import annotations

import dataclasses

import json
import math
import re
import shutil
from pathlib import Path

import numpy as np
import pytest

from model_runtime import quat
from model_runtime.inbetween import Inbetweener
from training import bvh
from evaluation.metrics import NormStats
from model_runtime.skeleton import SKELETON
from tools import evaluate as ev
from evaluation import data, dump, methods, normalisation

REPO = Path(__file__).resolve().parents[2]
FIXTURES = REPO / "tests" / "fixtures"
METRIC_KEYS = {"L2P", "L2Q", "NPSS", "foot_skate", "aju", "end_pos_cm", "end_rot_deg"}
LENGTHS = (5, 15, 30)


@pytest.fixture(scope="module")
def fixture_folder(tmp_path_factory) -> Path:
    """The fixture takes, one of them two subfolders deep (the search must recurse)."""
    root = tmp_path_factory.mktemp("takes")
    shutil.copy(FIXTURES / "walk.bvh", root / "walk.bvh")
    shutil.copy(FIXTURES / "run.bvh", root / "run.bvh")
    (root / "a" / "b").mkdir(parents=True)
    shutil.copy(FIXTURES / "wave.bvh", root / "a" / "b" / "wave.bvh")
    return root


def frames_in_file(path: Path) -> int:
    return int(re.search(r"Frames:\s*(\d+)", path.read_text()).group(1))


def run_cli(tmp_path, *args) -> dict:
    out = tmp_path / "out.json"
    assert ev.main([*args, "--json", str(out), "--quiet"]) == 0
    return json.loads(out.read_text())


# ---------------------------------------------------------------- windows
@pytest.mark.parametrize("n", [1, 5, 30, 60, 120])
def test_window_count_closed_form(n):
    for f in range(0, 400, 7):
        starts = data.window_starts(f, n)
        assert len(starts) == data.count_windows(f, n) == max(0, math.ceil((f - n - 20) / 40))
        assert starts == list(range(0, len(starts) * 40, 40))
        assert all(s + n + 20 < f for s in starts)


def test_windows_hold_the_take_frames():
    take = data.take_from_bvh(FIXTURES / "walk.bvh")
    w = data.make_windows([take], 30)
    assert len(w) == data.count_windows(take.n_frames, 30) == 2      # 120 frames: starts 0 and 40
    assert w.local_rot.shape == (2, 50, SKELETON.n_joints, 4)
    np.testing.assert_array_equal(w.local_rot[1], take.local_rot[40:90])
    np.testing.assert_array_equal(w.hips_pos[1, w.target], take.hips_pos[80])
    assert w.transition == slice(10, 40) and w.labels[1] == "walk@40"


def test_requests_use_the_context_as_history():
    take = data.take_from_bvh(FIXTURES / "walk.bvh")
    w = data.make_windows([take], 15)
    r = methods.requests_for(w, history=True)[1]
    np.testing.assert_array_equal(r.history_local_rot, take.local_rot[40:49])
    np.testing.assert_array_equal(r.start_local_rot, take.local_rot[49])
    np.testing.assert_array_equal(r.target_hips_pos, take.hips_pos[65])
    assert r.duration_s == pytest.approx(16 / 30)
    assert methods.requests_for(w, history=False)[1].history_local_rot is None


def test_the_no_ik_method_is_the_runtime_without_foot_ik(tiny):
    """model_no_ik: the same rollout with GapRequest.foot_ik off (no foot IK, no floor pass)."""
    take = data.take_from_bvh(FIXTURES / "walk.bvh")
    w = data.make_windows([take], 30)
    no_ik = methods.ModelSetting("main", history=True, **methods.RUNTIME_VARIANTS["model_no_ik"])
    rot, hips = methods.run_model(tiny, w, no_ik)
    reqs = [dataclasses.replace(r, foot_ik=False) for r in methods.requests_for(w, history=True)]
    expected = tiny.fill(reqs, 30.0)
    np.testing.assert_allclose(rot, np.stack([r.local_rot for r in expected]), atol=1e-12)
    np.testing.assert_allclose(hips, np.stack([r.hips_pos for r in expected]), atol=1e-12)
    with_ik, _ = methods.run_model(tiny, w, methods.ModelSetting("main", history=True))
    assert np.abs(with_ik - rot).max() > 1e-3


# ---------------------------------------------------------------- the JSON
def test_json_schema_and_counts(tmp_path, fixture_folder, tiny_model):
    res = run_cli(tmp_path, "--data", str(fixture_folder), "--lengths", ",".join(map(str, LENGTHS)),
                  "--model", str(tiny_model), "--model-no-phase", str(tiny_model))
    frames = [frames_in_file(p) for p in sorted(fixture_folder.rglob("*.bvh"))]
    assert res["takes"] == 3 and res["mode"] == "history"
    assert set(res["ground_truth"]) == {"foot_skate", "aju"}
    assert set(res["lengths"]) == {str(n) for n in LENGTHS}
    for n in LENGTHS:
        entry = res["lengths"][str(n)]
        assert entry["windows"] == sum(max(0, math.ceil((f - n - 20) / 40)) for f in frames)
        assert set(entry) == {"windows", "ground_truth", "model", "interp", "bezier", "model_no_bidir",
                              "model_no_phase"}
        for name in ("model", "interp", "bezier", "model_no_bidir", "model_no_phase"):
            assert set(entry[name]) == METRIC_KEYS
            assert all(math.isfinite(v) and v >= 0 for v in entry[name].values())
        assert entry["model"]["L2P"] != entry["model_no_bidir"]["L2P"]   # the ablation changes the rollout
    assert res["windows"] == sum(res["lengths"][str(n)]["windows"] for n in LENGTHS)

    cold = run_cli(tmp_path, "--data", str(fixture_folder), "--lengths", "15", "--model", str(tiny_model),
                   "--cold-start", "--methods", "model,model_pure,interp")
    entry = cold["lengths"]["15"]
    assert cold["mode"] == "cold_start" and set(entry) == {"windows", "ground_truth", "model", "model_pure", "interp"}
    assert entry["interp"] == res["lengths"]["15"]["interp"]          # the baselines ignore the mode
    assert entry["model"] != res["lengths"]["15"]["model"]            # the model does not
    assert entry["model_pure"] != entry["model"]                       # landing and foot IK change the motion


def test_bad_takes_are_refused_clearly(tmp_path):
    with pytest.raises(SystemExit, match="no BVH takes found"):
        ev.main(["--data", str(tmp_path), "--methods", "interp", "--quiet"])
    text = (FIXTURES / "walk.bvh").read_text().replace("Toes_L", "Toe_Left")
    (tmp_path / "renamed.bvh").write_text(text)
    with pytest.raises(SystemExit, match=r"lacks joints \['Toes_L'\] of the training skeleton"):
        ev.main(["--data", str(tmp_path), "--methods", "interp", "--quiet"])


def test_stored_norm_stats_are_for_this_skeleton():
    stats = NormStats.load(normalisation.DEFAULT_PATH)
    assert stats.mean.shape == stats.std.shape == (3 * SKELETON.n_joints,)
    assert stats.n_windows > 1000 and np.all(stats.std > 0.005) and (stats.window, stats.stride) == (50, 20)


# ---------------------------------------------------------------- known answers
def upright_pose() -> np.ndarray:
    """(J, 4) local rotations: upright, legs straight down, both toes at the same height."""
    x, y, z = np.eye(3)

    def rot(axis, deg):
        return quat.from_axis_angle(axis, np.radians(deg))

    world = np.zeros((SKELETON.n_joints, 4))
    for j, name in enumerate(SKELETON.names):
        if name in ("Hips", "Spine"):
            world[j] = rot(z, 90)
        elif any(k in name for k in ("Leg", "Foot", "Toes")):
            world[j] = rot(z, -90 if name.endswith("_L") else 90)
        else:
            world[j] = quat.from_matrix(np.stack([y, z, x], axis=-1))
    return quat.ik_local(world, SKELETON.parents)


FROZEN = ("Hips", "Spine", "Chest", "Shoulder_L", "Shoulder_R", "UpperLeg_L", "LowerLeg_L", "Foot_L", "Toes_L",
          "UpperLeg_R", "LowerLeg_R", "Foot_R", "Toes_R")
STEP_DEG = 1.5
VELOCITY = np.array([1.2, 0.0, 0.5])   # m/s


def write_linear_take(path: Path, frames: int = 100) -> None:
    """A take that IS a slerp/lerp: joints outside FROZEN turn STEP_DEG per frame about fixed axes, the
    Hips move at VELOCITY; the legs and the joints that define the facing never move relative to the Hips."""
    rng = np.random.default_rng(7)
    base = upright_pose()
    axes = rng.normal(size=(SKELETON.n_joints, 3))
    axes /= np.linalg.norm(axes, axis=-1, keepdims=True)
    f = np.arange(frames, dtype=np.float64)[:, None]
    moving = np.array([n not in FROZEN for n in SKELETON.names], dtype=np.float64)
    local = quat.mul(base, quat.from_axis_angle(axes, np.radians(STEP_DEG) * f * moving))
    hips = np.array([0.3, 0.95, -0.2]) + VELOCITY / 30.0 * f
    dump.write_motion_bvh(path, local, hips)


def test_interpolation_is_exact_on_linear_motion(tmp_path):
    (tmp_path / "takes").mkdir()
    write_linear_take(tmp_path / "takes" / "linear.bvh")
    res = run_cli(tmp_path, "--data", str(tmp_path / "takes"), "--lengths", "5,15,30,60",
                  "--methods", "interp,bezier")
    moving = sum(n not in FROZEN for n in SKELETON.names)
    aju = 30.0 * STEP_DEG * moving / SKELETON.n_joints          # deg/s; the Hips keep their facing
    skate = 100.0 * np.linalg.norm(VELOCITY[[0, 2]]) / 30.0      # cm/frame: both toes on the floor, sliding
    for key in ("foot_skate", "aju"):
        assert res["ground_truth"][key] == pytest.approx({"foot_skate": skate, "aju": aju}[key], rel=1e-4)
    for n in ("5", "15", "30", "60"):
        entry = res["lengths"][n]
        assert entry["windows"] == math.ceil((100 - int(n) - 20) / 40)
        assert entry["ground_truth"]["aju"] == pytest.approx(aju, rel=1e-4)
        assert entry["ground_truth"]["foot_skate"] == pytest.approx(skate, rel=1e-4)
        for key in ("L2P", "L2Q", "NPSS", "end_pos_cm", "end_rot_deg"):
            assert entry["interp"][key] < 1e-5, (n, key, entry["interp"][key])
        assert entry["interp"]["foot_skate"] == pytest.approx(skate, rel=1e-4)
        assert entry["bezier"]["L2P"] > 0.05 and entry["bezier"]["end_pos_cm"] > 0.1   # an ease is not linear


# ---------------------------------------------------------------- --dump-bvh
def test_dumped_bvh_reproduce_the_generated_motion(tmp_path, fixture_folder, tiny_model):
    out = tmp_path / "dump"
    res = run_cli(tmp_path, "--data", str(fixture_folder), "--lengths", "5,15", "--model", str(tiny_model),
                  "--methods", "model,interp", "--dump-bvh", str(out))
    files = sorted(out.rglob("*.bvh"))
    assert {p.relative_to(out).parts[0] for p in files} == {"model"}          # default: the model methods
    assert len(files) == res["lengths"]["5"]["windows"] + res["lengths"]["15"]["windows"]
    inb = Inbetweener.load(tiny_model)
    takes = data.load_takes(fixture_folder)
    for n in (5, 15):
        w = data.make_windows(takes, n)
        rot, hips = methods.run_model(inb, w, methods.ModelSetting("main", True))
        lr, hp = w.with_transition(rot, hips)
        want, _ = quat.fk(lr, hp, SKELETON.offsets, SKELETON.parents)
        for s in range(len(w)):
            b = bvh.read_bvh(dump.window_file(out, "model", w, s))
            assert b.names == list(SKELETON.names) and b.parents == list(SKELETON.parents)
            np.testing.assert_allclose(b.offsets[1:], SKELETON.offsets[1:] * 100, atol=1e-6)
            assert b.n_frames == n + 20 and b.fps == pytest.approx(30, abs=1e-3)
            got = b.world()[0] / 100.0
            assert np.max(np.abs(got - want[s])) < 1e-5                     # metres
            np.testing.assert_allclose(got[:10], quat.fk(w.local_rot[s, :10], w.hips_pos[s, :10],
                                                         SKELETON.offsets, SKELETON.parents)[0], atol=1e-5)


# ---------------------------------------------------------------- the report page
def test_report_tables_come_from_the_json(tmp_path, fixture_folder, tiny_model):
    import importlib

    eval_report = importlib.import_module("tools.eval_report")
    common = ["--data", str(fixture_folder), "--lengths", "5,15", "--model", str(tiny_model)]
    results = {"history": run_cli(tmp_path, *common),
               "cold_start": run_cli(tmp_path, *common, "--cold-start", "--methods", "model,model_no_bidir")}
    args = eval_report.build_parser().parse_args(["--out", str(tmp_path / "eval.md"), "--img-dir",
                                                  str(tmp_path / "img")])
    (tmp_path / "eval.md").write_text("old\n<!-- SUMMARY:START -->\nHand-written words.\n<!-- SUMMARY:END -->\n"
                                      "<!-- STYLE:START -->\n## Style accuracy\nStyle words.\n<!-- STYLE:END -->\n")
    eval_report.write_page(results, {"model": "tiny.onnx", "seconds": 1}, args)
    md = (tmp_path / "eval.md").read_text()
    assert "Hand-written words." in md and "old" not in md.splitlines()[0]      # the summary is kept
    assert md.rstrip().endswith("## Style accuracy\nStyle words.\n<!-- STYLE:END -->")   # the style section stays
    assert (tmp_path / "img" / "eval_metrics.png").stat().st_size > 10_000
    l2p = md.split("### L2P")[1].split("###")[0]
    row = next(line for line in l2p.splitlines() if line.startswith("| 15 |")).split("|")
    cells = [c.strip().strip("*") for c in row[1:-1]]
    h, c = results["history"]["lengths"]["15"], results["cold_start"]["lengths"]["15"]
    assert cells[:6] == ["15", str(h["windows"]), f"{h['model']['L2P']:.3f}", f"{c['model']['L2P']:.3f}",
                         f"{h['model_no_bidir']['L2P']:.3f}", f"{c['model_no_bidir']['L2P']:.3f}"]
    assert cells[-2:] == [f"{h['interp']['L2P']:.3f}", f"{h['bezier']['L2P']:.3f}"]


def test_a_later_run_at_some_lengths_replaces_only_those():
    """eval_report --add-to-json --lengths 5: the methods rerun at N = 5 replace the saved numbers there only,
    and the page says so; a length the saved run lacks is refused."""
    from tools import eval_report

    def run(methods, lengths, value):
        return {"methods": methods, "lengths": {str(n): {m: {"L2Q": value} for m in methods} for n in lengths}}

    info = {"model": "m.onnx", "model_no_phase": None, "limit": None, "seconds": 1, "machine": "x"}
    saved = {"info": dict(info), "results": {"history": run(["model", "interp"], (5, 30), 1.0)}}
    later = {"history": run(["model"], (5,), 2.0)}
    merged = eval_report.add_to_saved(saved, later, dict(info, seconds=3))
    lengths = merged["results"]["history"]["lengths"]
    assert lengths["5"]["model"]["L2Q"] == 2.0 and lengths["30"]["model"]["L2Q"] == 1.0
    assert lengths["5"]["interp"]["L2Q"] == 1.0
    assert merged["info"]["added"] == [{"methods": {"history": ["model"]}, "seconds": 3, "machine": "x",
                                        "lengths": [5]}]
    with pytest.raises(SystemExit, match="lengths"):
        eval_report.add_to_saved(merged, {"history": run(["model"], (60,), 3.0)}, dict(info))


def test_a_later_run_without_the_no_phase_model_may_add_to_a_run_with_it():
    """eval_report --add-to-json with methods that do not use the no-phase model is accepted whatever no-phase
    model the saved run had; one that used another no-phase model is refused."""
    from tools import eval_report

    def run(methods, value):
        return {"methods": methods, "lengths": {"60": {m: {"L2Q": value} for m in methods}}}

    info = {"model": "m.onnx", "model_no_phase": "nophase.onnx", "limit": None, "seconds": 1, "machine": "x"}
    saved = {"info": dict(info), "results": {"history": run(["model", "model_no_phase"], 1.0)}}
    merged = eval_report.add_to_saved(saved, {"history": run(["model_no_ik"], 2.0)},
                                      dict(info, model_no_phase=None))
    assert merged["results"]["history"]["lengths"]["60"]["model_no_ik"]["L2Q"] == 2.0
    assert merged["info"]["model_no_phase"] == "nophase.onnx"
    with pytest.raises(SystemExit, match="model_no_phase differs"):
        eval_report.add_to_saved(saved, {"history": run(["model_no_phase"], 2.0)},
                                 dict(info, model_no_phase="other.onnx"))
