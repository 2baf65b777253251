"""Style accuracy of the in-betweener, measured by the style recogniser (``training/style_recogniser.py``).

The gaps are the whole-take gaps of :mod:`.gaps` (start keys 3 frames into each validation take, then
every 40 frames; the keys are the capture's poses). Each gap is filled cold (only the two keys, the
shipped runtime: landing, foot IK) once per style of the take's dataset part and once with Auto. The
recogniser sees the filled gap *with its two keys*: a window of n + 2 frames (n generated) -- for
n = 60 the 2 s the recogniser is rated on -- exactly as it sees the capture's own window of the same
frames (its ``capture`` accuracy). Its verdict is taken among the part's styles (dataset-2: 7, chance
14 %; dataset-1: 15).

Per length and group (dataset-2 locomotion / gestures / all, dataset-1): ``capture`` (the capture's
window recognised as the take's style), ``auto`` (Auto recognised as the take's style), ``asked``
(each asked style recognised as itself), ``asked_other`` (the same over the styles other than the
take's own), ``as_own`` (an asked other style recognised as the take's own instead), ``moved_cm``
(mean joint distance of an asked style's motion from Auto's, frames inside the gap), ``l2p`` and
``l2q`` ({"own": the take's own style asked, "auto": Auto}: LaFAN1 L2P / L2Q against the capture over
the generated frames, each gap canonicalised on its start key), ``foot_skate`` (cm/frame) and ``aju``
(deg/s) as in docs/evaluation.md §How it is measured, over each window with its keys ({"capture",
"auto", "asked_other"}), and for gaps of 60 frames and more
``asked_by_part`` (asked-other accuracy of 32-frame windows at the start, middle and end of the
generated frames, without the keys).
"""
from __future__ import annotations

import dataclasses
import json
import re
import time
from pathlib import Path

import numpy as np

from model_runtime import quat
from model_runtime.skeleton import FPS, SKELETON, TOE_JOINTS
from model_runtime.styles import AUTO, canonical_style
from model_runtime.types import FillOptions
from training.data_access import take_label

from . import metrics
from .gaps import Gaps, content_label, cut_gaps
from .methods import requests_for

SECTION_START, SECTION_END = "<!-- STYLE:START -->", "<!-- STYLE:END -->"
"""Markers of the "Style accuracy" section in docs/evaluation.md (tools/style_report.py writes it,
tools/eval_report.py keeps it)."""
LENGTHS = (30, 60, 120)
PART_WINDOW = 32
"""Frames of the sub-windows of ``asked_by_part`` (the recogniser's shortest training window)."""
CHUNK = 1024


def style_label(bvh_path: str | Path) -> str:
    """The take's style label from its sibling ``.json`` and ``cfg/style_label.txt``, canonical
    (``model_runtime.styles.canonical_style``); '' if there is none."""
    label = take_label(bvh_path, "style")
    return canonical_style(label) if label else ""


def kept_section(page: str | Path) -> str | None:
    """The style section of an existing page, markers included (None if it has none)."""
    page = Path(page)
    if not page.is_file():
        return None
    m = re.search(re.escape(SECTION_START) + r".*?" + re.escape(SECTION_END), page.read_text(encoding="utf-8"), re.S)
    return m.group(0) if m else None


@dataclasses.dataclass(frozen=True)
class TakeLabel:
    part: str        # dataset part (the take's folder), a key of PARTS
    style: str       # canonical style
    content: str     # content label


def take_labels(folder: str | Path, takes) -> list[TakeLabel]:
    """Part, style and content of each take of ``evaluation.data.load_takes(folder)``."""
    folder = Path(folder)
    out = []
    for t in takes:
        stem = folder / t.name
        path = next((p for p in (stem.with_suffix(".bvh"), stem.with_suffix(".BVH")) if p.is_file()), stem)
        out.append(TakeLabel(Path(t.name).parent.name, style_label(path), content_label(path)))
    return out


def group_of(label: TakeLabel, locomotion: set[str]) -> str:
    if label.part == "dataset-2":
        return "dataset-2 locomotion" if label.content in locomotion else "dataset-2 gestures"
    return label.part


def _with_keys(g: Gaps, idx: np.ndarray, rot: np.ndarray, hips: np.ndarray):
    """Generated frames (B, n, J, 4)/(B, n, 3) of gaps ``idx`` -> windows (B, n + 2, ...) with both keys."""
    q, p = g.local_rot[idx].copy(), g.hips_pos[idx].copy()
    q[:, g.transition], p[:, g.transition] = rot, hips
    return q, p


def _world(q, p):
    return quat.fk(q, p, SKELETON.offsets, SKELETON.parents)[0]


def fill_styles(model, g: Gaps, jobs: list[tuple[int, str]], strength: float, options: FillOptions):
    """Fill gap ``i`` with style ``s`` for each job (i, s) -> rot (B, n, J, 4), hips (B, n, 3)."""
    base = requests_for(g, history=False)
    reqs = [dataclasses.replace(base[i], style=s, style_strength=strength) for i, s in jobs]
    rot, hips = [], []
    for c0 in range(0, len(reqs), CHUNK):
        for r in model.fill(reqs[c0:c0 + CHUNK], FPS, options=options):
            rot.append(r.local_rot)
            hips.append(r.hips_pos)
    return np.stack(rot), np.stack(hips)


def evaluate_length(model, rec, takes, labels: list[TakeLabel], n: int, stats: metrics.NormStats,
                    limit: int | None = None, strength: float = 1.0, options: FillOptions | None = None,
                    only_locomotion: bool = False) -> dict:
    """Every number of the module docstring for gaps of ``n`` generated frames (JSON-ready);
    ``only_locomotion``: dataset-2 locomotion takes only."""
    from training.style_recogniser import LOCOMOTION, PARTS
    options = options or FillOptions()
    keep = [i for i, lab in enumerate(labels) if lab.part in PARTS and lab.style in PARTS[lab.part]
            and (not only_locomotion or group_of(lab, LOCOMOTION) == "dataset-2 locomotion")]
    g = cut_gaps([takes[i] for i in keep], n, limit=limit)
    glabels = [labels[keep[t]] for t in g.take]
    groups = [group_of(lab, LOCOMOTION) for lab in glabels]
    own = np.array([PARTS[lab.part].index(lab.style) for lab in glabels], dtype=int)
    jobs = [(i, s) for i, lab in enumerate(glabels) for s in (AUTO,) + PARTS[lab.part]]
    t0 = time.monotonic()
    rot, hips = fill_styles(model, g, jobs, strength, options)
    fill_s = time.monotonic() - t0
    gi = np.array([i for i, _ in jobs], dtype=int)
    asked = np.array([-1 if s == AUTO else PARTS[glabels[i].part].index(s) for i, s in jobs], dtype=int)
    wq, wp = _with_keys(g, gi, rot, hips)
    pred = np.full(len(jobs), -1)
    cap = np.full(len(g), -1)
    by_part: dict[str, np.ndarray] = {}
    sub = {}
    for part in PARTS:
        jm = np.array([glabels[i].part == part for i in gi], dtype=bool)
        gm = np.array([lab.part == part for lab in glabels], dtype=bool)
        if not gm.any():
            continue
        pred[jm] = rec.predict(wq[jm], wp[jm], part)
        cap[gm] = rec.predict(g.local_rot[gm], g.hips_pos[gm], part)
        by_part[part] = jm
        if n >= 2 * PART_WINDOW - 4:
            starts = {"start": 1, "middle": 1 + (n - PART_WINDOW) // 2, "end": n + 1 - PART_WINDOW}
            for where, s0 in starts.items():
                sub.setdefault(where, np.full(len(jobs), -1))[jm] = rec.predict(
                    wq[jm, s0:s0 + PART_WINDOW], wp[jm, s0:s0 + PART_WINDOW], part)
    floor = np.array([float(np.min(_world(g.local_rot[i], g.hips_pos[i])[:, list(TOE_JOINTS), 1]))
                      for i in range(len(g))])
    skate = np.array([metrics.foot_skate(_world(wq[k], wp[k]), FPS, ground=floor[gi[k]]) for k in range(len(jobs))])
    aju = np.array([metrics.angular_joint_updates(wq[k], FPS) for k in range(len(jobs))])
    cap_skate = np.array([metrics.foot_skate(_world(g.local_rot[i], g.hips_pos[i]), FPS, ground=floor[i])
                          for i in range(len(g))])
    cap_aju = np.array([metrics.angular_joint_updates(g.local_rot[i], FPS) for i in range(len(g))])
    auto_idx = {i: k for k, (i, s) in enumerate(jobs) if s == AUTO}
    moved = np.array([np.nan if s == AUTO else float(np.mean(np.linalg.norm(
        _world(rot[k], hips[k]) - _world(rot[auto_idx[i]], hips[auto_idx[i]]), axis=-1)))
        for k, (i, s) in enumerate(jobs)])
    out_groups = {}
    names = sorted(set(groups)) + (["dataset-2"] if any(gr.startswith("dataset-2") for gr in groups) else [])
    for name in names:
        gmask = np.array([gr == name or (name == "dataset-2" and gr.startswith("dataset-2")) for gr in groups])
        jmask = gmask[gi]
        is_auto, other = jmask & (asked < 0), jmask & (asked >= 0) & (asked != own[gi])
        ask = jmask & (asked >= 0)
        e = {"gaps": int(gmask.sum()),
             "capture": _rate(cap[gmask] == own[gmask]),
             "auto": _rate(pred[is_auto] == own[gi][is_auto]),
             "asked": _rate(pred[ask] == asked[ask]),
             "asked_other": _rate(pred[other] == asked[other]),
             "as_own": _rate(pred[other] == own[gi][other]),
             "moved_cm": None if not ask.any() else 100.0 * float(np.mean(moved[ask]))}
        own_ask = jmask & (asked == own[gi])
        lafan = {k: _lafan(g, gi[m], wq[m], wp[m], stats) for k, m in (("own", own_ask), ("auto", is_auto))}
        for metric in ("l2p", "l2q"):
            e[metric] = {k: v[metric] for k, v in lafan.items()}
        for metric, values, cap_values in (("foot_skate", skate, cap_skate), ("aju", aju, cap_aju)):
            e[metric] = {"capture": float(np.mean(cap_values[gmask])), "auto": float(np.mean(values[is_auto])),
                         "asked_other": None if not other.any() else float(np.mean(values[other]))}
        if sub:
            e["asked_by_part"] = {w: _rate(v[other] == asked[other]) for w, v in sub.items()}
        out_groups[name] = e
    confusion = {}
    for part, jm in by_part.items():
        S = len(PARTS[part])
        gm = np.array([lab.part == part for lab in glabels], dtype=bool)
        confusion[part] = {"styles": list(PARTS[part]),
                           "capture": _matrix(own[gm], cap[gm], S),
                           "asked": _matrix(asked[jm & (asked >= 0)], pred[jm & (asked >= 0)], S),
                           "auto": _matrix(own[gi][jm & (asked < 0)], pred[jm & (asked < 0)], S)}
    return {"n": n, "gaps": len(g), "fills": len(jobs), "fill_seconds": round(fill_s, 1),
            "strength": strength, "style_gain": options.style_gain, "groups": out_groups, "confusion": confusion}


def _lafan(g: Gaps, idx: np.ndarray, wq: np.ndarray, wp: np.ndarray, stats) -> dict:
    """LaFAN1 L2P and L2Q of filled windows (B, n + 2, J, 4)/(B, n + 2, 3) of gaps ``idx`` against the capture,
    over the generated frames, each window canonicalised on its start key."""
    if not len(idx):
        return {"l2p": None, "l2q": None}
    gt = metrics.canonicalize_window(g.local_rot[idx], g.hips_pos[idx], pivot=0)
    pr = metrics.canonicalize_window(wq, wp, like=gt)
    t = g.transition
    return {"l2p": metrics.l2p(pr.world_pos[:, t], gt.world_pos[:, t], stats),
            "l2q": metrics.l2q(pr.world_rot[:, t], gt.world_rot[:, t])}


def _rate(hits: np.ndarray) -> float | None:
    return float(np.mean(hits)) if len(hits) else None


def _matrix(truth: np.ndarray, pred: np.ndarray, S: int) -> list[list[int]]:
    """Counts [true][recognised] (S, S)."""
    m = np.zeros((S, S), dtype=int)
    np.add.at(m, (truth, pred), 1)
    return m.tolist()


# ---------------------------------------------------------------- does the network use its style input?
ONE_STEP_BANDS = ((1, 20), (21, 40), (41, 60))
"""Frames to the target key of the one-step samples, reported per band."""


def one_step(session, n: int = 12000, seed: int = 0, factors=(1.0, 2.0, 4.0)) -> dict:
    """How much the network's next-pose output depends on its style input, on ``n`` samples of the validation
    split's dataset-2 locomotion drawn as in the fine-tuning run (``training.samples``; 25 % cold, a quarter of
    those at a gap's first step, 20 % of the rest without phases before the key; the take's own style).

    Per band of frames to the target: the next pose's mean joint position error (cm; the root-space joint
    positions of the output against the capture's) with the take's own style, with Auto, and with another
    dataset-2 style scaled by each factor; and how far each moves those positions from the own-style output (cm).
    session: a :class:`model_runtime.session.ModelSession`. Needs the prepared takes and their PAE phases
    (``.cache/``, training/README.md)."""
    from model_runtime import features as F
    from training.common import prepared_dir, validation_names
    from training.prepare import load_prepared
    from training.samples import SampleBank, SampleConfig
    from training.style_recogniser import LOCOMOTION

    names = sorted(v for v in validation_names() if v.startswith("dataset-2_") and v.split("_")[1] in LOCOMOTION)
    takes = load_prepared(prepared_dir(), names)
    pae = Path(__file__).resolve().parents[1] / "training" / "assets" / "pae.npz"
    with np.load(pae) as z:
        pdir = Path(__file__).resolve().parents[1] / ".cache" / "phases" / json.loads(str(z["__meta__"]))["run_id"]
    phases = []
    for t in takes:
        with np.load(pdir / f"{t['name']}.npz") as z:
            phases.append({k: z[k] for k in z.files})
    bank = SampleBank(takes, phases)
    cfg = SampleConfig(style_dropout=0.0, cold_share=0.25, fresh_share=0.25, phaseless_history=0.2)
    rng = np.random.default_rng(seed)
    seq, i, k, age, drop, phase_age = bank.draw(rng, n, cfg)
    X, Y = bank.build(seq, i, k, age, drop, phase_age, cfg=cfg)
    st = F.INPUT.slice("style")
    own = np.argmax(X[:, st], axis=1)
    other = (own + rng.integers(1, 7, len(own))) % 7

    def run(x):
        return np.concatenate([session.run(x[c:c + 2000]) for c in range(0, len(x), 2000)])

    variants = {"own": X}
    auto = X.copy()
    auto[:, st] = 0.0
    variants["auto"] = auto
    for f in factors:
        x = auto.copy()
        x[np.arange(len(x)), st.start + other] = f
        variants[f"other x{f:g}"] = x
    out = {name: run(x) for name, x in variants.items()}
    pose = F.OUTPUT.slice("pose.ego.pos")
    cm = lambda a, b: float(100.0 * np.mean(np.linalg.norm((a - b).reshape(len(a), -1, 3), axis=-1)))  # noqa: E731
    res = {"samples": n, "bands": {}}
    for lo, hi in ONE_STEP_BANDS:
        m = (k >= lo) & (k <= hi)
        err = lambda a, m=m: cm(a[m][:, pose], Y[m][:, pose])  # noqa: E731
        moved = lambda a, m=m: cm(a[m][:, pose], out["own"][m][:, pose])  # noqa: E731
        res["bands"][f"{lo}-{hi}"] = {"samples": int(m.sum()),
                                      **{name: {"error": err(o), "moved": moved(o)} for name, o in out.items()}}
    return res
