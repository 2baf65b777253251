"""tools/style_report.py and evaluation/style.py: labels, the style-accuracy bookkeeping, the page section."""
from __future__ import annotations

import json

import numpy as np
import pytest

from tools import style_report
from evaluation import data, style
from evaluation.normalisation import load_norm_stats
from training import style_recogniser as sr


def test_style_labels_are_read_and_made_canonical(tmp_path):
    part = tmp_path / "dataset-1"
    (part / "cfg").mkdir(parents=True)
    (part / "cfg" / "style_label.txt").write_text("dataset-1_normal\ndataset-1_old\ndataset-1_chimpira\n")
    (part / "cfg" / "content_label.txt").write_text("dataset-1_walk\n")
    for i, name in enumerate(("n", "o", "c")):
        (part / f"{name}.bvh").write_text("")
        (part / f"{name}.json").write_text(json.dumps({"content": 0, "style": i}))
    (part / "loose.bvh").write_text("")
    assert [style.style_label(part / f"{n}.bvh") for n in ("n", "o", "c", "loose")] == \
        ["normal", "elderly", "chimpira", ""]
    takes = [data.Take(f"dataset-1/{n}", np.zeros((1, 21, 4)), np.zeros((1, 3)), 0.0) for n in ("o", "loose")]
    assert style.take_labels(tmp_path, takes) == [style.TakeLabel("dataset-1", "elderly", "walk"),
                                                  style.TakeLabel("dataset-1", "", "")]


@pytest.fixture(scope="module")
def walk_gaps(style_walk_takes):
    """Three validation walks (normal, active, elderly) as evaluation takes with their labels."""
    takes = [data.Take(f"dataset-2/{t['name']}", t["std_local_rot"].astype(float),
                       t["std_world_pos"][:, 0].astype(float), 0.0) for t in style_walk_takes[:3]]
    labels = [style.TakeLabel("dataset-2", str(t["style"]), "walk") for t in style_walk_takes[:3]]
    return takes, labels


def test_at_strength_zero_every_asked_style_is_autos_motion(tiny, walk_gaps):
    """Strength 0: every style fills exactly Auto's motion (moved 0 cm), so exactly one of the 7 asked styles of
    each gap is recognised as asked, whatever the recogniser says; the confusion counts add up."""
    takes, labels = walk_gaps
    res = style.evaluate_length(tiny, sr.load(), takes, labels, 30, load_norm_stats(), limit=6, strength=0.0)
    e = res["groups"]["dataset-2 locomotion"]
    assert res["gaps"] == e["gaps"] == 6 and res["fills"] == 6 * 8
    assert e["moved_cm"] == 0.0
    assert e["asked"] == pytest.approx(1 / 7)
    assert e["l2p"]["own"] == pytest.approx(e["l2p"]["auto"]) and e["l2q"]["own"] == pytest.approx(e["l2q"]["auto"])
    c = res["confusion"]["dataset-2"]
    assert np.sum(c["capture"]) == 6 and np.sum(c["asked"]) == 6 * 7 and np.sum(c["auto"]) == 6
    assert np.trace(c["capture"]) / 6 == pytest.approx(e["capture"])
    assert res["groups"]["dataset-2"]["asked"] == e["asked"]


def test_full_strength_moves_the_motion_and_the_page_shows_the_numbers(tiny, walk_gaps):
    takes, labels = walk_gaps
    e = style.evaluate_length(tiny, sr.load(), takes, labels, 30, load_norm_stats(), limit=3)
    g = e["groups"]["dataset-2 locomotion"]
    assert g["moved_cm"] > 0.0
    md = style_report.markdown({"lengths": {"30": e}, "seconds": 1, "machine": "test"}, None)
    pct = style_report.pct
    assert (f"| 30 | dataset-2 locomotion | 3 | {pct(g['capture'])} | {pct(g['auto'])} | {pct(g['asked'])} | "
            f"{pct(g['asked_other'])} | {pct(g['as_own'])} | {g['moved_cm']:.1f} |") in md
    assert (f"| 30 | dataset-2 locomotion | {g['l2p']['own']:.3f} | {g['l2p']['auto']:.3f} | {g['l2q']['own']:.3f} | "
            f"{g['l2q']['auto']:.3f} | {g['foot_skate']['capture']:.2f} / {g['foot_skate']['auto']:.2f} / "
            f"{g['foot_skate']['asked_other']:.2f} |") in md


def test_the_section_is_replaced_its_diagnosis_kept_and_eval_report_keeps_it(tmp_path):
    page = tmp_path / "evaluation.md"
    page.write_text("# Evaluation\n\nbody\n")
    style_report.write_section(page, "## Style accuracy\n\nfirst\n\n" + style_report.DIAGNOSIS)
    text = page.read_text()
    assert text.startswith("# Evaluation\n\nbody\n") and "first" in text
    page.write_text(text.replace("<!-- DIAGNOSIS:START -->\n", "<!-- DIAGNOSIS:START -->\nWhy, by hand.\n"))
    style_report.write_section(page, "## Style accuracy\n\nsecond\n\n" + style_report.DIAGNOSIS)
    text = page.read_text()
    assert "second" in text and "first" not in text and "Why, by hand." in text
    assert text.count(style.SECTION_START) == 1
    assert style.kept_section(page).startswith(style.SECTION_START) and "Why, by hand." in style.kept_section(page)
