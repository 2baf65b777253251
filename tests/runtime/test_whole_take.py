"""Whole-take gap evaluation: root timing metrics on synthetic root paths with known answers, the gap
cutting rule on the fixture takes, content groups, and the evaluation end to end (tiny real model)."""
from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from tools import evaluate as ev
from evaluation import data, gap_report, gaps, timing, whole_take

REPO = Path(__file__).resolve().parents[2]
FIXTURES = REPO / "tests" / "fixtures"


def root_path(x, z=None, y: float = 0.95) -> np.ndarray:
    """Hips positions (T, 3) from floor coordinates x (and z) at height y."""
    x = np.asarray(x, np.float64)
    z = np.zeros_like(x) if z is None else np.asarray(z, np.float64)
    return np.stack([x, np.full_like(x, y), z], axis=-1)


# ---------------------------------------------------------------- timing metrics
def test_progress_is_the_displacement_along_the_start_target_line():
    T = 32
    along = np.linspace(0.0, 2.0, T) ** 1.5 / 2.0 ** 0.5            # 0 .. 2 m, easing in
    side = 0.3 * np.sin(np.linspace(0.0, np.pi, T))                 # sway off the line, 0 at both keys
    heading = np.radians(35.0)
    d, n = np.array([np.cos(heading), np.sin(heading)]), np.array([-np.sin(heading), np.cos(heading)])
    floor = np.array([4.0, -1.0]) + along[:, None] * d + side[:, None] * n
    hips = root_path(floor[:, 0], floor[:, 1], y=0.9 + 0.05 * np.sin(np.arange(T)))
    prog, dist = timing.progress(hips)
    assert dist == pytest.approx(2.0)
    np.testing.assert_allclose(prog, along, atol=1e-12)             # the sway and the bobbing do not count
    assert timing.backtrack(prog) == pytest.approx(0.0, abs=1e-12)
    assert timing.overshoot(prog, dist) == pytest.approx(0.0, abs=1e-12)


def test_overshoot_and_walk_back_are_measured():
    # 2 m gap of 41 frames: reaches 2.3 m at frame 20 (0.115 m/frame), walks back to 2.0 at frame 40
    x = np.concatenate([np.linspace(0.0, 2.3, 21), np.linspace(2.3, 2.0, 21)[1:]])
    true = np.linspace(0.0, 2.0, 41)                               # the capture: steady, on time
    pred_hips, true_hips = root_path(x), root_path(true)
    t = timing.gap_timing(pred_hips[None], true_hips[None])
    assert t["distance_m"][0] == pytest.approx(2.0)
    assert t["backtrack_cm"][0] == pytest.approx(30.0)
    assert t["overshoot_cm"][0] == pytest.approx(30.0)
    assert t["backtrack_true_cm"][0] == pytest.approx(0.0) and t["overshoot_true_cm"][0] == pytest.approx(0.0)
    # 95 % of 2 m = 1.9 m: the prediction passes it at frame ceil(1.9 / 0.115) = 17, the capture at 38
    assert t["arrival_pred"][0] == math.ceil(1.9 / 0.115) == 17
    assert t["arrival_true"][0] == 38
    assert t["arrival_delta"][0] == 17 - 38
    # largest gap between the two progress curves, at frame 20: 2.3 - 20 * 0.05 = 1.3 m = 65 % of D
    assert t["progress_error"][0] == pytest.approx(0.65)


def test_arrival_counts_the_first_frame_at_95_percent_and_never_reached_is_T():
    prog = np.array([[0.0, 0.5, 0.94, 0.96, 0.9, 1.0], [0.0, 0.1, 0.2, 0.3, 0.4, 0.5]])
    np.testing.assert_array_equal(timing.arrival_frame(prog, np.array([1.0, 1.0])), [3, 6])
    np.testing.assert_allclose(timing.backtrack(prog), [0.06, 0.0], atol=1e-12)


def test_summary_counts_backtracking_only_where_the_capture_does_not():
    rec = {"joint_error_cm": np.array([1.0, 2.0, 3.0, 4.0]), "distance_m": np.array([2.0, 2.0, 2.0, 0.5]),
           "progress_error": np.array([0.1, 0.2, 0.3, 0.9]), "arrival_delta": np.array([-8, 2, 5, 40]),
           "backtrack_cm": np.array([12.0, 9.0, 1.0, 50.0]), "backtrack_true_cm": np.array([0.0, 7.0, 0.0, 0.0]),
           "overshoot_cm": np.array([10.0, 0.0, 0.0, 0.0]), "overshoot_true_cm": np.zeros(4)}
    moving = rec["distance_m"] >= whole_take.MOVING_M
    s = whole_take.summarise(rec, moving)
    assert s["joint_error_cm"] == pytest.approx(2.5)                 # every gap
    assert s["progress_error"] == pytest.approx(0.2)                 # moving gaps only
    assert s["arrival_abs"] == pytest.approx(5.0) and s["arrival_mean"] == pytest.approx(-1.0 / 3.0)
    assert s["on_time"] == pytest.approx(2.0 / 3.0)
    assert s["arrival_abs_max"] == 8 and s["backtrack_max_cm"] == pytest.approx(12.0)   # gap 3 is not moving
    assert s["backtracking"] == 1                                    # gap 1: the capture walks back too
    assert s["overshoot_cm"] == pytest.approx(10.0 / 3.0)
    c = whole_take.capture_summary(rec, moving)
    assert c["backtracking"] == 1 and c["backtrack_cm"] == pytest.approx(7.0 / 3.0) and c["backtrack_max_cm"] == 7.0


# ---------------------------------------------------------------- gap cutting
@pytest.mark.parametrize("n", [1, 30, 60])
def test_gap_starts_3_in_every_40_while_they_fit(n):
    for f in range(0, 300, 7):
        starts = gaps.gap_starts(f, n)
        assert starts == list(range(3, 3 + 40 * len(starts), 40))
        assert all(s + n + 1 <= f - 1 for s in starts)
        nxt = 3 + 40 * len(starts)
        assert nxt + n + 1 > f - 1, "the next gap would not fit"


def test_gaps_on_a_short_fixture_take_hold_its_frames():
    take = data.take_from_bvh(FIXTURES / "run.bvh")                # 105 frames
    assert take.n_frames == 105
    g = gaps.cut_gaps([take], 60, ["run"])
    np.testing.assert_array_equal(g.start, [3, 43])                 # 43 + 61 = 104, the last frame
    assert data.count_windows(take.n_frames, 60) == 1, "LaFAN1 windows keep only one of them"
    assert g.local_rot.shape == (2, 62) + take.local_rot.shape[1:]
    np.testing.assert_array_equal(g.local_rot[1], take.local_rot[43:105])
    np.testing.assert_array_equal(g.hips_pos[1, g.target], take.hips_pos[104])
    assert g.transition == slice(1, 61) and g.start_key == 0
    assert g.labels == ("run@3", "run@43") and g.groups == ("run", "run")
    walk = data.take_from_bvh(FIXTURES / "walk.bvh")                # 120 frames
    np.testing.assert_array_equal(gaps.cut_gaps([take, walk], 30).start, [3, 43, 3, 43, 83])


def test_content_labels_and_groups(tmp_path):
    part = tmp_path / "dataset-1"
    (part / "cfg").mkdir(parents=True)
    (part / "cfg" / "content_label.txt").write_text("dataset-1_walk\ndataset-1_run\ndataset-1_walk-back\n"
                                                     "dataset-1_bow\n")
    for i, name in enumerate(("w", "r", "b", "g")):
        (part / f"{name}.bvh").write_text("")
        (part / f"{name}.json").write_text(json.dumps({"content": i, "style": 0}))
    (part / "loose.bvh").write_text("")
    labels = [gaps.content_label(part / f"{n}.bvh") for n in ("w", "r", "b", "g", "loose")]
    assert labels == ["walk", "run", "walk-back", "bow", ""]
    assert [gaps.content_group(c) for c in labels] == ["walk", "run", "walk-back", "gestures", "unlabelled"]
    assert [gaps.content_group(c) for c in ("walk-turn-left", "walk-right", "dash", "wave-both-hands")] == \
        ["turns", "walk-side", "dash", "gestures"]


# ---------------------------------------------------------------- end to end
def test_the_capture_itself_scores_zero():
    take = data.take_from_bvh(FIXTURES / "walk.bvh")
    g = gaps.cut_gaps([take], 30)
    rec = whole_take.per_gap(g, g.local_rot[:, g.transition], g.hips_pos[:, g.transition])
    np.testing.assert_allclose(rec["joint_error_cm"], 0.0, atol=1e-9)
    np.testing.assert_allclose(rec["progress_error"], 0.0, atol=1e-12)
    np.testing.assert_array_equal(rec["arrival_delta"], 0)
    assert np.all(rec["distance_m"] > 1.0), "a 1 s walk gap travels more than a metre"


def test_whole_take_cli_json_and_report(tmp_path, tiny_model_path):
    folder = tmp_path / "takes"
    folder.mkdir()
    for name in ("walk", "run", "wave"):
        (folder / f"{name}.bvh").write_bytes((FIXTURES / f"{name}.bvh").read_bytes())
    out = tmp_path / "gaps.json"
    assert ev.main(["--data", str(folder), "--whole-take", "--methods", "model,interp,bezier", "--model",
                    str(tiny_model_path), "--json", str(out), "--quiet"]) == 0
    res = json.loads(out.read_text())
    assert res["methods"] == ["model", "interp", "bezier"] and res["takes"] == 3
    assert set(res["lengths"]) == {"30", "60"}
    e30 = res["lengths"]["30"]
    assert e30["gaps"] == 2 + 3 + 3 and e30["groups"]["all"]["gaps"] == 8     # 105, 120, 120 frames
    assert e30["per_gap"]["labels"][:3] == ["run@3", "run@43", "walk@3"]
    assert res["lengths"]["60"]["gaps"] == 2 + 2 + 2
    assert 0 < e30["moving"] < 8, "the wave stands, the walk and the run move"
    for name in res["methods"]:
        s = e30["groups"]["all"][name]
        assert s["joint_error_cm"] > 0 and 0 <= s["on_time"] <= 1
        assert len(e30["per_gap"][name]["joint_error_cm"]) == 8
    # linear interpolation moves the root at constant speed: never back, never past the target
    assert e30["groups"]["all"]["interp"]["backtrack_cm"] == pytest.approx(0.0, abs=1e-6)
    assert e30["groups"]["all"]["interp"]["overshoot_cm"] == pytest.approx(0.0, abs=1e-6)
    md = gap_report.markdown(res)
    assert md.startswith("## Whole-take gaps") and "### N = 30 (8 gaps" in md and "| **all** |" in md
    assert md.count("| *capture* |") == 2 * len(e30["groups"])


def test_unknown_whole_take_method_is_refused():
    want = "choose from model, model_phase_init, model_zero_phase, model_one_scale, oracle_phase"
    with pytest.raises(SystemExit, match=want):
        ev.main(["--data", str(FIXTURES), "--whole-take", "--methods", "model,nonsense"])
