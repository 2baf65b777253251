"""The operators' poll: the buttons and Key menu entries grey out, saying why, where there is nothing to do."""
from __future__ import annotations

import bpy
import pytest

from tests.blender import addon_helpers as h


@pytest.fixture()
def rig(addon):
    ob = h.import_bvh("walk.bvh")
    h.keep_keys(ob, (1, 41, 81))
    return ob


def _poll(op, ob) -> bool:
    with bpy.context.temp_override(active_object=ob, object=ob):
        return op.poll()


def _refusal(op, ob) -> str:
    """The message Blender raises when the operator is called where its poll fails."""
    with bpy.context.temp_override(active_object=ob, object=ob):
        with pytest.raises(RuntimeError) as info:
            op()
    return str(info.value)


def test_inbetween_polls_for_an_armature_with_keys(rig):
    mesh = bpy.data.objects.new("Box", bpy.data.meshes.new("Box"))
    bpy.context.scene.collection.objects.link(mesh)
    op = bpy.ops.phasebetween.inbetween
    assert _poll(op, rig)
    assert not _poll(op, mesh) and not _poll(op, None)
    assert "poll() Select an armature: the active object is 'Box' (mesh)." in _refusal(op, mesh)
    assert "poll() Select an armature: the active object is nothing." in _refusal(op, None)
    rig.animation_data.action = None
    assert not _poll(op, rig)
    assert "poll() Armature 'walk' has no action: key at least two poses first." in _refusal(op, rig)


def test_detect_rig_polls_for_an_armature(rig):
    mesh = bpy.data.objects.new("Box", bpy.data.meshes.new("Box"))
    bpy.context.scene.collection.objects.link(mesh)
    op = bpy.ops.phasebetween.detect_rig
    rig.animation_data.action = None   # no keys needed to map the bones
    assert _poll(op, rig) and not _poll(op, mesh)
    assert "poll() Select an armature: the active object is 'Box' (mesh)." in _refusal(op, mesh)
