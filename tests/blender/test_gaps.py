"""Gaps are where the user left room: between two of their keys at least 2 frames apart, generated keys aside."""
from __future__ import annotations

import bpy
import numpy as np
import pytest

from tests.blender import addon_helpers as h

GAP = (40, 100)
INSIDE = np.arange(GAP[0] + 1, GAP[1], dtype=float)
KEY_TYPE = bpy.types.Keyframe.bl_rna.properties["type"].enum_items
GENERATED = KEY_TYPE["GENERATED"].value
HIPS_Y = ('pose.bones["Hips"].location', 1)


@pytest.fixture()
def dense_shot(addon):
    """Motion capture keyed on every frame 1..120, with the keys strictly inside 40-100 cleared."""
    ob = h.import_bvh("walk.bvh")
    h.keep_keys(ob, [f for f in range(1, 121) if not GAP[0] < f < GAP[1]])
    h.select_keys(ob, ())
    return ob


def frames_and_types(ob, key=HIPS_Y):
    keys = h.curve_keys(h.channelbag(ob).fcurves.find(key[0], index=key[1]))
    return keys["co"][:, 0], keys["type"]


def fill(ob, model, tiny_model, frame=None):
    if frame is not None:
        bpy.context.scene.frame_set(frame)
    with h.spy_fill(model) as calls:
        assert h.run_inbetween(ob, model_path=tiny_model) == {"FINISHED"}
    return calls[0][0]


def outside_gap(snapshot: dict) -> dict:
    out = {}
    for key, keys in snapshot.items():
        keep = (keys["co"][:, 0] <= GAP[0]) | (keys["co"][:, 0] >= GAP[1])
        out[key] = {attr: a[keep] for attr, a in keys.items()}
    return out


def test_dense_shot_playhead_and_select_all_fill_the_cleared_gap(dense_shot, model, tiny_model):
    before = h.snapshot(dense_shot)
    (request,) = fill(dense_shot, model, tiny_model, frame=70)
    render = bpy.context.scene.render
    assert request.duration_s * render.fps / render.fps_base == pytest.approx(GAP[1] - GAP[0])
    x, kinds = frames_and_types(dense_shot)
    np.testing.assert_array_equal(x, np.arange(1.0, 121.0))
    assert (kinds[(x > GAP[0]) & (x < GAP[1])] == GENERATED).all()
    assert not (kinds[(x <= GAP[0]) | (x >= GAP[1])] == GENERATED).any()
    snap = outside_gap(h.snapshot(dense_shot))
    for key, keys in outside_gap(before).items():  # every user key kept bit for bit (handles at the ends aside)
        np.testing.assert_array_equal(snap[key]["co"], keys["co"], err_msg=str(key))
        np.testing.assert_array_equal(snap[key]["type"], keys["type"], err_msg=str(key))

    h.select_keys(dense_shot, range(1, 121))  # select all: the same one gap, the generated keys replaced
    (again,) = fill(dense_shot, model, tiny_model)
    assert again.duration_s == pytest.approx(request.duration_s)
    np.testing.assert_array_equal(frames_and_types(dense_shot)[0], np.arange(1.0, 121.0))


def test_rerun_after_a_tweak_at_the_end_key(dense_shot, model, tiny_model):
    cb = h.channelbag(dense_shot)
    for fc in cb.fcurves:  # the user's own key types at the gap's ends are kept
        for kp in fc.keyframe_points:
            if kp.co[0] == GAP[0]:
                kp.type = "BREAKDOWN"
            elif kp.co[0] == GAP[1]:
                kp.type = "EXTREME"
    h.select_keys(dense_shot, GAP)
    fill(dense_shot, model, tiny_model)
    first = h.curve_keys(cb.fcurves.find(HIPS_Y[0], index=HIPS_Y[1]))["co"].copy()
    for i in range(3):  # tweak the hips at 100
        fc = cb.fcurves.find('pose.bones["Hips"].location', index=i)
        kp = next(k for k in fc.keyframe_points if k.co[0] == GAP[1])
        kp.co[1] += 0.3
        kp.handle_left[1] += 0.3
        kp.handle_right[1] += 0.3
        fc.update()
    h.select_keys(dense_shot, range(1, 121))
    (request,) = fill(dense_shot, model, tiny_model)
    keys = h.curve_keys(cb.fcurves.find(HIPS_Y[0], index=HIPS_Y[1]))
    x = keys["co"][:, 0]
    np.testing.assert_array_equal(x, np.arange(1.0, 121.0))  # the old generated keys were replaced, none added
    inside = (x > GAP[0]) & (x < GAP[1])
    assert (keys["type"][inside] == GENERATED).all()
    assert keys["type"][x == GAP[0]] == KEY_TYPE["BREAKDOWN"].value
    assert keys["type"][x == GAP[1]] == KEY_TYPE["EXTREME"].value
    moved = np.abs(keys["co"][inside, 1] - first[inside, 1])
    assert moved[-1] > 0.1 and moved[-1] > moved[0]  # the new motion goes to the tweaked key


def test_close_user_keys_inside_the_selection_are_skipped(addon, model, tiny_model):
    ob = h.import_bvh("walk.bvh")
    h.keep_keys(ob, (1, 41, 42, 100))
    h.select_keys(ob, (1, 41, 42, 100))
    requests = fill(ob, model, tiny_model)
    fps = bpy.context.scene.render.fps / bpy.context.scene.render.fps_base
    assert [round(r.duration_s * fps) for r in requests] == [40, 58]  # 1-41 and 42-100; 41-42 is no gap
    x, kinds = frames_and_types(ob)
    np.testing.assert_array_equal(x, np.arange(1.0, 101.0))
    assert [f for f, k in zip(x, kinds, strict=False) if k != GENERATED] == [1.0, 41.0, 42.0, 100.0]


def test_generated_keys_sit_on_whole_frames_between_sub_frame_keys(addon, model, tiny_model):
    a, b = 40.5, 99.75
    ob = h.import_bvh("walk.bvh")
    h.keep_keys(ob, (1, 41, 100, 120))
    for fc in h.channelbag(ob).fcurves:  # move the keys at 41 and 100 onto sub-frames, handles alike
        for kp in fc.keyframe_points:
            for old, new in ((41.0, a), (100.0, b)):
                if kp.co[0] == old:
                    kp.co[0] += new - old
                    kp.handle_left[0] += new - old
                    kp.handle_right[0] += new - old
        fc.update()
    h.select_keys(ob, (a, b))
    before = h.snapshot(ob)
    with h.spy_fill(model) as calls:
        assert h.run_inbetween(ob, model_path=tiny_model) == {"FINISHED"}
    (request,), fps, (result,) = calls[0]
    assert request.duration_s == pytest.approx((b - a) / fps)
    whole = np.arange(41.0, 100.0)
    for key, old in before.items():
        if "joint_Root" in key[0] or not (".rotation_" in key[0] or key[0] == HIPS_Y[0]):
            continue  # only the mapped bones' rotations and the hips location are written
        keys = h.curve_keys(h.channelbag(ob).fcurves.find(key[0], index=key[1]))
        x = keys["co"][:, 0]
        np.testing.assert_array_equal(x, np.concatenate([[1.0, a], whole, [b, 120.0]]), err_msg=str(key))
        for f in (a, b):  # the end keys: same frame, value, type and interpolation
            i, j = int(np.flatnonzero(x == f)[0]), int(np.flatnonzero(old["co"][:, 0] == f)[0])
            for attr in ("co", "type", "interpolation"):
                np.testing.assert_array_equal(keys[attr][i], old[attr][j], err_msg=f"{key} {attr} at {f}")
    # Blender's evaluated hips at the whole frames lie on the runtime's motion (sampled at a + i) and the keys
    _local, hips = h.blender_canonical(ob, whole)
    t = np.concatenate([[a], a + np.asarray(result.times_s) * fps, [b]])
    p = np.concatenate([request.start_hips_pos[None], result.hips_pos, request.target_hips_pos[None]])
    expected = np.stack([np.interp(whole, t, p[:, c]) for c in range(3)], -1)
    assert np.abs(hips - expected).max() < 1e-4


def test_muted_curves_get_no_keys_and_are_named(addon, model, tiny_model):
    from phasebetween_addon import pipeline

    ob = h.import_bvh("walk.bvh")
    h.keep_keys(ob, (1, 41, 81, 100))
    h.select_keys(ob, (41, 81))
    cb = h.channelbag(ob)
    muted = cb.fcurves.find('pose.bones["Spine"].rotation_euler', index=1)
    muted.mute = True
    before = h.curve_keys(muted)
    settings = pipeline.InbetweenSettings(model_path=tiny_model)
    summary = pipeline.inbetween(ob, bpy.context.scene, settings)
    assert any("Muted F-curves were skipped" in w and "Spine rotation_euler[1]" in w for w in summary.warnings)
    h.assert_same({"c": h.curve_keys(muted)}, {"c": before})
    other = cb.fcurves.find('pose.bones["Spine"].rotation_euler', index=0)
    assert len(other.keyframe_points) == 4 + 39  # its neighbours are filled
