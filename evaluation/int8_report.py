"""The "int8 model" section of docs/evaluation.md, from the quality gate's result (docs/int8_gate.json,
written by tools/int8_gate.py)."""
from __future__ import annotations

import json
from pathlib import Path

NAMES = {"L2P": "L2P", "L2Q": "L2Q", "foot_skate": "foot skate (cm/frame)"}


def markdown(gate: dict) -> str:
    """The section: the verdict, the metric table (float32 / int8, relative change), parity and drift."""
    tol = 100 * gate["tolerance"]
    shipped = "the int8 model ships" if gate["passes"] else "the extension ships the float32 model"
    lines = [
        "## int8 model", "",
        f"`python tools/int8_gate.py` quantizes the float32 model with `training.quantize` "
        f"({gate.get('int8_precision') or 'int8'}; {gate['sizes_mb']['int8']} MB against "
        f"{gate['sizes_mb']['fp32']} MB) and compares the two on the validation windows above, the runtime's "
        f"defaults, cold start and with history"
        + (f" (runtime of commit {gate['commit']})" if gate.get("commit") else "")
        + f". It may ship only if every number below is at most {tol:.0f} % "
        f"above float32. Verdict: **{'PASS' if gate['passes'] else 'FAIL'}**, so {shipped}."
        + (f" Quick look only: at most {gate['limit']} windows per length." if gate.get("limit") else ""), "",
        "| mode | frames | " + " | ".join(f"{NAMES[m]} fp32 / int8" for m in NAMES) + " |",
        "|---|---|" + "---|" * len(NAMES),
    ]
    for mode, by_len in gate["metrics"].items():
        for n, ms in by_len.items():
            cells = []
            for m in NAMES:
                a, b = ms[m]
                rel = 100 * (b / a - 1)
                cell = f"{a:.4f} / {b:.4f} ({rel:+.1f} %)"
                cells.append(f"**{cell}**" if rel > tol else cell)
            lines.append(f"| {mode.replace('_', ' ')} | {n} | " + " | ".join(cells) + " |")
    p = gate["parity"]
    drift = ", ".join(f"frame {f}: {v['mean']:.2f} / {v['max']:.2f}" for f, v in p["drift_cm"].items())
    lines += [
        "",
        f"Bold: above the {tol:.0f} % allowance. One network step on the inputs of {p['gaps']} real 120-frame "
        f"rollouts ({p['steps']} steps): mean output difference {p['step_error_mean_std']:.4f} output standard "
        f"deviations (largest {p['step_error_max_std']:.2f}); batched and one-at-a-time runs differ by at most "
        f"{p['batched_vs_single_max']:.1e} (one activation scale per row, so a gap's motion does not depend on "
        "the gaps filled with it). Rollout drift between the two models over those gaps, mean joint distance "
        f"in cm (mean / largest over the gaps): {drift}. The drift is largest mid-gap, where a gap's two "
        "timing candidates can swap, and closes at the target key.", "",
    ]
    return "\n".join(lines) + "\n"


def section(path: Path) -> str:
    """The section for the gate result at ``path``, or "" when there is none."""
    return markdown(json.loads(path.read_text())) if path.is_file() else ""
