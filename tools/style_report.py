"""Does a chosen style read as that style? The style recogniser's verdict on the in-betweener's gaps.

    python tools/style_report.py                 # validation split, gaps of 30/60/120 -> tables on stdout,
                                                 # docs/style_report.json, docs/img/style_strip.png and the
                                                 # "Style accuracy" section of docs/evaluation.md
    python tools/style_report.py --lengths 60 --strength 0.5 --no-write      # print only
    python tools/style_report.py --lengths 60 --style-gain 4 --no-write      # FillOptions.style_gain = 4
    python tools/style_report.py --lengths 60 --only-locomotion --phase-init --no-write
    python tools/style_report.py --one-step    # does the network's next pose depend on its style input?

Every validation gap (:mod:`evaluation.style`) is filled cold once per style of its dataset
part and once with Auto; the recogniser (``training/style_recogniser.py``, weights
``training/assets/style_recogniser.npz``; trained by ``python -m training.train_style``) says which
style each filled gap (with its two keys) reads as. ``--style-gain K`` runs the runtime with
``FillOptions.style_gain = K`` (the style input K times the one-hot). numpy and onnxruntime only (no torch).
"""
from __future__ import annotations

import argparse
import dataclasses
import json
import os
import re
import sys
import time
from pathlib import Path

from model_runtime import Inbetweener
from model_runtime.types import FillOptions
from evaluation import data, plots, style
from evaluation.normalisation import load_norm_stats, validation_folder, validation_names
from training import style_recogniser

REPO = Path(__file__).resolve().parents[1]

DOCS = REPO / "docs"
START, END = style.SECTION_START, style.SECTION_END
STRIP_STYLES = ("active", "elderly", "feminine")
STRIP_TAKE = r"dataset-2_walk_normal_"
GROUP_ORDER = ("dataset-2 locomotion", "dataset-2 gestures", "dataset-2", "dataset-1")
TARGETS = {"asked": 0.60, "auto": 0.50}
"""Targets on dataset-2 locomotion at 60 frames (issue: asked style >= 60 %, Auto as the take's own >= 50 %)."""


def pct(v) -> str:
    return "–" if v is None else f"{100 * v:.0f} %"


def accuracy_table(res: dict) -> str:
    """One row per length and group."""
    head = ["N", "group", "gaps", "capture", "Auto as own", "asked", "asked (other than own)",
            "asked other, read as own", "moved from Auto (cm)"]
    lines = ["| " + " | ".join(head) + " |", "|---:|---|---:|" + "---:|" * (len(head) - 3)]
    for n, e in res["lengths"].items():
        for name in GROUP_ORDER:
            g = e["groups"].get(name)
            if g is None:
                continue
            moved = "–" if g["moved_cm"] is None else f"{g['moved_cm']:.1f}"
            lines.append(f"| {n} | {name} | {g['gaps']} | {pct(g['capture'])} | {pct(g['auto'])} | "
                         f"{pct(g['asked'])} | {pct(g['asked_other'])} | {pct(g['as_own'])} | {moved} |")
    return "\n".join(lines)


def quality_table(res: dict) -> str:
    """L2P and L2Q against the capture with the take's own style asked and with Auto; foot skate and AJU of the
    capture, Auto and the other asked styles."""
    f = lambda v, d=3: "–" if v is None else f"{v:.{d}f}"  # noqa: E731
    motion = all("foot_skate" in g for e in res["lengths"].values() for g in e["groups"].values())
    head = "| N | group | L2P own style | L2P Auto | L2Q own style | L2Q Auto |"
    lines = [head + (" foot skate capture / Auto / other styles (cm/frame) | AJU capture / Auto / other styles "
                     "(deg/s) |" if motion else ""),
             "|---:|---|---:|---:|---:|---:|" + ("---:|---:|" if motion else "")]
    for n, e in res["lengths"].items():
        for name in GROUP_ORDER:
            g = e["groups"].get(name)
            if g is None:
                continue
            row = (f"| {n} | {name} | {f(g['l2p']['own'])} | {f(g['l2p']['auto'])} | {f(g['l2q']['own'])} | "
                   f"{f(g['l2q']['auto'])} |")
            if motion:
                row += (" " + " / ".join(f(g["foot_skate"][k], 2) for k in ("capture", "auto", "asked_other")) +
                        " | " + " / ".join(f(g["aju"][k], 1) for k in ("capture", "auto", "asked_other")) + " |")
            lines.append(row)
    return "\n".join(lines)


def one_step_table(r: dict) -> str:
    """Next-pose error and how far the output moves from the own-style output, per band of frames to the target."""
    names = [k for k in next(iter(r["bands"].values())) if k != "samples"]
    lines = ["| frames to target | samples | " + " | ".join(f"error (cm), {n}" for n in names) + " | " +
             " | ".join(f"moved (cm), {n}" for n in names[1:]) + " |",
             "|---|---:|" + "---:|" * (2 * len(names) - 1)]
    for band, e in r["bands"].items():
        lines.append(f"| {band} | {e['samples']} | " + " | ".join(f"{e[n]['error']:.2f}" for n in names) + " | " +
                     " | ".join(f"{e[n]['moved']:.3f}" for n in names[1:]) + " |")
    return "\n".join(lines)


def parts_table(res: dict) -> str:
    """Asked-other accuracy of 32-frame windows at the start, middle and end of the generated frames."""
    lines = ["| N | group | start | middle | end |", "|---:|---|---:|---:|---:|"]
    for n, e in res["lengths"].items():
        for name in GROUP_ORDER:
            g = e["groups"].get(name)
            if g is None or "asked_by_part" not in g:
                continue
            p = g["asked_by_part"]
            lines.append(f"| {n} | {name} | {pct(p['start'])} | {pct(p['middle'])} | {pct(p['end'])} |")
    return "\n".join(lines)


def confusion_table(m: list[list[int]], styles: list[str]) -> str:
    """Rows: true (or asked) style; columns: recognised; cells: share of the row (%), n per row."""
    short = [s[:6] for s in styles]
    lines = ["| true \\ recognised | " + " | ".join(short) + " | n |", "|---|" + "---:|" * (len(styles) + 1)]
    for s, row in zip(styles, m, strict=False):
        total = sum(row)
        if not total:
            continue
        cells = [("**" + f"{100 * c / total:.0f}" + "**") if i == styles.index(s) else
                 (f"{100 * c / total:.0f}" if c else "·") for i, c in enumerate(row)]
        lines.append(f"| {s} | " + " | ".join(cells) + f" | {total} |")
    return "\n".join(lines)


def verdict(res: dict) -> str:
    e = res["lengths"].get("60", {}).get("groups", {}).get("dataset-2 locomotion")
    if e is None:
        return ""
    asked_ok, auto_ok = e["asked"] >= TARGETS["asked"], e["auto"] >= TARGETS["auto"]
    return (f"Targets (dataset-2 locomotion, 60 frames): asked style recognised {pct(e['asked'])} "
            f"(target ≥ {pct(TARGETS['asked'])}, chance 14 %): **{'met' if asked_ok else 'not met'}**; "
            f"Auto recognised as the take's own style {pct(e['auto'])} (target ≥ {pct(TARGETS['auto'])}): "
            f"**{'met' if auto_ok else 'not met'}**.")


def run(a) -> dict:
    if a.one_step:
        from model_runtime.session import ModelSession
        r = style.one_step(ModelSession(a.model, threads=a.threads))
        print(one_step_table(r))
        return {"one_step": r}
    folder = validation_folder()
    takes = data.load_takes(folder, names=validation_names())
    labels = style.take_labels(folder, takes)
    model = Inbetweener.load(a.model, threads=a.threads)
    rec = style_recogniser.load(a.recogniser)
    stats = load_norm_stats()
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    t0 = time.monotonic()
    res = {"takes": len(takes), "recogniser": {k: rec.meta.get(k) for k in ("steps", "train_seconds", "seed")},
           "strength": a.strength, "style_gain": a.style_gain, "phase_init": a.phase_init,
           "only_locomotion": a.only_locomotion, "lengths": {}}
    for n in a.lengths:
        print(f"style_report: gaps of {n} frames ...", file=sys.stderr, flush=True)
        options = FillOptions(phase_init=a.phase_init, style_gain=a.style_gain)
        res["lengths"][str(n)] = style.evaluate_length(model, rec, takes, labels, n, stats, a.limit, a.strength,
                                                       options, a.only_locomotion)
        one = {"lengths": {str(n): res["lengths"][str(n)]}}
        print(accuracy_table(one) + "\n\n" + quality_table(one) + "\n", flush=True)
        if "asked_by_part" in next(iter(one["lengths"][str(n)]["groups"].values())):
            print(parts_table(one) + "\n", flush=True)
    res["seconds"] = round(time.monotonic() - t0)
    res["machine"] = (f"{os.cpu_count()} CPU cores, load average {load:.1f} at the start, "
                      f"onnxruntime with {a.threads} threads")
    if not a.no_write and a.strip:
        res["strip"] = strip_figure(model, takes, a.img_dir / "style_strip.png")
    return res


def strip_figure(model, takes, path: Path) -> str:
    """The same keys (a 60-frame gap of a normal walk) filled with three contrasting styles; the caption."""
    t = next((t for t in takes if re.search(STRIP_TAKE, t.name)), None)
    if t is None:
        return ""
    w = data.make_windows([t], 60)
    if not len(w):
        return ""
    i = len(w) // 2
    one = data.Windows(w.n, w.local_rot[i:i + 1], w.hips_pos[i:i + 1], w.floor[i:i + 1], w.take[i:i + 1],
                       w.start[i:i + 1], w.labels[i:i + 1])
    from evaluation.methods import requests_for
    base = requests_for(one, history=False)[0]
    rows = [("capture (normal)", one.local_rot[0], one.hips_pos[0])]
    for s in STRIP_STYLES:
        r, = model.fill([dataclasses.replace(base, style=s)], 30.0)
        lr, hp = one.with_transition(r.local_rot[None], r.hips_pos[None])
        rows.append((s, lr[0], hp[0]))
    take, frame = one.labels[0].rsplit("@", 1)
    k0 = int(frame) + data.START_KEY
    plots.stick_strip(rows, one, 0, path, every=6, title=f"{take}, frames {k0}–{k0 + one.n + 1}, cold start")
    return (f"`{take}`, the keys at frames {k0} and {k0 + one.n + 1} (a 2 s gap), filled cold with the styles "
            f"{', '.join(STRIP_STYLES)}; side view, every 6th frame, keys in black.")


def markdown(res: dict, img_rel: str | None) -> str:
    meta_n = res["lengths"].get("60") or next(iter(res["lengths"].values()))
    doc = ["## Style accuracy", "",
           "<!-- Generated by `python tools/style_report.py`; edit that script (or evaluation/style.py). -->",
           "",
           "Does a style picked in the panel read as that style? A **style recogniser** "
           "(`training/style_recogniser.py`, trained by `python -m training.train_style` on the training split; "
           "a measuring instrument, not part of the extension) says which style a stretch of motion is. Its "
           "input is the motion itself: per frame the joints' root-relative positions and their change per "
           "second in the frame's root; three dilated convolutions, mean and spread over time, one output "
           "layer per dataset part (dataset-2: its 7 styles, chance 14 %; dataset-1: 15). It was trained on "
           "random windows of 1–4 s of the training takes and their mirrors.",
           "",
           f"Gaps: the whole-take gaps below (start keys 3 frames into each validation take, then every 40 "
           f"frames), each filled cold (only the two keys) with the shipped runtime once per style of the "
           f"take's part and once with Auto. The recogniser sees a filled gap **with its two keys**: n + 2 "
           f"frames for n generated ones (62 frames, about 2 s, for n = 60), and the capture's own window of "
           f"the same frames for its *capture* accuracy. Evaluation time: {res['seconds']} s ({res['machine']}).",
           "",
           "- **capture**: the capture's window recognised as the take's style (the instrument's accuracy);",
           "- **Auto as own**: the gap filled with Auto recognised as the take's own style;",
           "- **asked**: a gap filled with style X recognised as X (every style of the part, the take's own "
           "included); **asked (other than own)**: the same over the styles other than the take's own; "
           "**read as own**: how often such a gap is recognised as the take's own style instead;",
           "- **moved from Auto**: mean joint distance of a style's motion from Auto's on the same keys.",
           "",
           verdict(res), "",
           accuracy_table(res), "",
           "Against the capture, asking for the take's own style and asking for Auto (LaFAN1 L2P and L2Q over "
           "the generated frames, each gap canonicalised on its start key):", "",
           quality_table(res), ""]
    if any("asked_by_part" in g for e in res["lengths"].values() for g in e["groups"].values()):
        doc += ["Where in the gap the asked style shows: asked-other accuracy of 32-frame windows at the "
                "start, middle and end of the generated frames (keys left out):", "", parts_table(res), ""]
    for part in ("dataset-2", "dataset-1"):
        c = meta_n["confusion"].get(part)
        if c is None:
            continue
        doc += [f"Confusion of the recogniser on the capture, {part}, gaps of {meta_n['n']} frames "
                "(% of each row; rows: the take's style, columns: recognised):", "",
                confusion_table(c["capture"], c["styles"]), ""]
    c = meta_n["confusion"].get("dataset-2")
    if c is not None:
        doc += [f"What the asked styles read as, dataset-2, gaps of {meta_n['n']} frames (rows: the style "
                "asked for):", "", confusion_table(c["asked"], c["styles"]), ""]
    if img_rel and res.get("strip"):
        doc += ["![styles](" + img_rel + ")", "", res["strip"], ""]
    doc += [DIAGNOSIS, ""]
    return "\n".join(doc)


DIAGNOSIS = "<!-- DIAGNOSIS:START -->\n<!-- DIAGNOSIS:END -->"


def write_section(page: Path, section: str) -> None:
    """Put the section between the STYLE markers of ``page`` (appended if absent); keep its DIAGNOSIS text."""
    text = page.read_text(encoding="utf-8") if page.is_file() else ""
    block = f"{START}\n{section}\n{END}"
    m = re.search(re.escape(START) + r".*?" + re.escape(END), text, re.S)
    if m:
        kept = re.search(r"<!-- DIAGNOSIS:START -->\n.*?<!-- DIAGNOSIS:END -->", m.group(0), re.S)
        if kept:
            block = block.replace(DIAGNOSIS, kept.group(0))
        text = text[:m.start()] + block + text[m.end():]
    else:
        text = text.rstrip("\n") + "\n\n" + block + "\n"
    page.write_text(text, encoding="utf-8")


def build_parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0],
                                 formatter_class=argparse.RawDescriptionHelpFormatter, epilog=__doc__)
    ap.add_argument("--model", type=Path, help="model .onnx (default: the shipped model)")
    ap.add_argument("--recogniser", type=Path, default=style_recogniser.ASSET)
    ap.add_argument("--lengths", type=lambda s: [int(x) for x in s.split(",")], default=list(style.LENGTHS))
    ap.add_argument("--limit", type=int, help="at most this many gaps per length, evenly picked")
    ap.add_argument("--strength", type=float, default=1.0, help="GapRequest.style_strength (0-1)")
    ap.add_argument("--style-gain", type=float, default=FillOptions().style_gain, help="FillOptions.style_gain")
    ap.add_argument("--one-step", action="store_true", help="only the network's one-step use of its style input "
                    "(validation samples from the prepared cache; implies --no-write)")
    ap.add_argument("--only-locomotion", action="store_true", help="dataset-2 locomotion gaps only")
    ap.add_argument("--phase-init", action=argparse.BooleanOptionalAction, default=FillOptions().phase_init,
                    help="FillOptions.phase_init (default: the shipped runtime's, off)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--no-write", action="store_true", help="print the tables only")
    ap.add_argument("--no-strip", dest="strip", action="store_false", help="do not draw the picture")
    ap.add_argument("--json", type=Path, default=DOCS / "style_report.json")
    ap.add_argument("--out", type=Path, default=DOCS / "evaluation.md")
    ap.add_argument("--img-dir", type=Path, default=DOCS / "img")
    ap.add_argument("--from-json", action="store_true", help="rebuild the section from --json, run nothing")
    return ap


def main(argv=None) -> int:
    a = build_parser().parse_args(argv)
    if a.from_json:
        res = json.loads(a.json.read_text(encoding="utf-8"))
    else:
        try:
            res = run(a)
        except (data.DataError, FileNotFoundError, ValueError) as e:
            raise SystemExit(f"style_report: {e}") from None
        if a.one_step:
            return 0
        print(verdict(res))
        if a.no_write:
            return 0
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps(res, indent=1) + "\n", encoding="utf-8")
    img = a.img_dir / "style_strip.png"
    rel = os.path.relpath(img, a.out.parent).replace(os.sep, "/") if img.is_file() else None
    write_section(a.out, markdown(res, rel))
    print(f"style_report: wrote {a.out.name} ({res['seconds']} s of evaluation)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
