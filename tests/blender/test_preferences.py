"""The add-on's preferences, on the add-on enabled as Blender enables one (the ``addon`` fixture: addon_utils):
the preferred model file and thread count reach the operator."""
from __future__ import annotations

import bpy
import pytest

from tests.blender import addon_helpers as h
from tests.blender.conftest import ADDON_MODULE

GAP = (41, 81)


@pytest.fixture()
def prefs(addon):
    from phasebetween_addon import runtime_bridge

    p = bpy.context.preferences.addons[ADDON_MODULE].preferences
    runtime_bridge.forget_model()
    yield p
    p.model_path, p.threads = "", runtime_bridge.DEFAULT_THREADS
    runtime_bridge.forget_model()


@pytest.fixture()
def rig(prefs):
    ob = h.import_bvh("walk.bvh")          # reads the empty home file: the preferences stay
    h.keep_keys(ob, (1, 41, 81, 100))
    h.select_keys(ob, GAP)
    return ob


def session_threads(model) -> int:
    return model.session._sess.get_session_options().intra_op_num_threads


def test_the_preferences_are_registered_with_their_defaults(prefs):
    from phasebetween_addon import preferences, runtime_bridge

    assert type(prefs).__name__ == "PHASEBETWEEN_AP_preferences"
    assert preferences.addon_preferences(bpy.context) == prefs
    assert (prefs.model_path, prefs.threads) == ("", runtime_bridge.DEFAULT_THREADS)
    assert prefs.bl_rna.properties["model_path"].subtype == "FILE_PATH"


def test_the_preferred_model_and_threads_reach_the_operator(rig, prefs, tiny_model):
    from phasebetween_addon import runtime_bridge

    prefs.model_path, prefs.threads = tiny_model, 2
    assert ADDON_MODULE in bpy.context.preferences.addons
    assert h.run_inbetween(rig) == {"FINISHED"}            # no model_path: the preferences decide
    model = runtime_bridge.loaded_inbetweener()
    assert model is not None and session_threads(model) == 2
    assert runtime_bridge._cache["key"][:2] == (tiny_model, 2)


def test_a_missing_preferred_model_is_refused_by_its_name(rig, prefs, tmp_path):
    prefs.model_path = str(tmp_path / "mine.onnx")
    before = h.snapshot(rig)
    with pytest.raises(RuntimeError, match=r"model file not found.*mine\.onnx"):
        h.run_inbetween(rig)
    h.assert_same(h.snapshot(rig), before)


def test_the_call_overrides_the_preferred_model(rig, prefs, tiny_model, tmp_path):
    prefs.model_path = str(tmp_path / "mine.onnx")
    assert h.run_inbetween(rig, model_path=tiny_model) == {"FINISHED"}


def test_the_floor_height_comes_from_the_call_then_the_armature(rig):
    """settings.inbetween_settings: the armature's Floor Height only while its toggle is on; a call's value
    (the bake command's --floor-height) wins."""
    from phasebetween_addon import settings

    assert settings.inbetween_settings(rig, bpy.context).floor_height is None
    rig.phasebetween.floor_height = 0.25
    assert settings.inbetween_settings(rig, bpy.context).floor_height is None       # set, but switched off
    rig.phasebetween.use_floor_height = True
    assert settings.inbetween_settings(rig, bpy.context).floor_height == pytest.approx(0.25)
    assert settings.inbetween_settings(rig, bpy.context, floor_height=-0.5).floor_height == -0.5
