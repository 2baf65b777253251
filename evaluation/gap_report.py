"""The markdown section "Whole-take gaps" of docs/evaluation.md, from a :mod:`.whole_take` result."""
from __future__ import annotations

from . import timing
from .whole_take import MOVING_M

LABELS = {"model": "model", "oracle_phase": "oracle phase", "model_phase_init": "phase init",
          "model_zero_phase": "zero phase",
          "model_one_scale": "one time scale",
          "interp": "interp", "bezier": "bezier"}
HEAD = ("content", "gaps (moving)", "method", "joint error (cm)", "progress error (% of D)",
        "\\|Δ arrival\\| mean / max (frames)", "Δ arrival (frames)", f"on time (≤ {timing.ON_TIME_FRAMES})",
        "backtrack mean / max (cm)", f"backtracking (> {100 * timing.BACKTRACK_M:.0f} cm)", "overshoot (cm)")


def _f(v, digits=1, scale=1.0, sign=False) -> str:
    if v is None:
        return "–"
    return f"{scale * v:+.{digits}f}" if sign else f"{scale * v:.{digits}f}"


def _pair(mean, top, top_digits=1) -> str:
    return "–" if mean is None else f"{_f(mean)} / {_f(top, top_digits)}"


def length_table(entry: dict, methods: list[str]) -> str:
    """One row per content group and method, a capture row per group (its own backtrack / overshoot)."""
    lines = ["| " + " | ".join(HEAD) + " |", "|---|---:|---|" + "---:|" * (len(HEAD) - 3)]
    for group, e in entry["groups"].items():
        first = True
        for name in methods:
            s = e.get(name)
            if s is None:
                continue
            on_time = _f(s["on_time"], 0, 100) + (" %" if s["on_time"] is not None else "")
            cells = [f"**{group}**" if first else "", f"{e['gaps']} ({e['moving']})" if first else "",
                     LABELS.get(name, name), _f(s["joint_error_cm"]), _f(s["progress_error"], 1, 100),
                     _pair(s["arrival_abs"], s["arrival_abs_max"], 0), _f(s["arrival_mean"], 1, sign=True), on_time,
                     _pair(s["backtrack_cm"], s["backtrack_max_cm"]), str(s["backtracking"]) if e["moving"] else "–",
                     _f(s["overshoot_cm"])]
            lines.append("| " + " | ".join(cells) + " |")
            first = False
        c = e.get("capture")
        if c is not None:
            lines.append("| | | *capture* | | | | | | " + f"{_pair(c['backtrack_cm'], c['backtrack_max_cm'])} | "
                         f"{c['backtracking'] if e['moving'] else '–'} | {_f(c['overshoot_cm'])} |")
    return "\n".join(lines)


def markdown(whole: dict, info: dict | None = None) -> str:
    """The section (starts with its '##' heading)."""
    info = info or {}
    methods = whole.get("methods", [])
    doc = ["## Whole-take gaps", "",
           f"Gaps cut from every validation take ({whole.get('takes', 0)} takes), so short fast takes count "
           "too: for N generated frames the start key sits 3 frames into the take and then every 40 frames "
           "while the target key (N + 1 frames later) is inside the take; the keys are the capture's poses. "
           "Every method starts cold (only the two keys); the model runs as shipped (landing, foot IK). "
           "`oracle phase` is the same model fed the PAE phases of the capture around the start key "
           "(frames −30…+30, so it sees 1 s ahead) instead of the initializer's: what any phase initializer "
           "could gain at most. It never ships."
           + (f" Evaluation time: {whole['seconds']} s" + (f" ({info['machine']})" if info.get("machine") else "")
              + "." if whole.get("seconds") is not None else "")
           + (f" **Quick look only: at most {whole['limit']} gaps per length.**" if whole.get("limit") else ""),
           "",
           "- **Joint error**: mean world-space joint position error over the generated frames, every gap.",
           f"- Timing, on the *moving* gaps (the root, the Hips on the floor, travels at least {MOVING_M:g} m "
           "between the keys): **progress** is the root's displacement projected on the start → target line; "
           "**progress error** the largest |progress − capture progress| over the gap, as a share of the "
           "distance D; **arrival** the first frame at 95 % of D, |Δ| (mean and worst gap) and Δ (mean; "
           "negative = early) against the "
           f"capture's, *on time* the share within {timing.ON_TIME_FRAMES} frames; **backtrack** the most the "
           "root comes back toward the start after having been further (mean and worst gap), *backtracking* the "
           f"gaps that come back more than {100 * timing.BACKTRACK_M:.0f} cm where the capture does not; "
           "**overshoot** how far past the target the root goes along the line. The *capture* rows give "
           "the capture's own backtrack and overshoot (its backtracking column: gaps where it comes back "
           "more than 5 cm itself).",
           ""]
    for n, entry in whole.get("lengths", {}).items():
        doc += [f"### N = {n} ({entry['gaps']} gaps, {entry['moving']} moving)", "", length_table(entry, methods), ""]
    return "\n".join(doc) + "\n"
