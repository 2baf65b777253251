"""The shipped model's training recipe: one TOML file per stage in ``training/recipes/``.

A file holds a training script's settings under its option names (``lr``, ``fresh_share``): the
script's defaults come from its base stage's file, ``python -m training.pipeline`` passes each stage's
file, and every checkpoint records the settings it was trained with (``"recipe"``), so that a
resume with other settings is refused and the exported model's metadata says how it was made.
Settings that only change the speed (``--threads``) or where the output goes (``--run``,
``--stop-after``) are not part of it. Standard library only.
"""
from __future__ import annotations

import pathlib
import tomllib

DIR = pathlib.Path(__file__).resolve().parent / "recipes"

# stage -> (script, the script's option names that make up its recipe); a stage's file holds a subset of them
SCRIPTS = {
    "train_pae": ("epochs", "samples", "batch", "lr", "seed"),
    "train_moe": ("epochs", "samples", "batch", "lr", "wd", "experts", "hidden", "seed", "zero_phase",
                  "fresh_share", "phaseless_history", "init_from", "norm_samples", "val_samples", "long_share",
                  "long_target"),
    "phase_init": ("epochs", "samples", "batch", "lr", "hidden", "seed"),
}
STAGES = {"pae": "train_pae", "moe": "train_moe", "moe_ft": "train_moe", "phase_init": "phase_init"}
"""The stages in training order and the script that runs each; the first stage of a script gives its defaults."""


def path(stage: str) -> pathlib.Path:
    return DIR / f"{stage}.toml"


def load(stage: str) -> dict:
    """The stage's settings in its file's order, then the script's settings it leaves out (None)."""
    with path(stage).open("rb") as f:
        values = tomllib.load(f)
    keys = SCRIPTS[STAGES[stage]]
    unknown = sorted(set(values) - set(keys))
    if unknown:
        raise ValueError(f"{path(stage).name}: {unknown} are not settings of {STAGES[stage]} (it has {list(keys)})")
    return {**values, **{k: None for k in keys if k not in values}}     # in the file's order


def defaults(script: str) -> dict:
    """A script's option defaults: the file of its first stage."""
    return load(next(s for s, sc in STAGES.items() if sc == script))


def config(script: str, args) -> dict:
    """The recipe settings of parsed arguments (paths as strings), as a checkpoint records them."""
    out = {}
    for k in SCRIPTS[script]:
        v = getattr(args, k, None)
        out[k] = str(v) if isinstance(v, pathlib.PurePath) else v
    return out


def stage_of(script: str, cfg: dict) -> str | None:
    """The stage whose file equals ``cfg`` exactly, or None (settings of one's own)."""
    return next((s for s, sc in STAGES.items() if sc == script and load(s) == cfg), None)


def record(script: str, args) -> dict:
    """What a checkpoint stores under ``"recipe"``: {"stage": name or None, "config": settings}."""
    cfg = config(script, args)
    return {"stage": stage_of(script, cfg), "config": cfg}


def stages(checkpoint: dict) -> list[dict]:
    """The recipes a checkpoint's weights went through, its base run's first (empty when none is recorded)."""
    own = [checkpoint["recipe"]] if checkpoint.get("recipe") else []
    return list((checkpoint.get("base_info") or {}).get("recipe") or []) + own


def base_run(checkpoint: dict) -> dict | None:
    """The run a checkpoint's weights were fine-tuned from: its ``base_info`` without the recipes (those are
    :func:`stages`), or None for a run from random weights."""
    base = checkpoint.get("base_info")
    return {k: v for k, v in base.items() if k != "recipe"} if base else None


def differences(recorded: dict, current: dict) -> list[str]:
    """'key: checkpoint X, now Y' for every setting that differs (keys of either side)."""
    return [f"{k}: checkpoint {recorded.get(k)!r}, now {current.get(k)!r}"
            for k in list(recorded) + [k for k in current if k not in recorded] if recorded.get(k) != current.get(k)]


def check_resume(checkpoint: dict, script: str, args, where) -> bool:
    """Refuse (SystemExit naming the keys) to resume a checkpoint with other settings than it was trained with.

    A checkpoint written before recipes were recorded has none: it resumes unchecked (returns False).
    """
    recorded = (checkpoint.get("recipe") or {}).get("config")
    if recorded is None:
        return False
    diffs = differences(recorded, config(script, args))
    if diffs:
        raise SystemExit(f"{where} was trained with other settings than these, so it cannot resume: "
                         + "; ".join(diffs) + ". Rerun with the checkpoint's settings, or train a new run "
                         "(another --run, or remove the checkpoint).")
    return True


def arg_text(value) -> str:
    """A value as a command-line argument: 2.5e-4 rather than 0.00025."""
    if isinstance(value, float) and value and abs(value) < 1e-3:
        for digits in range(17):
            mantissa, exponent = f"{value:.{digits}e}".split("e")
            if float(f"{mantissa}e{exponent}") == value:
                return f"{mantissa}e{int(exponent)}"
    return str(value)


def flags(stage: str, always=("epochs", "samples"), **override) -> list[str]:
    """Command-line options of a stage for its script: ``always`` and every setting that differs from the
    script's defaults, in the file's order (``override`` replaces values; a true boolean is a bare flag)."""
    values = {**load(stage), **override}
    base = defaults(STAGES[stage])
    out = []
    for k, v in values.items():
        if k not in always and v == base[k]:
            continue
        opt = "--" + k.replace("_", "-")
        if isinstance(v, bool):
            out += [opt] if v else []
        elif v is not None:
            out += [opt, arg_text(v)]
    return out
