"""The fill's settings, built one way for the operators and the bake command.

An explicit choice (an operator's Model File, a command-line flag) wins over the armature's own setting
(``Object.phasebetween``) or the add-on preference (model file, threads), which win over the defaults.
"""
from __future__ import annotations

import bpy

from . import pipeline, preferences
from .runtime_bridge import DEFAULT_THREADS


def _first(*values):
    return next((v for v in values if v is not None), None)


def inbetween_settings(obj, context, *, model_path: str | None = None, threads: int | None = None,
                       style: str | None = None, style_strength: float | None = None, tau: float | None = None,
                       path_object: str | None = None, foot_ik: bool | None = None, key_mode: str | None = None,
                       floor_height: float | None = None,
                       frame_range: tuple[float, float] | None = None) -> pipeline.InbetweenSettings:
    """Plain settings for ``pipeline.inbetween``; None (or an empty model path) leaves a value to the object,
    the preferences and the defaults."""
    prefs = preferences.addon_preferences(context)
    pref_model = bpy.path.abspath(prefs.model_path) if prefs is not None and prefs.model_path else None
    props = getattr(obj, "phasebetween", None) if obj is not None else None   # present when registered
    own = {}
    if props is not None:
        own = dict(style=props.style or "AUTO", style_strength=float(props.style_strength), tau=float(props.tau),
                   path_object=props.path.name if props.path else None, foot_ik=bool(props.foot_ik),
                   floor_height=float(props.floor_height) if props.use_floor_height else None,
                   key_mode=props.key_mode, rotation_tolerance_deg=float(props.rotation_tolerance),
                   location_tolerance_m=float(props.location_tolerance))
    chosen = dict(style=style, style_strength=style_strength, tau=tau, path_object=path_object, foot_ik=foot_ik,
                  key_mode=key_mode, floor_height=floor_height)
    for name, value in chosen.items():
        if value is not None:
            own[name] = value
    return pipeline.InbetweenSettings(
        model_path=model_path or pref_model,
        threads=_first(threads, prefs.threads if prefs is not None else None, DEFAULT_THREADS),
        frame_range=frame_range, **own)
