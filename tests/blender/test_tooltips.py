"""Every tooltip of the add-on (operators, their options, settings, preferences, enum items) is one sentence."""
from __future__ import annotations

import re


SENTENCE_BREAK = re.compile(r"[.!?:;]\s+[A-Z]|[.!?]\s*$")


def _tooltips(cls):
    rna = cls.bl_rna
    if getattr(rna, "description", ""):
        yield cls.__name__, rna.description
    for prop in rna.properties:
        if prop.identifier in ("rna_type", "bl_idname") or not prop.description:
            continue
        yield f"{cls.__name__}.{prop.identifier}", prop.description
        if prop.type == "ENUM" and not prop.is_enum_flag:
            for item in prop.enum_items:
                yield f"{cls.__name__}.{prop.identifier}[{item.identifier}]", item.description


def test_tooltips_are_one_sentence(addon):
    from phasebetween_addon import registration

    seen = 0
    for cls in registration.CLASSES:
        for where, text in _tooltips(cls):
            assert not SENTENCE_BREAK.search(text), f"{where}: more than one sentence: {text!r}"
            assert len(text) <= 160, f"{where}: {len(text)} characters"
            seen += 1
    assert seen > 30
