"""The markdown of docs/evaluation.md, generated from the two evaluation dicts (history, cold start).

Everything numeric in the report comes from here (tables and the generated comparisons);
only the summary paragraph passed in as ``summary`` is written by hand.
"""
from __future__ import annotations

import math

from .scoring import METRICS

COLUMNS = (  # (header, mode, method)
    ("model", "history", "model"),
    ("model cold", "cold_start", "model"),
    ("no-bidir", "history", "model_no_bidir"),
    ("no-bidir cold", "cold_start", "model_no_bidir"),
    ("no-phase", "history", "model_no_phase"),
    ("no-phase cold", "cold_start", "model_no_phase"),
    ("pure", "history", "model_pure"),
    ("pure cold", "cold_start", "model_pure"),
    ("phase init", "history", "model_phase_init"),
    ("phase init cold", "cold_start", "model_phase_init"),
    ("zero phase", "history", "model_zero_phase"),
    ("zero phase cold", "cold_start", "model_zero_phase"),
    ("one time scale", "history", "model_one_scale"),
    ("one time scale cold", "cold_start", "model_one_scale"),
    ("no IK", "history", "model_no_ik"),
    ("no IK cold", "cold_start", "model_no_ik"),
    ("oracle phase", "history", "oracle_phase"),
    ("oracle phase cold", "cold_start", "oracle_phase"),
    ("interp", "history", "interp"),
    ("bezier", "history", "bezier"),
)
UNITS = {"L2P": "", "L2Q": "", "NPSS": "", "foot_skate": " (cm/frame)", "aju": " (deg/s)",
         "end_pos_cm": " (cm)", "end_rot_deg": " (deg)"}
CLOSEST_TO_GT = ("aju",)   # better = closer to the ground truth; every other metric: lower is better
BASELINES = ("interp", "bezier")


def value(results, mode, method, n, metric):
    entry = results.get(mode, {}).get("lengths", {}).get(str(n), {})
    src = entry.get("ground_truth") if method == "ground_truth" else entry.get(method)
    v = (src or {}).get(metric)
    return None if v is None or (isinstance(v, float) and math.isnan(v)) else float(v)


def fmt(v, metric) -> str:
    if v is None:
        return "–"
    if metric == "NPSS":
        return f"{v:.4f}"
    return f"{v:.3f}" if abs(v) < 10 else f"{v:.1f}"


def lengths_of(results) -> list[int]:
    ns = set()
    for mode in results.values():
        ns |= {int(n) for n, e in mode.get("lengths", {}).items() if e.get("windows")}
    return sorted(ns)


def present_columns(results):
    return [c for c in COLUMNS if any(value(results, c[1], c[2], n, "L2P") is not None for n in lengths_of(results))]


def _score(v, metric, gt):
    """Smaller is better."""
    if metric in CLOSEST_TO_GT:
        return abs(v - gt) if gt is not None else math.inf
    return v


def metric_table(results, metric) -> str:
    cols = present_columns(results)
    with_gt = metric in ("foot_skate", "aju")
    head = ["N", "windows"] + [c[0] for c in cols] + (["ground truth"] if with_gt else [])
    lines = ["| " + " | ".join(head) + " |", "|" + "---:|" * len(head)]
    for n in lengths_of(results):
        gt = value(results, "history", "ground_truth", n, metric) if with_gt else None
        vals = [value(results, mode, method, n, metric) for _, mode, method in cols]
        scores = [_score(v, metric, gt) if v is not None else math.inf for v in vals]
        best = min(scores) if scores else math.inf
        cells = [f"**{fmt(v, metric)}**" if v is not None and s == best else fmt(v, metric)
                 for v, s in zip(vals, scores, strict=False)]
        windows = results.get("history", {}).get("lengths", {}).get(str(n), {}).get("windows", 0)
        lines.append("| " + " | ".join([str(n), str(windows)] + cells + ([fmt(gt, metric)] if with_gt else [])) + " |")
    return "\n".join(lines)


def comparisons(results) -> str:
    """A generated table: per metric and mode, the lengths where the model beats both baselines."""
    ns = lengths_of(results)
    modes = [(m, label) for m, label in (("history", "with history"), ("cold_start", "cold start"))
             if any(value(results, m, "model", n, "L2P") is not None for n in ns)]
    if not modes:
        return "_The model was not evaluated._"
    rows = ["| metric | " + " | ".join(f"model {label}: better at N =" for _, label in modes) + " |",
            "|---|" + "---|" * len(modes)]
    for metric in METRICS:
        cells = []
        for mode, _ in modes:
            wins, total = [], 0
            for n in ns:
                m = value(results, mode, "model", n, metric)
                base = [b for b in (value(results, "history", b, n, metric) for b in BASELINES) if b is not None]
                if m is None or not base:
                    continue
                total += 1
                gt = value(results, "history", "ground_truth", n, metric)
                if _score(m, metric, gt) < min(_score(b, metric, gt) for b in base):
                    wins.append(n)
            cells.append(f"{_ns(wins)} ({len(wins)} of {total})")
        rows.append(f"| {metric} | " + " | ".join(cells) + " |")
    return "\n".join(rows)


def _ns(ns) -> str:
    return ", ".join(map(str, ns)) if ns else "none"


def ablation_table(results) -> str:
    """Mean relative change of each ablation against the full model, per metric, over all lengths."""
    rows = ["| ablation | mode | " + " | ".join(METRICS) + " |", "|---|---|" + "---:|" * len(METRICS)]
    for ab, name in (("model_no_bidir", "no bi-directional control (λ = 0)"), ("model_no_phase", "no phases"),
                     ("model_pure", "no landing correction, no foot IK (pure rollout)")):
        for mode in ("history", "cold_start"):
            cells, any_value = [], False
            for metric in METRICS:
                rel = []
                for n in lengths_of(results):
                    a, m = value(results, mode, ab, n, metric), value(results, mode, "model", n, metric)
                    if a is not None and m:
                        rel.append(a / m - 1.0)
                any_value |= bool(rel)
                cells.append(f"{100 * sum(rel) / len(rel):+.0f} %" if rel else "–")
            if any_value:
                rows.append(f"| {name} | {mode.replace('_', ' ')} | " + " | ".join(cells) + " |")
    return "\n".join(rows) if len(rows) > 2 else "_No ablation model was evaluated._"


def ground_truth_line(results) -> str:
    gt = results.get("history", {}).get("ground_truth", {})
    if not gt:
        return ""
    return (f"Over whole validation takes the ground truth has a foot skate of {gt['foot_skate']:.3f} cm/frame "
            f"and angular joint updates of {gt['aju']:.1f} deg/s.")


def markdown(results: dict, images: dict[str, str], info: dict, summary: str) -> str:
    """The whole report. images: {"metrics": relative path, "strip": relative path}; info: run facts."""
    h = results.get("history", {})
    doc = [
        "# Evaluation",
        "",
        "<!-- Generated by `python tools/eval_report.py`; edit that script (or evaluation/report.py), "
        "not this file. -->",
        "",
        f"Validation split (`training/validation_split.txt`): {h.get('takes', 0)} takes, "
        f"{h.get('windows', 0)} windows over all lengths. Model: `{info.get('model')}`"
        + (f"; no-phase ablation: `{info['model_no_phase']}`" if info.get("model_no_phase") else
           "; no-phase ablation: not evaluated (no model)") + ". "
        f"Evaluation time: {info.get('seconds', '?')} s ({info.get('machine', '')})."
        + "".join(f" Added later: {', '.join(m for ms in add['methods'].values() for m in ms)}"
                  + (f" at N = {', '.join(map(str, add['lengths']))}" if add.get("lengths") else "")
                  + f" ({add['seconds']} s)." for add in info.get("added", []))
        + (f" **Quick look only: at most {info['limit']} windows per length.**" if info.get("limit") else ""),
        "",
        "## Summary",
        "",
        summary.strip(),
        "",
        "Where the model beats both baselines (interpolation and Bezier; AJU: closer to the ground truth), "
        "generated from the tables below:",
        "",
        comparisons(results),
        "",
        ground_truth_line(results),
        "",
        "## How it is measured",
        "",
        "```bash",
        "python tools/eval_report.py                       # this page: validation split, both modes",
        "python tools/evaluate.py --data DIR --json OUT.json [--cold-start] [--dump-bvh DIR]",
        "python evaluation/normalisation.py          # recompute the L2P statistics (training split)",
        "```",
        "",
        "- **Windows** (LaFAN1 benchmark rule): for each transition length N a window of N + 20 frames "
        "starts every 40 frames of a take while it fits (`s + N + 20 < F`). Frames 0–9 are the context "
        "(frame 9 is the start key), frames 10…9+N are generated, frame 10+N is the target key.",
        "- **With history** the runtime gets frames 0–8 as `history_*` (the gap is N + 1 frames, "
        "(N + 1)/30 s, and the runtime returns exactly the N frames strictly inside it); **cold start** "
        "gives it only the two keys. The baselines only ever use the two keys. The model runs with the "
        "runtime's defaults (landing on the keys, foot IK on, no path, style AUTO).",
        "- **Methods**: the model; `no-bidir`, the same model with bi-directional control off (λ = 0); "
        "`no-phase`, a model trained without the phase gating input; `pure` (where present), the raw "
        "network rollout without the runtime's landing correction and foot IK; "
        "`interp`, lerp of the Hips and "
        "slerp of every joint (LaFAN1's baseline); `bezier`, what Blender shows between two default keys "
        "(auto-clamped Bezier, every quaternion channel eased on its own).",
        "- **L2P, L2Q, NPSS**: LaFAN1 definitions over the transition frames (windows canonicalised on "
        "frame 9; L2P normalised with per-coordinate statistics of the training split, "
        "`evaluation/norm_stats.json`). Lower is better.",
        "- **Foot skate** (cm/frame): mean horizontal toe motion while the toe is below 1.5 cm and moves "
        "vertically slower than 1 m/s, over frames 9…10+N. The floor is the lowest ground-truth toe "
        "height of the take, the same for every method. Lower is better; the ground truth is the reference.",
        "- **AJU** (deg/s): angular joint updates (Starke et al. 2023, Tables 1 and 3) over the same frames; "
        "closer to the ground "
        "truth is better (too low = too little motion detail). Any monotone two-key interpolation gives "
        "the same value, so interp and bezier tie.",
        "- **End error**: mean joint position (cm) and rotation (deg) error of the last generated frame, "
        "1/30 s before the target key, against the ground truth. Lower is better.",
        "- Bold: the best method of a row (AJU: the closest to the ground truth). The vertical line in "
        f"the plots marks {info.get('trained_max_gap_frames') or 60} frames, the longest gap seen in training.",
        "",
        "## Metrics against transition length",
        "",
        f"![metrics]({images['metrics']})",
        "",
    ]
    for metric in METRICS:
        doc += [f"### {metric}{UNITS[metric]}", "", metric_table(results, metric), ""]
    doc += ["## Ablations", "",
            "Mean relative change against the full model in the same mode (over all lengths; "
            "positive = the ablation has a larger value):", "", ablation_table(results), ""]
    if images.get("strip"):
        doc += ["## A walk transition", "", info.get("strip_caption", ""), "", f"![walk]({images['strip']})", ""]
    return "\n".join(doc).replace("\n\n\n", "\n\n") + "\n"
