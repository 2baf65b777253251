"""Evaluate PhaseBetween on a folder of BVH takes against ground truth and baselines.

    python tools/evaluate.py --data DIR [--lengths 5,15,30,45,60,90,120] [--json OUT.json]
        [--cold-start] [--model PATH] [--model-no-phase PATH] [--norm-stats PATH] [--limit N]
        [--methods model,interp,...] [--dump-bvh DIR [--dump-methods all]]
    python tools/evaluate.py --data DIR --whole-take [--lengths 30,60] [--methods model,oracle_phase,interp,bezier]

Every ``*.bvh`` below DIR (subfolders included) on the training skeleton at 30 fps is cut
into windows of N + 20 frames every 40 frames for each transition length N (10 context
frames, the start key at frame 9, the target key at frame 10 + N). Each method fills the
N frames strictly inside the gap; see docs/evaluation.md for the metrics. With history
(default) the model gets the 9 frames before the start key as history; ``--cold-start``
gives it only the two keys. Methods: model, model_no_bidir (lambda = 0), model_no_phase
(when a no-phase model is given or found at runs/moe_nophase/nophase.onnx), interp, bezier,
and on request model_pure (the raw rollout: no landing correction, no foot IK) and oracle_phase
(the model started on the capture's PAE phases around the start key; needs torch).
Progress goes to stderr; the JSON goes to --json (and a summary table to stdout):

    {"windows": all windows, "takes": T, "mode": "history" | "cold_start", "methods": [...],
     "ground_truth": {"foot_skate", "aju"} over whole takes,
     "lengths": {"60": {"windows": S, "ground_truth": {"foot_skate", "aju"} of the windows,
                        "model": {"L2P", "L2Q", "NPSS", "foot_skate", "aju", "end_pos_cm", "end_rot_deg"},
                        "interp": {...}, "bezier": {...}, "model_no_bidir": {...}, "model_no_phase": {...}}, ...},
     "seconds", "model", "model_no_phase", "norm_stats"}

``--whole-take`` instead cuts gaps from every take, short ones included (evaluation/gaps.py:
start keys 3 frames in, then every 40 frames; cold start), and reports the joint error and the root's
timing (progress error, arrival, backtrack, overshoot) per content group; methods model,
oracle_phase (the capture's PAE phases as starting phases; needs torch), interp, bezier. JSON layout:
evaluation/whole_take.py.
"""
from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from evaluation import data, dump, gaps, methods, phase_sources, scoring, whole_take
from evaluation.normalisation import DEFAULT_PATH as NORM_STATS_PATH, load_norm_stats
from evaluation.progress import Progress

REPO = Path(__file__).resolve().parents[1]

DEFAULT_LENGTHS = (5, 15, 30, 45, 60, 90, 120)
NO_PHASE_DEFAULT = REPO / "runs" / "moe_nophase" / "nophase.onnx"
MODEL_METHODS = {  # JSON name -> (model key, bi-directional control, pure rollout)
    "model": ("main", True, False),
    "model_no_bidir": ("main", False, False),
    "model_no_phase": ("no_phase", True, False),
    "model_pure": ("main", True, True),
    "oracle_phase": ("main", True, False),
    "model_phase_init": ("main", True, False),   # with the phase initializer (methods.RUNTIME_VARIANTS)
    "model_zero_phase": ("main", True, False),   # zero starting phases (methods.RUNTIME_VARIANTS)
    "model_one_scale": ("main", True, False),    # no timing candidates (methods.RUNTIME_VARIANTS)
    "model_no_ik": ("main", True, False),        # no foot IK and no floor pass (methods.RUNTIME_VARIANTS)
    # starting phases from phase_sources.PHASE_SOURCES (never ships)
}
ALL_METHODS = ("model", "interp", "bezier", "model_no_bidir", "model_no_phase")
"""The default methods; ``model_pure`` (no landing correction, no foot IK) and ``oracle_phase`` run when asked for."""
KNOWN_METHODS = ALL_METHODS + ("model_pure", "oracle_phase", "model_phase_init", "model_zero_phase", "model_one_scale",
                               "model_no_ik")


def shown_path(path) -> str | None:
    """A path for the JSON: relative to the repository when inside it, else the file name only."""
    if path is None:
        return None
    path = Path(path).resolve()
    try:
        return path.relative_to(REPO).as_posix()
    except ValueError:
        return path.name


def available_methods(models: dict, method_names=ALL_METHODS) -> list[str]:
    """The requested methods whose model (if they need one) is loaded."""
    return [m for m in method_names if m not in MODEL_METHODS or models.get(MODEL_METHODS[m][0]) is not None]


def planned_frames(takes, lengths, limit: int | None, n_model_methods: int) -> int:
    """Progress units of a run: generated frames of every model method (baseline frames if none)."""
    per = sum(min(sum(data.count_windows(t.n_frames, n) for t in takes), limit or 10 ** 9) * n for n in lengths)
    return per * max(n_model_methods, 1)


def evaluate(takes, lengths, stats, models: dict, history: bool = True, method_names=ALL_METHODS,
             limit: int | None = None, dump_dir=None, dump_methods=None, quiet: bool = False,
             progress: Progress | None = None) -> dict:
    """Run every method on every window; returns the evaluation dict (layout in the module docstring).

    models: {"main": Inbetweener, "no_phase": Inbetweener or None}. Methods whose model is
    missing are left out. dump_methods: the methods written as BVH to dump_dir (default: the
    model methods); "ground_truth" may be among them. progress: a shared Progress (counting on
    from its current count), else one of its own.
    """
    names = available_methods(models, method_names)
    model_names = [m for m in names if m in MODEL_METHODS]
    if dump_methods is None:
        dump_methods = model_names
    windows = {n: data.make_windows(takes, n, limit) for n in lengths}
    own = progress is None
    prog = progress or Progress(planned_frames(takes, lengths, limit, len(model_names)), quiet=quiet)
    out = {"windows": sum(len(w) for w in windows.values()), "takes": len(takes),
           "mode": "history" if history else "cold_start", "methods": names,
           "ground_truth": scoring.takes_quality(takes), "lengths": {}}
    done, t0 = prog.done, time.monotonic()
    for n, w in windows.items():
        entry = {"windows": len(w), "ground_truth": {}}
        out["lengths"][str(n)] = entry
        if not len(w):
            continue
        entry["ground_truth"] = scoring.ground_truth_quality(w)
        if dump_dir is not None and "ground_truth" in dump_methods:
            dump.dump_windows(dump_dir, "ground_truth", w, w.local_rot[:, w.transition], w.hips_pos[:, w.transition])
        for name in names:
            if name in MODEL_METHODS:
                key, bidir, pure = MODEL_METHODS[name]
                setting = methods.ModelSetting(key, history, bidir, pure, **methods.RUNTIME_VARIANTS.get(name, {}))
                base = done
                prog.update(done, f"{name}, N={n}", force=True)
                phases = phase_sources.PHASE_SOURCES.get(name, phase_sources.zero)(w, takes)
                rot, hips = methods.run_model(models[key], w, setting, lambda f, base=base: prog.update(base + f),
                                              initial_phases=phases)
                done += len(w) * n
            else:
                rot, hips = methods.BASELINES[name](w)
            entry[name] = scoring.score(w, rot, hips, stats)
            if dump_dir is not None and name in dump_methods:
                dump.dump_windows(dump_dir, name, w, rot, hips)
        if not model_names:
            done += len(w) * n
        prog.update(done, f"N={n} scored")
    if own:
        prog.finish()
    out["seconds"] = round(time.monotonic() - t0, 1)
    return out


def summary_table(result: dict) -> str:
    """A plain-text table: one row per length and method."""
    rows = [f"{'N':>4} {'method':<16}" + "".join(f"{m:>12}" for m in scoring.METRICS)]
    for n, entry in result["lengths"].items():
        for name in result["methods"]:
            if name in entry:
                rows.append(f"{n:>4} {name:<16}" + "".join(f"{entry[name][m]:>12.4f}" for m in scoring.METRICS))
        gt = entry.get("ground_truth") or {}
        if gt:
            rows.append(f"{n:>4} {'ground_truth':<16}" + " " * 36 +
                        "".join(f"{gt[m]:>12.4f}" for m in scoring.QUALITY))
    return "\n".join(rows)


def parse_lengths(text: str) -> list[int]:
    try:
        lengths = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise SystemExit(f"evaluate: --lengths must be comma-separated whole numbers of frames, got {text!r}") from None
    if not lengths or min(lengths) < 1:
        raise SystemExit(f"evaluate: --lengths needs transition lengths of at least 1 frame, got {text!r}")
    return lengths


def parse_methods(text: str, allow_empty: bool = False) -> list[str]:
    chosen = [m.strip() for m in text.split(",") if m.strip()]
    unknown = sorted(set(chosen) - set(KNOWN_METHODS))
    if unknown or not (chosen or allow_empty):
        raise SystemExit(f"evaluate: unknown methods {unknown or text!r}; choose from {', '.join(KNOWN_METHODS)}")
    return chosen


def load_models(model_path, no_phase_path, need_main: bool, need_no_phase: bool, threads: int) -> dict:
    models = {"main": None, "no_phase": None}
    if not (need_main or (need_no_phase and no_phase_path is not None)):
        return models
    from model_runtime.errors import PhaseBetweenError
    from model_runtime.inbetween import Inbetweener
    try:
        if need_main:
            models["main"] = Inbetweener.load(model_path, threads=threads)
        if need_no_phase and no_phase_path is not None:
            models["no_phase"] = Inbetweener.load(no_phase_path, threads=threads)
    except PhaseBetweenError as e:
        raise SystemExit(f"evaluate: {e}") from None
    return models


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--data", type=Path, required=True, help="folder of BVH takes (searched recursively)")
    ap.add_argument("--lengths", help="transition lengths, frames (default: "
                    f"{','.join(map(str, DEFAULT_LENGTHS))}; with --whole-take {','.join(map(str, gaps.LENGTHS))})")
    ap.add_argument("--json", type=Path, help="write the results here")
    ap.add_argument("--cold-start", action="store_true", help="no history: the model sees only the two keys")
    ap.add_argument("--model", type=Path, help="model .onnx (default: the shipped model)")
    ap.add_argument("--model-no-phase", type=Path, help=f"no-phase ablation model (default: "
                    f"{shown_path(NO_PHASE_DEFAULT)} if present)")
    ap.add_argument("--norm-stats", type=Path, help=f"L2P statistics (default: {shown_path(NORM_STATS_PATH)})")
    ap.add_argument("--limit", type=int, help="at most this many windows per length, evenly picked")
    ap.add_argument("--methods", help=f"comma-separated, from {', '.join(KNOWN_METHODS)} (default: "
                    f"{','.join(ALL_METHODS)}); with --whole-take from {', '.join(whole_take.KNOWN_METHODS)}")
    ap.add_argument("--whole-take", action="store_true", help="gaps cut from every take (cold start), joint "
                    "error and root timing per content group")
    ap.add_argument("--dump-bvh", type=Path, help="write every generated window as BVH into this folder")
    ap.add_argument("--dump-methods", help="methods to dump (default: the model methods; 'all' adds the "
                    "baselines and ground_truth)")
    ap.add_argument("--threads", type=int, default=2, help="onnxruntime threads")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    return ap


def main(argv=None) -> int:
    a = build_parser().parse_args(argv)
    if a.whole_take:
        return main_whole_take(a)
    lengths = parse_lengths(a.lengths or ",".join(map(str, DEFAULT_LENGTHS)))
    chosen = parse_methods(a.methods or ",".join(ALL_METHODS))
    no_phase = a.model_no_phase or (NO_PHASE_DEFAULT if NO_PHASE_DEFAULT.is_file() else None)
    if a.model_no_phase is not None and not a.model_no_phase.is_file():
        raise SystemExit(f"evaluate: --model-no-phase {a.model_no_phase} does not exist")
    dump_methods = None
    if a.dump_methods:
        dump_methods = list(KNOWN_METHODS) + ["ground_truth"] if a.dump_methods == "all" else \
            [m.strip() for m in a.dump_methods.split(",")]
    try:
        takes = data.load_takes(a.data)
        stats = load_norm_stats(a.norm_stats, a.quiet)
    except (data.DataError, FileNotFoundError, ValueError) as e:
        raise SystemExit(f"evaluate: {e}") from None
    models = load_models(a.model, no_phase, any(MODEL_METHODS.get(m, ("",))[0] == "main" for m in chosen),
                         "model_no_phase" in chosen, a.threads)
    if not a.quiet:
        print(f"evaluate: {len(takes)} takes, lengths {lengths}, "
              f"{'cold start' if a.cold_start else 'with history'}", file=sys.stderr)
    result = evaluate(takes, lengths, stats, models, not a.cold_start, chosen, a.limit, a.dump_bvh,
                      dump_methods, a.quiet)
    result["model"] = shown_path(models["main"].session.path) if models["main"] is not None else None
    result["model_no_phase"] = shown_path(models["no_phase"].session.path) if models["no_phase"] is not None else None
    result["norm_stats"] = shown_path(a.norm_stats or NORM_STATS_PATH)
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(result, indent=1, sort_keys=False) + "\n", encoding="utf-8")
    print(summary_table(result))
    print(f"{result['windows']} windows over {len(lengths)} lengths in {result['seconds']} s", file=sys.stderr)
    return 0


def parse_whole_take_methods(text: str | None) -> list[str]:
    chosen = [m.strip() for m in (text or ",".join(whole_take.DEFAULT_METHODS)).split(",") if m.strip()]
    unknown = sorted(set(chosen) - set(whole_take.KNOWN_METHODS))
    if unknown or not chosen:
        raise SystemExit(f"evaluate: unknown whole-take methods {unknown or text!r}; choose from "
                         f"{', '.join(whole_take.KNOWN_METHODS)}")
    return chosen


def run_whole_take(takes, groups, lengths, model, chosen, limit, quiet: bool = False, progress=None) -> dict:
    """whole_take.evaluate with a progress bar (its own unless one is given); adds the limit to the result."""
    n_model = sum(m not in whole_take.BASELINES for m in chosen)
    prog = progress or Progress(whole_take.planned_frames(takes, lengths, limit, n_model), quiet=quiet)
    try:
        result = whole_take.evaluate(takes, groups, lengths, model, chosen, limit, prog)
    except RuntimeError as e:
        raise SystemExit(f"evaluate: {e}") from None
    if progress is None:
        prog.finish()
    result["limit"] = limit
    return result


def whole_take_summary(result: dict) -> str:
    """A plain-text table: per length, group and method, the headline numbers."""
    rows = [f"{'N':>4} {'group':<11}{'gaps':>6}{'mov':>5} {'method':<13}{'joint cm':>9}{'prog %':>8}"
            f"{'|d arr|':>8}{'on time':>8}{'back cm':>8}{'back n':>7}{'over cm':>8}"]
    f = lambda v, s=1.0: f"{s * v:.1f}" if v is not None else "-"  # noqa: E731
    for n, entry in result["lengths"].items():
        for g, e in entry["groups"].items():
            for m in result["methods"]:
                s = e[m]
                rows.append(f"{n:>4} {g:<11}{e['gaps']:>6}{e['moving']:>5} {m:<13}{f(s['joint_error_cm']):>9}"
                            f"{f(s['progress_error'], 100):>8}{f(s['arrival_abs']):>8}{f(s['on_time'], 100):>8}"
                            f"{f(s['backtrack_cm']):>8}{s['backtracking']:>7}{f(s['overshoot_cm']):>8}")
    return "\n".join(rows)


def main_whole_take(a) -> int:
    lengths = parse_lengths(a.lengths or ",".join(map(str, gaps.LENGTHS)))
    chosen = parse_whole_take_methods(a.methods)
    try:
        takes = data.load_takes(a.data)
    except data.DataError as e:
        raise SystemExit(f"evaluate: {e}") from None
    groups = gaps.take_groups(a.data, takes)
    need_model = any(m not in whole_take.BASELINES for m in chosen)
    model = load_models(a.model, None, need_model, False, a.threads)["main"]
    if not a.quiet:
        print(f"evaluate: whole takes, {len(takes)} takes, lengths {lengths}, methods {chosen}", file=sys.stderr)
    result = run_whole_take(takes, groups, lengths, model, chosen, a.limit, a.quiet)
    result["model"] = shown_path(model.session.path) if model is not None else None
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(result, indent=1) + "\n", encoding="utf-8")
    print(whole_take_summary(result))
    print(f"{sum(e['gaps'] for e in result['lengths'].values())} gaps over {len(lengths)} lengths in "
          f"{result['seconds']} s", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
