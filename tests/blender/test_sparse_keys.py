"""Sparse keys: few Bezier keys within 0.5 deg per joint and 2 mm on the hips of the dense result, at every frame."""
from __future__ import annotations

import bpy
import numpy as np
import pytest

from tests.blender import addon_helpers as h

KEYS = (1, 41, 101, 120)
GAP = (41, 101)
FRAMES = np.arange(GAP[0] + 1, GAP[1], dtype=float)
TARGET_SHARE = 0.25


def _keyed(name):
    ob = h.import_bvh(name)
    h.keep_keys(ob, KEYS)
    h.select_keys(ob, GAP)
    return ob


def _written(ob):
    """{(bone, prop): [FCurve per channel]} of the channels the fill writes (mapped rotations, hips location)."""
    out = {}
    for fc in h.channelbag(ob).fcurves:
        bone, prop = fc.data_path.split('"')[1], fc.data_path.rsplit(".", 1)[1]
        if bone != "joint_Root" and (prop.startswith("rotation_") or (bone == "Hips" and prop == "location")):
            out.setdefault((bone, prop), []).append(fc)
    return {k: sorted(v, key=lambda fc: fc.array_index) for k, v in out.items()}


def _values(ob):
    """Blender's evaluation of every written channel at the gap's frames: {(bone, prop): (N, C)}."""
    return {k: np.stack([[fc.evaluate(f) for f in FRAMES] for fc in fcs], -1) for k, fcs in _written(ob).items()}


def _inside_keys(ob) -> int:
    return sum(sum(GAP[0] < kp.co[0] < GAP[1] for kp in fc.keyframe_points)
               for fcs in _written(ob).values() for fc in fcs)


@pytest.mark.needs_model
@pytest.mark.parametrize("clip", ["walk.bvh", "wave.bvh"])
def test_sparse_keys_stay_within_tolerance_of_the_dense_motion(quality_model, clip):
    from phasebetween_addon import pipeline, rig_math

    dense_ob = _keyed(clip)
    dense = pipeline.inbetween(dense_ob, bpy.context.scene, pipeline.InbetweenSettings(model_path=quality_model))
    dense_values, dense_keys = _values(dense_ob), _inside_keys(dense_ob)
    modes = {pb.name: pb.rotation_mode for pb in dense_ob.pose.bones}

    ob = _keyed(clip)
    before = h.snapshot(ob)
    outside = np.concatenate([np.arange(-5.0, GAP[0] + 1e-6, 0.25), np.arange(GAP[1], 125.0, 0.25)])
    outside_before = h.evaluate_all(ob, outside)
    settings = pipeline.InbetweenSettings(model_path=quality_model, key_mode="SPARSE")
    summary = pipeline.inbetween(ob, bpy.context.scene, settings)
    values, keys = _values(ob), _inside_keys(ob)
    assert summary.n_sparse_keys == keys and dense_keys == dense.n_frames * dense.n_curves

    worst_deg = worst_mm = 0.0
    for (bone, prop), v in values.items():
        if prop == "location":
            worst_mm = max(worst_mm, 1000 * np.linalg.norm(v - dense_values[(bone, prop)], axis=-1).max())
        else:
            a = rig_math.rotation_matrix(v, modes[bone])
            b = rig_math.rotation_matrix(dense_values[(bone, prop)], modes[bone])
            cos = (np.einsum("nij,nij->n", a, b) - 1) / 2
            worst_deg = max(worst_deg, np.degrees(np.arccos(np.clip(cos, -1, 1))).max())
    share = keys / dense_keys
    print(f"{clip}: {keys} sparse keys for {dense_keys} dense ({100 * share:.1f} %), max error {worst_deg:.3f} deg, "
          f"hips {worst_mm:.3f} mm, Blender {bpy.app.version_string}")
    assert worst_deg <= settings.rotation_tolerance_deg + 1e-3
    assert worst_mm <= 1000 * settings.location_tolerance_m + 1e-3
    assert share <= TARGET_SHARE

    after = h.snapshot(ob)
    generated = bpy.types.Keyframe.bl_rna.properties["type"].enum_items["GENERATED"].value
    bezier = bpy.types.Keyframe.bl_rna.properties["interpolation"].enum_items["BEZIER"].value
    for fcs in _written(ob).values():
        for fc in fcs:
            new, old = after[(fc.data_path, fc.array_index)], before[(fc.data_path, fc.array_index)]
            x = new["co"][:, 0]
            inside = (x > GAP[0]) & (x < GAP[1])
            assert (new["type"][inside] == generated).all() and (new["interpolation"][inside] == bezier).all()
            for attr in ("co", "type", "interpolation"):  # the user's keys, the gap's ends included
                np.testing.assert_array_equal(new[attr][~inside], old[attr], err_msg=f"{fc.data_path} {attr}")
    after_outside = h.evaluate_all(ob, outside)
    for key, v in outside_before.items():
        np.testing.assert_array_equal(after_outside[key], v, err_msg=str(key))


def test_sparse_key_mode_from_the_panel_setting(addon, tiny_model):
    ob = _keyed("walk.bvh")
    ob.phasebetween.key_mode = "SPARSE"
    assert h.run_inbetween(ob, model_path=tiny_model) == {"FINISHED"}
    fc = h.channelbag(ob).fcurves.find('pose.bones["Hips"].location', index=0)
    inside = [kp for kp in fc.keyframe_points if GAP[0] < kp.co[0] < GAP[1]]
    assert inside and all(kp.interpolation == "BEZIER" and kp.type == "GENERATED" for kp in inside)
    assert len(inside) < len(FRAMES)
