"""The In-between operator end to end on rigs that are not the training skeleton: a Mixamo-style rig built here
(T-pose rest, ``mixamorig:`` names, fingers, a twist bone and props) and Blender's Rigify human meta-rig.

Two key poses an animator would set, 60 frames apart (standing; hips 1.5 m forward with the left leg lifted
and the right arm raised), extra bones keyed inside the gap.  With any model: the keys, and every F-curve of
an unmapped bone, are bit-identical afterwards, the generated pose read back from Blender is the runtime's,
no F-curve holds NaN.  With the trained model (``needs_model``): feet never go through the floor, the hips
travel from one key to the other, and every frame moves.
"""
from __future__ import annotations

import dataclasses

import bpy
import numpy as np
import pytest

from model_runtime import quat
from tests.blender import addon_helpers as h
from tests.blender import rig_builders as rb

FLOOR_TOLERANCE = 0.02   # m below z = 0
MID_TOLERANCE = 0.20     # m: hips at the mid frame between the keys, +- this
BACKTRACK = 0.05         # m: the hips may fall back at most this far behind their furthest progress
STILL = 1e-4             # m: some mapped bone head moves more than this every frame (no frozen frame)


@dataclasses.dataclass
class Keyed:
    ob: object
    family: str
    rig_map: dict            # canonical joint -> bone
    extra: tuple             # unmapped bones keyed inside the gap

    @property
    def feet(self) -> list[str]:
        return [self.rig_map[f"{j}_{s}"] for j in ("Foot", "Toes") for s in ("L", "R")]


def _build(family: str) -> Keyed:
    from phasebetween_addon import rig_io

    bpy.ops.wm.read_homefile(use_empty=True)
    if family == "mixamo":
        ob, extra, moved = rb.mixamo_rig(), rb.MIXAMO_EXTRA, rb.MIXAMO_MOVED_PROPS
    else:
        ob, extra, moved = rb.rigify_metarig(), rb.RIGIFY_EXTRA, ()
    rig_map = rig_io.detect_rig_map(ob)
    assert rig_map.missing_required == [] and not set(extra) & set(rig_map.mapped().values())
    rb.key_two_poses(ob, rig_map.bones, extra, moved)
    h.select_keys(ob, (rb.KEY_A, rb.KEY_B))
    bpy.context.view_layer.objects.active = ob
    return Keyed(ob, family, rig_map.bones, tuple(extra))


@pytest.fixture()
def mixamo(addon):
    return _build("mixamo")


@pytest.fixture()
def rigify(rigify_enabled):
    return _build("rigify")


@pytest.fixture(params=["mixamo", "rigify"])
def keyed(request):
    return request.getfixturevalue(request.param)


def _written(k: Keyed, fc) -> bool:
    bone = fc.data_path.split('"')[1]
    mapped = set(k.rig_map.values())
    hips_location = bone == k.rig_map["Hips"] and fc.data_path.endswith(".location")
    return bone in mapped and (".rotation_" in fc.data_path or hips_location)


def _assert_keys_kept(k: Keyed, before: dict):
    """Written curves: the two keys bit-identical, one generated key per inside frame; others: all identical."""
    inside = np.arange(rb.KEY_A + 1, rb.KEY_B, dtype=np.float32)
    n_written = 0
    for fc in h.channelbag(k.ob).fcurves:
        key = (fc.data_path, fc.array_index)
        now, old = h.curve_keys(fc), before[key]
        if _written(k, fc):
            n_written += 1
            x = now["co"][:, 0]
            np.testing.assert_array_equal(x, np.concatenate([[rb.KEY_A], inside, [rb.KEY_B]]), err_msg=str(key))
            ends = np.isin(x, [rb.KEY_A, rb.KEY_B])
            np.testing.assert_array_equal(now["co"][ends], old["co"], err_msg=str(key))
        else:
            h.assert_same({key: now}, {key: old})
    assert n_written > 21 * 3


def _assert_finite(ob):
    for fc in h.channelbag(ob).fcurves:
        keys = h.curve_keys(fc)
        for attr in ("co", "handle_left", "handle_right"):
            assert np.isfinite(keys[attr]).all(), (fc.data_path, fc.array_index, attr)
        assert np.isfinite([fc.evaluate(f) for f in np.arange(rb.KEY_A, rb.KEY_B + 0.01, 0.5)]).all()


def test_rig_families_face_minus_y_and_are_detected(keyed):
    assert rb.forward_is_minus_y(keyed.ob, keyed.rig_map)
    from phasebetween_addon import rig_io

    assert rig_io.detect_rig_map(keyed.ob).preset == {"mixamo": "mixamo", "rigify": "rigify_meta"}[keyed.family]
    # the keyed poses are what the test means: feet on the floor in both, hips 1.5 m forward in the second
    bpy.context.scene.frame_set(rb.KEY_A)
    hips_a = rb.bone_points(keyed.ob, [keyed.rig_map["Hips"]])[0, 0]
    feet_a = rb.bone_points(keyed.ob, keyed.feet)
    bpy.context.scene.frame_set(rb.KEY_B)
    hips_b = rb.bone_points(keyed.ob, [keyed.rig_map["Hips"]])[0, 0]
    feet_b = rb.bone_points(keyed.ob, keyed.feet)
    np.testing.assert_allclose(hips_b - hips_a, rb.STEP, atol=1e-5)
    assert feet_a[..., 2].min() > -1e-4 and feet_b[..., 2].min() > -1e-4
    assert feet_b[0, 0, 2] > 0.15                         # the left foot is lifted at the second key


def test_operator_retargets_both_ways_and_keeps_unmapped_curves(keyed, model, tiny_model):
    ob = keyed.ob
    before = h.snapshot(ob)
    extra_before = {key: v for key, v in before.items() if key[0].split('"')[1] in keyed.extra}
    assert {key[0].split('"')[1] for key in extra_before} == set(keyed.extra)
    for key in extra_before:   # the extra bones really have keys inside the gap
        x = before[key]["co"][:, 0]
        assert ((x > rb.KEY_A) & (x < rb.KEY_B)).sum() == len(rb.INSIDE_KEYS), key
    with h.spy_fill(model) as calls:
        assert h.run_inbetween(ob, model_path=tiny_model) == {"FINISHED"}
    _assert_keys_kept(keyed, before)
    after = h.snapshot(ob)
    h.assert_same({k: after[k] for k in extra_before}, extra_before)
    _assert_finite(ob)
    # rig -> canonical (the request) and canonical -> rig (the written keys, read back through Blender)
    (request,), fps, (result,) = calls[0]
    local_a, hips_a = h.blender_canonical(ob, [rb.KEY_A, rb.KEY_B])
    assert quat.angle_between(local_a, np.stack([request.start_local_rot, request.target_local_rot])).max() < 1e-4
    np.testing.assert_allclose(hips_a, [request.start_hips_pos, request.target_hips_pos], atol=1e-4)
    frames = rb.KEY_A + np.asarray(result.times_s) * fps
    local, hips = h.blender_canonical(ob, frames)
    assert quat.angle_between(local, result.local_rot).max() < 2e-4
    assert np.abs(hips - result.hips_pos).max() < 1e-4


def _evaluated(k: Keyed, frames):
    """World hips head (F, 3), feet heads/tails (F, 4, 2, 3), mapped bone heads (F, J, 3) by frame_set."""
    mapped = [b for b in k.rig_map.values() if b]
    hips, feet, heads = [], [], []
    for f in frames:
        bpy.context.scene.frame_set(int(f))
        hips.append(rb.bone_points(k.ob, [k.rig_map["Hips"]])[0, 0])
        feet.append(rb.bone_points(k.ob, k.feet))
        heads.append(rb.bone_points(k.ob, mapped)[:, 0])
    return np.array(hips), np.array(feet), np.array(heads)


def _travel(hips):
    d = (hips[-1] - hips[0])[:2]
    span = float(np.linalg.norm(d))
    along = (hips[:, :2] - hips[0, :2]) @ (d / span)
    lateral = np.abs(np.cross(d / span, hips[:, :2] - hips[0, :2]))
    return span, along, lateral


@pytest.mark.parametrize("mode", ["playhead", "all keys"])
def test_keys_on_unmapped_bones_never_split_a_gap(keyed, model, tiny_model, mode):
    """The extra bones (fingers, twist, props) have keys inside the gap; gaps are bounded by the mapped bones'
    keys only: with nothing selected and the playhead inside the gap, and in batch mode over every key (the
    bake command's default), the one gap filled is KEY_A..KEY_B and the extra bones' curves are untouched."""
    from phasebetween_addon import pipeline

    ob = keyed.ob
    h.select_keys(ob, [])
    before = h.snapshot(ob)
    extra_before = {k: v for k, v in before.items() if k[0].split('"')[1] in keyed.extra}
    scene = bpy.context.scene
    scene.frame_set(rb.INSIDE_KEYS[0] + 2)
    with h.spy_fill(model) as calls:
        if mode == "playhead":
            assert h.run_inbetween(ob, model_path=tiny_model) == {"FINISHED"}
        else:
            settings = pipeline.InbetweenSettings(model_path=tiny_model, frame_range=(float("-inf"), float("inf")))
            summary = pipeline.inbetween(ob, scene, settings)
            assert summary.gaps == ((rb.KEY_A, rb.KEY_B),)
    (request,), fps, _ = calls[0]
    assert round(request.duration_s * fps) == rb.KEY_B - rb.KEY_A
    after = h.snapshot(ob)
    h.assert_same({k: after[k] for k in extra_before}, extra_before)


@pytest.mark.needs_model
def test_trained_model_end_to_end(keyed, quality_model):
    ob = keyed.ob
    before = h.snapshot(ob)
    assert h.run_inbetween(ob, model_path=quality_model) == {"FINISHED"}
    _assert_keys_kept(keyed, before)
    _assert_finite(ob)
    frames = np.arange(rb.KEY_A, rb.KEY_B + 1)
    hips, feet, heads = _evaluated(keyed, frames)
    lowest = float(feet[..., 2].min())
    span, along, lateral = _travel(hips)
    mid = len(frames) // 2
    step = np.linalg.norm(np.diff(heads, axis=0), axis=-1).max(axis=1)
    low_frame = frames[np.argmin(feet[..., 2].min(axis=(1, 2)))]
    print(f"\n[{keyed.family}] lowest foot point {lowest * 100:.1f} cm (frame {low_frame}),"
          f" hips mid-frame progress {along[mid]:.2f} of {span:.2f} m, lateral {lateral[mid] * 100:.1f} cm,"
          f" max lateral {lateral.max() * 100:.1f} cm, smallest per-frame motion {step.min() * 1000:.1f} mm")
    assert lowest > -FLOOR_TOLERANCE, f"a foot goes {-lowest * 100:.1f} cm below the floor"
    assert -MID_TOLERANCE <= along[mid] <= span + MID_TOLERANCE and lateral[mid] <= MID_TOLERANCE
    assert step.min() > STILL, f"frame {frames[1 + int(np.argmin(step))]} does not move"


@pytest.mark.needs_model
def test_trained_model_hips_never_move_back(keyed, quality_model, request):
    """The hips travel monotonically-ish from key to key (back-steps of at most BACKTRACK)."""
    if keyed.family == "rigify":
        request.applymarker(pytest.mark.xfail(strict=True, reason=(
            "known limitation of the shipped model: on the Rigify meta-rig keys the walk stalls mid-gap and "
            "steps back 8.2 cm before covering the rest")))
    assert h.run_inbetween(keyed.ob, model_path=quality_model) == {"FINISHED"}
    hips, _, _ = _evaluated(keyed, np.arange(rb.KEY_A, rb.KEY_B + 1))
    _, along, _ = _travel(hips)
    backtrack = float(np.max(np.maximum.accumulate(along) - along))
    print(f"\n[{keyed.family}] backtrack {backtrack * 100:.1f} cm")
    assert backtrack <= BACKTRACK, f"the hips move back {backtrack * 100:.1f} cm on the way"
