"""The ONNX model contract: metadata keys, and the check of a model's metadata against this code.

A model carries (all strings) ``phasebetween.fingerprint`` = features.fingerprint(),
``phasebetween.contract`` = json of features.contract(), ``phasebetween.styles`` (json list)
and ``phasebetween.info`` (json dict with at least name, licence, fps, max_gap_s, ...); exported models
also carry ``phasebetween.weights_sha256`` (see :mod:`.integrity`), checked on load, and
``phasebetween.recipe`` (json list of the training stages the weights went through, each
{"stage": recipe file name or null, "config": settings}; training/recipe.py), which the runtime ignores.
Input ``X`` (batch, INPUT.size) float32; outputs ``Y`` (batch, OUTPUT.size), ``G`` (batch, experts).
"""
from __future__ import annotations

import json

from . import features
from .errors import ModelError
from .layout import diff

KEY_FINGERPRINT = "phasebetween.fingerprint"
KEY_CONTRACT = "phasebetween.contract"
KEY_STYLES = "phasebetween.styles"
KEY_INFO = "phasebetween.info"
KEY_RECIPE = "phasebetween.recipe"
INPUT_NAME = "X"
OUTPUT_NAME = "Y"
GATING_NAME = "G"
REQUIRED_INFO = ("name", "licence", "fps", "max_gap_s")


def metadata_for_export(info: dict, recipe: list[dict] | None = None) -> dict[str, str]:
    """The metadata_props an exporter writes (info must hold at least REQUIRED_INFO; the recipe when known)."""
    missing = [k for k in REQUIRED_INFO if k not in info]
    if missing:
        raise ValueError(f"model info lacks {missing}")
    c = features.contract()
    meta = {
        KEY_FINGERPRINT: features.fingerprint(),
        KEY_CONTRACT: json.dumps(c, sort_keys=True),
        KEY_STYLES: json.dumps(c["styles"]),
        KEY_INFO: json.dumps(info, sort_keys=True),
    }
    if recipe:
        meta[KEY_RECIPE] = json.dumps(recipe, sort_keys=True)
    return meta


def _loads(meta: dict, key: str, where: str):
    if key not in meta:
        raise ModelError(f"{where} has no '{key}' metadata: it was not exported by PhaseBetween's exporter. "
                         "Use a model made by `training` for this version of the add-on.")
    try:
        return json.loads(meta[key])
    except ValueError as e:
        raise ModelError(f"{where}: metadata '{key}' is not valid JSON ({e}); the model file is damaged.") from None


def contract_differences(model: dict, code: dict | None = None) -> list[str]:
    """Human-readable differences between a model's contract dict and this code's (empty: compatible)."""
    code = features.contract() if code is None else code
    out = []
    for key in ("feature_version", "fps", "phase_channels"):
        if model.get(key) != code.get(key):
            out.append(f"{key}: model {model.get(key)!r} vs code {code.get(key)!r}")
    if model.get("skeleton") != code.get("skeleton"):
        ms, cs = model.get("skeleton") or {}, code["skeleton"]
        parts = [k for k in sorted(set(ms) | set(cs)) if ms.get(k) != cs.get(k)]
        out.append(f"skeleton differs in {parts}")
    if model.get("styles") != code.get("styles"):
        out.append(f"styles: model {model.get('styles')} vs code {code.get('styles')}")
    for key in ("input", "output"):
        m = model.get(key)
        if not isinstance(m, dict) or "slots" not in m:
            out.append(f"{key} layout missing in the model")
            continue
        out += [f"{key}: {d}" for d in diff(m, code[key])]
        if m.get("size") != code[key]["size"] and not diff(m, code[key]):
            out.append(f"{key} size: model {m.get('size')} vs code {code[key]['size']}")
    return out


def check_metadata(meta: dict, where: str = "the model") -> dict:
    """Validate a model's metadata_props against this code; returns {"styles", "info", "contract"}.

    Raises ModelError naming the differing slots when the fingerprint does not match.
    """
    fp = meta.get(KEY_FINGERPRINT)
    if fp is None:
        raise ModelError(f"{where} has no '{KEY_FINGERPRINT}' metadata: it was not exported by PhaseBetween's "
                         "exporter. Use a model made by `training` for this version of the add-on.")
    contract = _loads(meta, KEY_CONTRACT, where)
    if fp != features.fingerprint() or features.fingerprint(contract) != features.fingerprint():
        diffs = contract_differences(contract) or [
            "(the fingerprint differs but no slot does: the contract was edited)"]
        raise ModelError(f"{where} was trained for different features than this version of the add-on "
                         f"(model fingerprint {fp}, code {features.fingerprint()}): " + "; ".join(diffs)
                         + ". Install the model that came with this add-on version, or retrain.")
    styles = _loads(meta, KEY_STYLES, where)
    if list(styles) != list(contract["styles"]):
        raise ModelError(f"{where}: '{KEY_STYLES}' {styles} disagrees with its contract {contract['styles']}; "
                         "the model file is inconsistent, re-export it.")
    info = _loads(meta, KEY_INFO, where)
    missing = [k for k in REQUIRED_INFO if k not in info]
    if not isinstance(info, dict) or missing:
        raise ModelError(f"{where}: '{KEY_INFO}' lacks {missing}; re-export the model.")
    return {"styles": tuple(styles), "info": info, "contract": contract}
