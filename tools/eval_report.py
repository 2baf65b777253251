"""Evaluate on the validation split, with history and cold start, and write docs/evaluation.md + plots.

    python tools/eval_report.py [--model PATH] [--model-no-phase PATH] [--lengths 5,15,...]
        [--limit N] [--from-json docs/evaluation.json] [--methods ...] [--cold-methods ...]
        [--no-whole-take | --whole-take-only] [--whole-take-methods model,oracle_phase,interp,bezier]

Runs tools/evaluate.py's evaluation on the validation takes (the names in
training/validation_split.txt, read from training.data_access.dataset_root()) in both
modes, in one process, then writes docs/evaluation.json (both result dicts),
docs/img/eval_metrics.png (every metric against transition length),
docs/img/eval_walk_strip.png (a walk transition: ground truth, model, interpolation) and
docs/evaluation.md. The baselines do not depend on the mode, so they run once. The
hand-written summary between the SUMMARY markers of an existing docs/evaluation.md is kept.
``--from-json`` only regenerates the page and the metric plot from saved results;
``--add-to-json`` runs only the methods named and adds them to the saved results.
The whole-take gap evaluation (``tools/evaluate.py --whole-take``: gaps of 30 and 60 frames cut
from every validation take, joint error and root timing per content group) runs after them and
is stored under "whole_take"; ``--whole-take-only`` runs just that and keeps the saved rest.
"""
from __future__ import annotations

import argparse
import json
import os
import re
import sys
import time
from pathlib import Path

from tools import evaluate as ev, phase_ablation
from evaluation import (data, gap_report, gaps, int8_report, methods, plots, report, scoring,
                              style, whole_take)
from evaluation.normalisation import load_norm_stats, validation_folder, validation_names
from evaluation.progress import Progress

REPO = Path(__file__).resolve().parents[1]

DOCS = REPO / "docs"
SUMMARY_START, SUMMARY_END = "<!-- SUMMARY:START -->", "<!-- SUMMARY:END -->"
PLACEHOLDER = ("> **Pending — to be finalised by the lead from the numbers below.** Where the model wins "
               "and loses against interpolation and Bezier, with and without history, and what each "
               "ablation changes.")
STRIP_LENGTH = 60


def kept_summary(md_path: Path) -> str:
    """The text between the SUMMARY markers of an existing report, else the placeholder."""
    if md_path.is_file():
        m = re.search(re.escape(SUMMARY_START) + r"\n(.*?)\n" + re.escape(SUMMARY_END),
                      md_path.read_text(encoding="utf-8"), re.S)
        if m and m.group(1).strip():
            return m.group(1).strip()
    return PLACEHOLDER


def walk_window(takes, n: int):
    """(windows, index) of a straight-walk window: the middle window of the first take named *_walk_normal_*,
    else *_walk_*, else any take, that has a window of length n."""
    for pattern in (r"_walk_normal_", r"(^|_)walk_", r""):
        for t in takes:
            if re.search(pattern, Path(t.name).name):
                w = data.make_windows([t], n)
                if len(w):
                    return w, len(w) // 2
    return None, None


def strip_figure(takes, models, path: Path) -> str:
    """Draws the walk strip (model with history); returns its caption ('' if no window fits)."""
    w, i = walk_window(takes, STRIP_LENGTH)
    if w is None or models.get("main") is None:
        return ""
    one = data.Windows(w.n, w.local_rot[i:i + 1], w.hips_pos[i:i + 1], w.floor[i:i + 1], w.take[i:i + 1],
                       w.start[i:i + 1], w.labels[i:i + 1])
    rows = [("ground truth", one.local_rot[0], one.hips_pos[0])]
    for label, fn in (("model", lambda x: methods.run_model(models["main"], x, methods.ModelSetting("main", True))),
                      ("interpolation", methods.interp)):
        rot, hips = fn(one)
        lr, hp = one.with_transition(rot, hips)
        rows.append((label, lr[0], hp[0]))
    take, frame = one.labels[0].rsplit("@", 1)
    plots.stick_strip(rows, one, 0, path, every=6,
                      title=f"{take}, frames {int(frame) + data.START_KEY}–{int(frame) + one.target} "
                            f"(N = {one.n}), every 6th frame")
    return (f"`{take}`, a gap of {one.n + 1} frames from frame {int(frame) + data.START_KEY}; side view, "
            "every 6th frame, keys in black, generated frames coloured from early (purple) to late (yellow). "
            "The model ran with history.")


def run(a, draw_strip: bool = True) -> tuple[dict, dict, str]:
    lengths = ev.parse_lengths(a.lengths)
    names = validation_names()
    takes = data.load_takes(validation_folder(), names=names)
    stats = load_norm_stats(a.norm_stats)
    no_phase = a.model_no_phase or (ev.NO_PHASE_DEFAULT if ev.NO_PHASE_DEFAULT.is_file() else None)
    models = ev.load_models(a.model, no_phase, True, True, a.threads)
    hist_methods = ev.available_methods(models, ev.parse_methods(a.methods))
    cold_methods = ev.available_methods(models, ev.parse_methods(a.cold_methods, allow_empty=True))
    cold_methods = [m for m in cold_methods if m in ev.MODEL_METHODS]
    n_model = sum(m in ev.MODEL_METHODS for m in hist_methods) + len(cold_methods)
    prog = Progress(ev.planned_frames(takes, lengths, a.limit, n_model), prefix="eval_report")
    t0, load = time.monotonic(), os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"eval_report: {len(takes)} validation takes, lengths {lengths}; with history: {hist_methods}; "
          f"cold start: {cold_methods}", file=sys.stderr)
    results = {"history": ev.evaluate(takes, lengths, stats, models, True, hist_methods, a.limit, progress=prog)}
    cold = ev.evaluate(takes, lengths, stats, models, False, cold_methods, a.limit, progress=prog)
    for n, entry in cold["lengths"].items():   # the baselines ignore the mode: reuse them
        for b in ("interp", "bezier"):
            if b in results["history"]["lengths"][n]:
                entry[b] = results["history"]["lengths"][n][b]
    cold["methods"] = cold_methods + [b for b in ("interp", "bezier") if b in hist_methods]
    results["cold_start"] = cold
    prog.finish()
    a.img_dir.mkdir(parents=True, exist_ok=True)
    caption = strip_figure(takes, models, a.img_dir / "eval_walk_strip.png") if draw_strip else ""
    info = {"model": ev.shown_path(models["main"].session.path),
            "model_name": models["main"].info.get("name"),
            "trained_max_gap_frames": models["main"].info.get("trained_max_gap_frames"),
            "model_no_phase": (ev.shown_path(models["no_phase"].session.path)
                               if models["no_phase"] and "model_no_phase" in hist_methods + cold_methods else None),
            "norm_stats": ev.shown_path(a.norm_stats or ev.NORM_STATS_PATH), "limit": a.limit,
            "seconds": round(time.monotonic() - t0), "strip_caption": caption,
            "machine": f"{os.cpu_count()} CPU cores, load average {load:.1f} at the start, "
                       f"onnxruntime with {a.threads} threads"}
    return results, info, caption


def add_to_saved(saved: dict, results: dict, info: dict) -> dict:
    """Merge the methods of a later run into saved results (same model files and limit; its lengths all among
    the saved ones): a method run at only some lengths replaces the saved numbers at those lengths (a runtime
    change that only touches them)."""
    for key in ("model", "model_no_phase", "limit"):
        if key == "model_no_phase" and info.get(key) is None:
            continue                              # this run did not use a no-phase model
        if saved["info"].get(key) != info.get(key):
            raise SystemExit(f"eval_report: --add-to-json: {key} differs from the saved run "
                             f"({saved['info'].get(key)!r} vs {info.get(key)!r}); rerun everything instead")
    for mode, res in results.items():
        old = saved["results"][mode]
        if not set(res["lengths"]) <= set(old["lengths"]):
            raise SystemExit("eval_report: --add-to-json: transition lengths the saved run does not have")
        new = [m for m in res["methods"] if m not in ("interp", "bezier")]
        for n, entry in res["lengths"].items():
            old["lengths"][n].update({m: entry[m] for m in new if m in entry})
        old["methods"] = old["methods"] + [m for m in new if m not in old["methods"]]
    lengths = sorted({int(n) for r in results.values() for n in r["lengths"]})
    every = sorted({int(n) for n in next(iter(saved["results"].values()))["lengths"]})
    saved["info"].setdefault("added", []).append(
        {"methods": {mode: r["methods"] for mode, r in results.items()}, "seconds": info["seconds"],
         "machine": info["machine"], **({"lengths": lengths} if lengths != every else {})})
    return saved


def run_whole_take(a) -> dict:
    """The whole-take gap evaluation on the validation split (its JSON dict, with the machine)."""
    folder = validation_folder()
    takes = data.load_takes(folder, names=validation_names())
    chosen = ev.parse_whole_take_methods(a.whole_take_methods)
    model = ev.load_models(a.model, None, True, False, a.threads)["main"]
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    print(f"eval_report: whole-take gaps on {len(takes)} validation takes, methods {chosen}", file=sys.stderr)
    whole = ev.run_whole_take(takes, gaps.take_groups(folder, takes), ev.parse_lengths(a.whole_take_lengths),
                              model, chosen, a.limit)
    whole["model"] = ev.shown_path(model.session.path)
    whole["machine"] = (f"{os.cpu_count()} CPU cores, load average {load:.1f} at the start, "
                        f"onnxruntime with {a.threads} threads")
    return whole


def write_page(results: dict, info: dict, a, whole: dict | None = None) -> None:
    a.img_dir.mkdir(parents=True, exist_ok=True)
    plots.metric_curves(results, a.img_dir / "eval_metrics.png", scoring.METRICS,
                        info.get("trained_max_gap_frames") or 60)
    rel = lambda p: os.path.relpath(p, a.out.parent).replace(os.sep, "/")  # noqa: E731
    images = {"metrics": rel(a.img_dir / "eval_metrics.png")}
    if (a.img_dir / "eval_walk_strip.png").is_file() and info.get("strip_caption"):
        images["strip"] = rel(a.img_dir / "eval_walk_strip.png")
    summary = f"{SUMMARY_START}\n{kept_summary(a.out)}\n{SUMMARY_END}"
    text = report.markdown(results, images, info, summary)
    if whole:
        text += "\n" + gap_report.markdown(whole, whole)
    int8 = int8_report.section(a.out.parent / "int8_gate.json")    # tools/int8_gate.py's verdict, if run
    if int8:
        text += "\n" + int8
    phases = phase_ablation.section(a.out.parent / "phase_ablation.json")   # tools/phase_ablation.py, if run
    if phases:
        text += "\n" + phases
    kept = style.kept_section(a.out)   # tools/style_report.py's section stays
    if kept:
        text = text.rstrip("\n") + "\n\n" + kept + "\n"
    a.out.write_text(text, encoding="utf-8")


def strip_per_gap(whole: dict) -> dict:
    """The whole-take result without its per-gap lists (the page needs the summaries only)."""
    return {**whole, "lengths": {n: {k: v for k, v in e.items() if k != "per_gap"}
                                 for n, e in whole["lengths"].items()}}


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--model", type=Path, help="model .onnx (default: the shipped model)")
    ap.add_argument("--model-no-phase", type=Path, help="no-phase ablation model (default: "
                    f"{ev.shown_path(ev.NO_PHASE_DEFAULT)} if present)")
    ap.add_argument("--lengths", default=",".join(map(str, ev.DEFAULT_LENGTHS)))
    ap.add_argument("--limit", type=int, help="at most this many windows per length (quick look)")
    ap.add_argument("--methods", default=",".join(ev.ALL_METHODS),
                    help="methods run with history (add model_pure for the raw rollout)")
    ap.add_argument("--cold-methods", default="model,model_no_bidir,model_no_phase",
                    help="model methods also run cold")
    ap.add_argument("--norm-stats", type=Path)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--out", type=Path, default=DOCS / "evaluation.md")
    ap.add_argument("--img-dir", type=Path, default=DOCS / "img")
    ap.add_argument("--json", type=Path, default=DOCS / "evaluation.json")
    ap.add_argument("--from-json", type=Path, help="skip the evaluation; rebuild the page from this file")
    ap.add_argument("--no-whole-take", action="store_true", help="skip the whole-take gap evaluation")
    ap.add_argument("--whole-take-only", action="store_true", help="run only the whole-take gap evaluation and "
                    "store it in the saved --json results")
    ap.add_argument("--whole-take-lengths", default=",".join(map(str, gaps.LENGTHS)))
    ap.add_argument("--whole-take-methods", default=",".join(whole_take.DEFAULT_METHODS))
    ap.add_argument("--whole-take-json", type=Path, help="also write the whole-take result with its per-gap "
                    "numbers here (with --whole-take-only)")
    ap.add_argument("--add-to-json", action="store_true", help="run only --methods/--cold-methods and add "
                    "them to the saved --json results (same models), e.g. --methods model_pure --cold-methods ''")
    return ap


def main(argv=None) -> int:
    a = build_parser().parse_args(argv)
    if a.from_json:
        saved = json.loads(a.from_json.read_text(encoding="utf-8"))
        write_page(saved["results"], saved["info"], a, saved.get("whole_take"))
        print(f"eval_report: wrote {ev.shown_path(a.out)} from {ev.shown_path(a.from_json)}")
        return 0
    if a.whole_take_only:
        saved = json.loads(a.json.read_text(encoding="utf-8"))
        try:
            whole = run_whole_take(a)
        except (data.DataError, FileNotFoundError, ValueError) as e:
            raise SystemExit(f"eval_report: {e}") from None
        if a.whole_take_json:
            a.whole_take_json.parent.mkdir(parents=True, exist_ok=True)
            a.whole_take_json.write_text(json.dumps(whole, indent=1) + "\n", encoding="utf-8")
        saved["whole_take"] = strip_per_gap(whole)
        a.json.write_text(json.dumps(saved, indent=1) + "\n", encoding="utf-8")
        write_page(saved["results"], saved["info"], a, saved["whole_take"])
        print(ev.whole_take_summary(saved["whole_take"]))
        print(f"eval_report: wrote {ev.shown_path(a.out)} and {ev.shown_path(a.json)} "
              f"({saved['whole_take']['seconds']} s)")
        return 0
    try:
        results, info, _ = run(a, draw_strip=not a.add_to_json)
    except (data.DataError, FileNotFoundError, ValueError) as e:
        raise SystemExit(f"eval_report: {e}") from None
    whole = None
    if a.add_to_json:
        saved = add_to_saved(json.loads(a.json.read_text(encoding="utf-8")), results, info)
        results, info, whole = saved["results"], saved["info"], saved.get("whole_take")
    elif not a.no_whole_take:
        whole = strip_per_gap(run_whole_take(a))
    a.json.parent.mkdir(parents=True, exist_ok=True)
    a.json.write_text(json.dumps({"info": info, "results": results, **({"whole_take": whole} if whole else {})},
                                 indent=1) + "\n", encoding="utf-8")
    write_page(results, info, a, whole)
    print(ev.summary_table(results["history"]))
    print(f"eval_report: wrote {ev.shown_path(a.out)}, {ev.shown_path(a.json)} and plots in "
          f"{ev.shown_path(a.img_dir)} ({info['seconds']} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
