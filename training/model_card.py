"""Write ``MODEL_CARD.md`` beside an exported model from the metadata stored in it.

    python -m training.model_card [--model phasebetween_addon/models/phasebetween.onnx]
"""
from __future__ import annotations

import argparse
import json
import pathlib

from model_runtime import contract
from training.export_onnx import SHIPPED


def _table(metrics: dict) -> list[str]:
    rows = []
    for mode, by_len in sorted(metrics.items()):
        if not isinstance(by_len, dict):
            continue
        rows.append(f"\n**{mode}**\n")
        rows.append("| frames | method | L2P | L2Q | NPSS | foot skate (cm/frame) |")
        rows.append("|---|---|---|---|---|---|")
        for n, methods in sorted(by_len.items(), key=lambda kv: int(kv[0]) if str(kv[0]).isdigit() else 0):
            if not isinstance(methods, dict):
                continue
            for meth, m in methods.items():
                if isinstance(m, dict) and "L2P" in m:
                    rows.append(f"| {n} | {meth} | {m['L2P']:.3f} | {m['L2Q']:.3f} | {m['NPSS']:.4f} | "
                                f"{m.get('foot_skate', float('nan')):.3f} |")
    return rows


def _runs(info: dict) -> list[dict]:
    """The model's run and the runs it was fine-tuned from (nested ``base_model``), the base run first."""
    chain, run = [], info
    while run:
        chain.append(run)
        run = run.get("base_model")
    return chain[::-1]


def _fine_tuning_lines(chain: list[dict]) -> list[str]:
    """How the weights got here (``_runs``' chain): the base run, then each fine-tuning with what its samples
    draw differently."""
    if len(chain) < 2:
        return []
    base = chain[0]
    bargs = ((base.get("training_config") or {}).get("args") or {})
    total = sum(r.get("epochs") or 0 for r in chain)
    stages = []
    for run in chain[1:]:
        cfg = run.get("training_config") or {}
        args, scfg = cfg.get("args") or {}, cfg.get("samples") or {}
        text = (f"{run.get('epochs')} epochs x {args.get('samples')} samples (lr {args.get('lr')}, cosine) drawing the "
                "phases as the runtime has them: every phase key zero at a gap's first step "
                f"({100 * scfg.get('fresh_share', 0):.0f} % of cold starts), and "
                f"{100 * scfg.get('phaseless_history', 0):.0f} % of the samples with history without phases before "
                "the key")
        if scfg.get("long_share", 0) > 0:
            text += (f"; {100 * scfg['long_share']:.0f} % of the samples with target offsets up to "
                     f"{scfg.get('long_target')} frames (longer gaps), the rest up to 60")
        stages.append(text)
    return [f"- Fine-tuned from a base run of {base.get('epochs')} epochs x {bargs.get('samples')} samples "
            f"(lr {bargs.get('lr')}, cosine), {total} epochs in all, in "
            f"{'one stage' if len(stages) == 1 else f'{len(stages)} stages'}: "
            + "; then ".join(stages) + "."]


def write_card(model: pathlib.Path) -> pathlib.Path:
    import onnx
    m = onnx.load(str(model), load_external_data=False)
    meta = {p.key: p.value for p in m.metadata_props}
    info = json.loads(meta[contract.KEY_INFO])
    styles = json.loads(meta[contract.KEY_STYLES])
    cfg = info["training_config"]
    hist = info.get("history", {})
    lines = [
        f"# Model card: {info['name']}",
        "",
        f"File: `{model.name}` ({model.stat().st_size / 1e6:.1f} MB, "
        f"{'int8' if info.get('precision') else 'fp32'} ONNX, opset 17). "
        f"Feature fingerprint `{meta[contract.KEY_FINGERPRINT]}`."
        + (f" Quantized from the float32 training export (`float32/{info['quantized_from']}`): "
           f"{info['precision']} (`training/quantize.py`; its quality gate: docs/evaluation.md §int8 model)."
           if info.get("precision") else ""),
        "",
        "## Licence",
        "",
        f"**{info['licence']}** The model weights are a derivative of the dataset and may only be used "
        "non-commercially, with credit to Bandai Namco Research Inc. (The add-on's code is GPL-3.0-or-later.)",
        "",
        "## What it is",
        "",
        "A phase-manifold mixture-of-experts in-betweener after Starke et al., \"Motion In-Betweening with "
        "Phase Manifolds\" (SCA 2023), with the adapted features of docs/features.md §Adaptations to hand-made keys "
        "(target pose without "
        "velocities, one style vector with Auto, cold-start training samples). It predicts the next frame "
        "at 30 Hz from the current pose, the target key, a root trajectory and phase features, and runs "
        "autoregressively inside the add-on through onnxruntime.",
        "",
        f"- Parameters: {info['parameters']:,}; experts {cfg['moe']['experts']}, hidden {cfg['moe']['hidden']}, "
        f"gating hidden {cfg['moe']['gating_hidden']}; input {cfg['moe']['n_in']}, output {cfg['moe']['n_out']}.",
        f"- Frame rate {info['fps']} Hz; trained on target offsets 1-{info['trained_max_gap_frames']} frames; "
        f"the add-on accepts gaps up to {info['max_gap_s']} s (longer than trained: quality degrades).",
        f"- Styles: Auto, {', '.join(styles)}.",
        "",
        "## Training data",
        "",
        f"{info['training_data']}. Standard and mirrored takes; 25 % cold-start samples; 30 % style dropout.",
        "",
        "## Training",
        "",
        f"- Epochs {info['epochs']} x {cfg['args']['samples']} samples, batch {cfg['args']['batch']}, "
        f"AdamW lr {cfg['args']['lr']} (cosine), seed {cfg['args']['seed']}.",
    ]
    chain = _runs(info)
    base = chain[0] if len(chain) > 1 else None      # the base run, for its losses
    lines += _fine_tuning_lines(chain)
    stages = json.loads(meta.get(contract.KEY_RECIPE, "[]"))
    if stages:
        named = [f"`training/recipes/{s['stage']}.toml`" if s.get("stage") else "settings of its own" for s in stages]
        lines.append(f"- Recipe: {', then '.join(named)} (the settings are in its `{contract.KEY_RECIPE}` metadata).")
    if hist.get("val"):
        lines.append(f"- Final normalised MSE: train {hist['train'][-1]:.4f} (with dropout), validation "
                     f"{hist['val'][-1]:.4f}, validation cold start {hist['val_cold'][-1]:.4f}.")
        bh = (base or {}).get("history") or {}
        if bh.get("val"):
            lines.append(f"  (Its validation samples zero the phases as the runtime does, so these are not comparable "
                         f"with the base run's {bh['val'][-1]:.4f} and {bh['val_cold'][-1]:.4f}.)")
    lines += ["", "## Validation metrics", ""]
    vm = info.get("validation_metrics") or {}
    lines += _table(vm) if vm else ["Not recorded in this file; see docs/evaluation.md."]
    lines += ["", "## Limitations", "",
              "- One actor set, mostly locomotion and gestures (walks, runs, turns, waves, bows, kicks, dances); "
              "motions far from these (crawling, jumping, sitting) are out of distribution.",
              "- The model sees the canonical 21-joint skeleton; other rigs are retargeted (fingers, twist bones "
              "and props keep their own keys).", ""]
    out = model.parent / "MODEL_CARD.md"
    out.write_text("\n".join(lines))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", type=pathlib.Path, default=SHIPPED)
    print(write_card(ap.parse_args(argv).model))


if __name__ == "__main__":
    main()
