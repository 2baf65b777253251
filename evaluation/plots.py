"""Figures of the evaluation report (matplotlib, headless): metric curves and a stick-figure strip."""
from __future__ import annotations

import os

import numpy as np

from model_runtime import quat
from model_runtime.skeleton import SKELETON

from .data import START_KEY, Windows

# (label, mode, method, colour, line style)
LINES = (
    ("model", "history", "model", "tab:blue", "-"),
    ("model, cold start", "cold_start", "model", "tab:blue", "--"),
    ("no bi-directional control", "history", "model_no_bidir", "tab:orange", "-"),
    ("no bi-directional, cold", "cold_start", "model_no_bidir", "tab:orange", "--"),
    ("no phases", "history", "model_no_phase", "tab:green", "-"),
    ("no phases, cold", "cold_start", "model_no_phase", "tab:green", "--"),
    ("pure rollout (no landing, no IK)", "history", "model_pure", "tab:red", "-"),
    ("pure rollout, cold", "cold_start", "model_pure", "tab:red", "--"),
    ("interpolation", "history", "interp", "tab:gray", "-"),
    ("Bezier ease", "history", "bezier", "tab:purple", "-."),
)
TITLES = {
    "L2P": "L2P (normalised positions)", "L2Q": "L2Q (global quaternions)", "NPSS": "NPSS",
    "foot_skate": "foot skate (cm/frame)", "aju": "angular joint updates (deg/s)",
    "end_pos_cm": "last-frame position error (cm)", "end_rot_deg": "last-frame rotation error (deg)",
}


def _pyplot():
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def series(results: dict, mode: str, method: str, metric: str):
    """(lengths, values) of one line; missing entries are skipped."""
    xs, ys = [], []
    for n, entry in results.get(mode, {}).get("lengths", {}).items():
        source = entry.get("ground_truth", {}) if method == "ground_truth" else entry.get(method)
        if source and metric in source:
            xs.append(int(n))
            ys.append(source[metric])
    return xs, ys


def metric_curves(results: dict, path: str | os.PathLike, metrics, trained_max: int | None = 60) -> None:
    """One panel per metric: value against transition length for every method line present.

    results: {"history": evaluation dict, "cold_start": evaluation dict}.
    """
    plt = _pyplot()
    cols = 2
    rows = (len(metrics) + cols - 1) // cols
    fig, axes = plt.subplots(rows, cols, figsize=(11, 3.2 * rows), squeeze=False)
    for ax, metric in zip(axes.ravel(), metrics, strict=False):
        for label, mode, method, colour, style in LINES:
            xs, ys = series(results, mode, method, metric)
            if xs:
                ax.plot(xs, ys, style, color=colour, marker="o", ms=3, lw=1.4, label=label)
        xs, ys = series(results, "history", "ground_truth", metric)
        if xs:
            ax.plot(xs, ys, ":", color="black", lw=1.2, label="ground truth")
        if trained_max:
            ax.axvline(trained_max, color="0.8", lw=0.8, zorder=0)
        ax.set_title(TITLES.get(metric, metric), fontsize=10)
        ax.set_xlabel("transition length (frames at 30 fps)", fontsize=8)
        ax.tick_params(labelsize=8)
        ax.grid(alpha=0.3)
    for ax in axes.ravel()[len(metrics):]:
        ax.axis("off")
    legend = {}
    for ax in axes.ravel():
        for h, label in zip(*ax.get_legend_handles_labels(), strict=False):
            legend.setdefault(label, h)
    fig.legend(list(legend.values()), list(legend), loc="lower center", ncol=5, fontsize=8, frameon=False)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    fig.savefig(path, dpi=110)
    plt.close(fig)


def side_view(local_rot: np.ndarray, hips_pos: np.ndarray, yaw: np.ndarray, shift: np.ndarray) -> np.ndarray:
    """(F, J, 2) side-view coordinates (forward, up) in metres: world positions with ``shift`` removed
    and rotated by the inverse of ``yaw`` (4,), so the character at the start key faces +X."""
    pos, _ = quat.fk(local_rot, hips_pos, SKELETON.offsets, SKELETON.parents)
    pos = quat.rotate(quat.conj(yaw), pos - shift)
    return pos[..., [0, 1]]


def stick_strip(rows: list[tuple[str, np.ndarray, np.ndarray]], w: Windows, index: int,
                path: str | os.PathLike, every: int = 6, spread: float = 0.35, title: str = "") -> None:
    """One row of stick figures per motion, side view, poses every ``every`` frames from the start key
    to the target key (keys in black, generated frames coloured by time). Each drawn pose is shifted
    ``spread`` metres further along than the previous one so the figures do not overlap (the same
    shift in every row, so the rows stay comparable).

    rows: (label, local_rot (T, J, 4), hips_pos (T, 3)) full windows; w, index: the window they fill.
    """
    from .metrics import canonicalize_window

    plt = _pyplot()
    can = canonicalize_window(w.local_rot[index], w.hips_pos[index], pivot=START_KEY)
    frames = list(range(START_KEY, w.target + 1, every))
    if frames[-1] != w.target:
        frames.append(w.target)
    shift = spread * np.arange(len(frames))[:, None]
    views = [side_view(lr, hp, can.yaw, can.shift)[frames] for _, lr, hp in rows]
    for v in views:
        v[..., 0] += shift
    x0 = min(v[..., 0].min() for v in views) - 0.2
    x1 = max(v[..., 0].max() for v in views) + 0.2
    width = min(max(1.25 * (x1 - x0) + 1.0, 6.0), 18.0)   # about 2 m of height per 2.5 inch row, equal aspect
    fig, axes = plt.subplots(len(rows), 1, figsize=(width, 2.6 * len(rows) + 0.5), sharex=True, squeeze=False)
    cmap = plt.get_cmap("viridis")
    for ax, (label, _, _), v in zip(axes[:, 0], rows, views, strict=False):
        for k, f in enumerate(frames):
            key = f in (START_KEY, w.target)
            colour = "black" if key else cmap((f - START_KEY) / (w.target - START_KEY))
            for j, p in enumerate(SKELETON.parents):
                if p >= 0:
                    ax.plot(v[k, [p, j], 0], v[k, [p, j], 1], color=colour, lw=1.8 if key else 1.3)
        ax.axhline(float(w.floor[index]), color="0.6", lw=0.8)
        ax.set_xlim(x0, x1)
        ax.set_ylim(-0.05, 1.85)
        ax.set_aspect("equal")
        ax.set_ylabel(label, fontsize=9)
        ax.set_xticks([])
        ax.tick_params(labelsize=7)
    axes[-1, 0].set_xlabel(f"side view; poses every {every} frames, each drawn {spread:g} m further right",
                           fontsize=8)
    if title:
        axes[0, 0].set_title(title, fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
