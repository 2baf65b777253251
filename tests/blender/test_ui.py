"""Settings on the armature, the sidebar panel, the Key menus, and the operator using the settings."""
from __future__ import annotations

import types

import bpy
import numpy as np
import pytest

from tests.blender import addon_helpers as h

GAP = (41, 81)


class Recorder:
    """Records any layout call and returns itself for chaining (UILayout cannot be built headless)."""

    def __init__(self, log):
        object.__setattr__(self, "log", log)

    def __setattr__(self, name, value):   # layout flags (active, enabled, ...) are logged as ("set", ...)
        self.log.append(("set", (name, value), {}))

    def __getattr__(self, name):
        def call(*args, **kwargs):
            self.log.append((name, args, kwargs))
            return Recorder(self.log)
        return call


@pytest.fixture()
def rig(addon):
    ob = h.import_bvh("walk.bvh")
    h.keep_keys(ob, (1, 41, 81, 100))
    h.select_keys(ob, GAP)
    bpy.context.view_layer.objects.active = ob
    return ob


def test_settings_property_group(rig, model):
    props = rig.bl_rna.properties["phasebetween"].fixed_type.properties
    assert {p: props[p].type for p in ("style", "style_strength", "tau", "path", "foot_ik")} == {
        "style": "ENUM", "style_strength": "FLOAT", "tau": "FLOAT", "path": "POINTER", "foot_ik": "BOOLEAN"}
    assert props["key_mode"].default == "EVERY_FRAME" and set(props["key_mode"].enum_items.keys()) == {
        "EVERY_FRAME", "SPARSE"}
    assert (props["rotation_tolerance"].default, props["location_tolerance"].default) == pytest.approx((0.5, 0.002))
    assert (props["tau"].hard_min, props["tau"].hard_max) == (0.0, 1.0)
    assert (props["style_strength"].hard_min, props["style_strength"].hard_max) == (0.0, 1.0)
    assert props["style_strength"].default == 1.0
    assert props["foot_ik"].default is True
    s = rig.phasebetween
    s.style = "AUTO"
    assert s.style == "AUTO"
    for style in model.styles:
        s.style = style
        assert s.style == style
    with pytest.raises(TypeError):
        s.style = "not-a-style"
    s.tau = 2.0
    assert s.tau == 1.0
    s.style_strength = -1.0
    assert s.style_strength == 0.0


def test_path_picker_only_offers_curves(rig):
    from phasebetween_addon import properties

    curve = bpy.data.objects.new("Path", bpy.data.curves.new("Path", "CURVE"))
    mesh = bpy.data.objects.new("Box", bpy.data.meshes.new("Box"))
    assert properties.is_curve_object(rig.phasebetween, curve)
    assert not properties.is_curve_object(rig.phasebetween, mesh)
    assert not properties.is_curve_object(rig.phasebetween, rig)


def test_panel_draws_settings_model_and_button(rig, model, tiny_model, monkeypatch):
    from phasebetween_addon import operators

    original = operators.settings_for
    monkeypatch.setattr(operators, "settings_for", lambda obj, ctx, model_path="": original(obj, ctx, tiny_model))
    log = []
    panel = bpy.types.PHASEBETWEEN_PT_main
    assert (panel.bl_space_type, panel.bl_region_type, panel.bl_category) == ("VIEW_3D", "UI", "PhaseBetween")
    panel.draw(types.SimpleNamespace(layout=Recorder(log)), bpy.context)
    props = [a[1] for n, a, kw in log if n == "prop"]
    assert props == ["style", "style_strength", "tau", "path", "foot_ik", "use_floor_height", "floor_height",
                     "key_mode"]
    rig.phasebetween.key_mode = "SPARSE"  # the sparse keys' tolerances are shown with it
    sparse_log = []
    panel.draw(types.SimpleNamespace(layout=Recorder(sparse_log)), bpy.context)
    assert [a[1] for n, a, kw in sparse_log if n == "prop"] == props + ["rotation_tolerance", "location_tolerance"]
    for n, a, _kw in log:
        if n == "prop":
            assert a[1] in a[0].bl_rna.properties
    ops = [a[0] for n, a, kw in log if n == "operator"]
    assert "phasebetween.inbetween" in ops and "phasebetween.reload_model" in ops
    labels = [kw.get("text") for n, a, kw in log if n == "label"]
    assert model.info["name"] in labels and model.info["licence"] in labels


@pytest.mark.parametrize("style, active", [("AUTO", False), ("elderly", True)])
def test_style_strength_sits_beside_style_and_is_greyed_out_for_auto(rig, model, tiny_model, monkeypatch, style,
                                                                      active):
    from phasebetween_addon import operators

    original = operators.settings_for
    monkeypatch.setattr(operators, "settings_for", lambda obj, ctx, model_path="": original(obj, ctx, tiny_model))
    rig.phasebetween.style = style
    log = []
    bpy.types.PHASEBETWEEN_PT_main.draw(types.SimpleNamespace(layout=Recorder(log)), bpy.context)
    names = [(n, a[1] if n in ("prop", "set") else None) for n, a, kw in log]
    i = names.index(("prop", "style"))
    j = names.index(("prop", "style_strength"))
    assert [n for n, _ in names[i + 1:j]] == ["row", "set"], "the strength slider is in Style's row"
    assert log[j - 1][1] == ("active", active)


def test_panel_shows_why_the_model_is_unavailable(rig, tmp_path, monkeypatch):
    from phasebetween_addon import operators, runtime_bridge

    runtime_bridge.forget_model()
    missing = str(tmp_path / "gone.onnx")
    original = operators.settings_for
    monkeypatch.setattr(operators, "settings_for", lambda obj, ctx, model_path="": original(obj, ctx, missing))
    log = []
    bpy.types.PHASEBETWEEN_PT_main.draw(types.SimpleNamespace(layout=Recorder(log)), bpy.context)
    text = " ".join(kw.get("text", "") for n, a, kw in log if n == "label")
    assert "Model unavailable" in text and "not found" in text
    runtime_bridge.forget_model()


def test_key_menus_offer_the_operator(addon):
    for menu in ("DOPESHEET_MT_key", "GRAPH_MT_key"):
        log = []
        for draw in getattr(bpy.types, menu)._dyn_ui_initialize():
            if getattr(draw, "__module__", "").endswith("panels"):
                draw(types.SimpleNamespace(layout=Recorder(log)), bpy.context)
        assert [a[0] for n, a, kw in log if n == "operator"] == ["phasebetween.inbetween"], menu


def test_operator_uses_the_armature_settings(rig, model, tiny_model):
    curve_data = bpy.data.curves.new("Walkway", "CURVE")
    spline = curve_data.splines.new("BEZIER")
    spline.bezier_points.add(1)
    for p, co in zip(spline.bezier_points, ((0.0, 5.0, 0.0), (0.0, 7.0, 0.0)), strict=False):
        p.co = co
        p.handle_left_type = p.handle_right_type = "AUTO"
    curve = bpy.data.objects.new("Walkway", curve_data)
    bpy.context.scene.collection.objects.link(curve)
    s = rig.phasebetween
    s.style, s.style_strength, s.tau, s.path, s.foot_ik = "elderly", 0.25, 0.75, curve, False
    with h.spy_fill(model) as calls:
        assert h.run_inbetween(rig, model_path=tiny_model) == {"FINISHED"}
    (request,), _, _ = calls[0]
    assert (request.style, request.style_strength, request.tau, request.foot_ik) == ("elderly", 0.25, 0.75, False)
    assert request.path is not None and request.path.shape[1] == 3 and len(request.path) >= 2
    # the curve is bent onto the keys (model_runtime.path.fit_path): it runs from root to root, on the floor
    roots = np.array([request.start_hips_pos, request.target_hips_pos])
    roots[:, 1] = 0.0
    np.testing.assert_allclose(request.path[[0, -1]], roots, atol=1e-9)
    along = (request.path - roots[0]) @ (roots[1] - roots[0]) / np.sum((roots[1] - roots[0]) ** 2)
    np.testing.assert_allclose(request.path, roots[0] + along[:, None] * (roots[1] - roots[0]), atol=1e-9)  # straight


def test_progress_is_reported_headless(rig, model, tiny_model, monkeypatch):
    from phasebetween_addon import operators

    seen = []
    original = operators.Progress.update
    monkeypatch.setattr(operators.Progress, "update", lambda self, d, t: (seen.append((d, t)), original(self, d, t)))
    assert h.run_inbetween(rig, model_path=tiny_model) == {"FINISHED"}
    assert seen and seen[-1][0] == seen[-1][1]


def test_reload_model_operator(addon, tiny_model, tmp_path, monkeypatch):
    from phasebetween_addon import operators, runtime_bridge

    original = operators.settings_for
    path = {"model": tiny_model}
    monkeypatch.setattr(operators, "settings_for", lambda obj, ctx, model_path="": original(obj, ctx, path["model"]))
    assert bpy.ops.phasebetween.reload_model() == {"FINISHED"}
    assert runtime_bridge.loaded_inbetweener() is not None
    path["model"] = str(tmp_path / "gone.onnx")
    with pytest.raises(RuntimeError, match="not found"):
        bpy.ops.phasebetween.reload_model()
    runtime_bridge.forget_model()


def test_rig_panel_detects_stores_and_uses_an_edited_map(rig, model, tiny_model):
    from phasebetween_addon import panels, rig_io

    panels.cancel_pending()
    rig_io._detected.clear()    # an identical armature detected earlier at the same address would count as this one
    log = []
    bpy.types.PHASEBETWEEN_PT_rig.draw(types.SimpleNamespace(layout=Recorder(log)), bpy.context)
    assert panels.run_pending() == 1   # the detection the panel asked for, outside drawing
    log.clear()
    bpy.types.PHASEBETWEEN_PT_rig.draw(types.SimpleNamespace(layout=Recorder(log)), bpy.context)
    assert any("Auto-detected: canonical" in kw.get("text", "") for n, a, kw in log if n == "label")
    assert bpy.ops.phasebetween.detect_rig() == {"FINISHED"}
    store = rig.data.phasebetween_rig
    assert store.preset == "canonical" and len(store.joints) == 21
    log.clear()
    bpy.types.PHASEBETWEEN_PT_rig.draw(types.SimpleNamespace(layout=Recorder(log)), bpy.context)
    assert sum(n == "prop_search" for n, a, kw in log) == 21
    next(j for j in store.joints if j.joint == "Hand_L").bone = ""  # the user clears a required joint
    with pytest.raises(RuntimeError, match="no bone is mapped to Hand_L"):
        h.run_inbetween(rig, model_path=tiny_model)


def test_drawing_neither_loads_the_model_nor_detects_the_rig(rig, tiny_model, monkeypatch):
    """The panels show what is known and ask for the model and the rig detection, done right after the redraw."""
    from phasebetween_addon import operators, panels, rig_io, runtime_bridge

    runtime_bridge.forget_model()
    panels.cancel_pending()
    rig_io._detected.clear()
    original = operators.settings_for
    monkeypatch.setattr(operators, "settings_for", lambda obj, ctx, model_path="": original(obj, ctx, tiny_model))
    def labels(log):
        return [kw.get("text", "") for n, _a, kw in log if n == "label"]

    log = []
    for _ in range(3):                                  # redraws ask once
        bpy.types.PHASEBETWEEN_PT_main.draw(types.SimpleNamespace(layout=Recorder(log)), bpy.context)
        bpy.types.PHASEBETWEEN_PT_rig.draw(types.SimpleNamespace(layout=Recorder(log)), bpy.context)
    assert runtime_bridge.loaded_inbetweener() is None and runtime_bridge._cache["key"] is None
    assert rig_io.cached_detection(rig) is None
    assert "Loading the model..." in labels(log) and "Detecting the rig..." in labels(log)
    assert panels.run_pending() == 2 and panels.run_pending() == 0
    model = runtime_bridge.loaded_inbetweener()
    assert model is not None and rig_io.cached_detection(rig).preset == "canonical"
    log.clear()
    bpy.types.PHASEBETWEEN_PT_main.draw(types.SimpleNamespace(layout=Recorder(log)), bpy.context)
    bpy.types.PHASEBETWEEN_PT_rig.draw(types.SimpleNamespace(layout=Recorder(log)), bpy.context)
    assert model.info["name"] in labels(log) and "Auto-detected: canonical (not stored yet)" in labels(log)
    assert panels.run_pending() == 0
    runtime_bridge.forget_model()
