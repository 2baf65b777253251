"""Planted feet on rigs that are not the training skeleton, in Blender, with the trained model: the Rigify human
meta-rig, the Mixamo-style rig and a renamed, re-rolled copy of the training skeleton, keyed standing at two
frames 2 s (60 frames) apart with the hips 2 m forward.

Read back from Blender (deform bone heads, world space): while the runtime has a foot planted (its
predicted contact above the foot IK's threshold for a run of frames away from the keys), the part of the foot
that stands (the ball while it is on the floor, the ankle while the heel is) moves less than 1 cm
horizontally (a strict xfail: the known limitation is measured there); each foot lifts at least 5 cm (it
steps); no ankle goes below the floor; the keys are unchanged.
"""
from __future__ import annotations

import math

import bpy
import numpy as np
import pytest

from model_runtime.ik import FOOT_CONTACTS
from tests.blender import addon_helpers as h
from tests.blender import floor_helpers as fh
from tests.blender import rig_builders as rb
from tests.runtime.humanoid_rigs import humanoid

PLANTED_MOVE = 0.01   # m: most a planted foot's standing part moves horizontally while it is planted
TREADMILL = 0.15      # m: a planted foot moving this far has slid back most of a step (a treadmill step)
LIFT = 0.05           # m: each foot lifts at least this much during the gap
FLOOR_TOLERANCE = 0.01
ON_FLOOR = 0.01       # m: a ball or ankle within this of its lowest height in the run stands
KEY_CLEAR = 4         # frames next to each key left out (the landing and the IK's fade)
MIN_RUN = 5           # frames: shorter contacts are touches, not plants
FAMILIES = ("rigify_metarig", "mixamo", "training_renamed")


def _build(family: str):
    from phasebetween_addon import rig_io

    bpy.ops.wm.read_homefile(use_empty=True)
    if family == "rigify_metarig":
        ob = rb.rigify_metarig()
    elif family == "mixamo":
        ob = rb.mixamo_rig()
    else:
        bones = rb.parents_first(humanoid("b_lr", extras=False)[0])
        ob = rb.new_armature("Char", bones, np.random.default_rng(3).uniform(-math.pi, math.pi, len(bones)))
    rig_map = rig_io.detect_rig_map(ob)
    assert not rig_map.missing_required, rig_map
    return ob, rig_map.bones


def _runs(mask):
    """(start, stop) of the runs of True in a 1-D mask."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(int), [0]])))
    return list(zip(edges[::2], edges[1::2], strict=True))


_MEASURED: dict = {}


def _fill(family, model_path):
    """(lift (2,), lowest ankle (m, vs the keys), worst planted move (m, leg, first, last frame)) of one rig's
    2 m walk (one fill per family; the keys checked unchanged)."""
    from phasebetween_addon import runtime_bridge

    if family in _MEASURED:
        return _MEASURED[family]
    ob, rig_map = _build(family)
    fh.key_standing(ob, rig_map, step=(0.0, -2.0, 0.0))
    h.select_keys(ob, (1, 61))
    bpy.context.view_layer.objects.active = ob
    before = h.snapshot(ob)
    model = runtime_bridge.load_inbetweener(model_path)
    with h.spy_fill(model) as calls:
        assert h.run_inbetween(ob, model_path=model_path) == {"FINISHED"}
    (_requests, _fps, (result,)), = calls
    after = h.snapshot(ob)
    for key, v in before.items():                 # the keys at both ends are unchanged
        at_keys = np.isin(after[key]["co"][:, 0], [1.0, 61.0])
        np.testing.assert_array_equal(after[key]["co"][at_keys], v["co"][np.isin(v["co"][:, 0], [1.0, 61.0])])
    frames = np.arange(1, 62)
    M = rb.world_matrix(ob)
    heads = []
    for f in frames:
        bpy.context.scene.frame_set(int(f))
        heads.append([(M @ np.append(np.array(ob.pose.bones[rig_map[j]].head), 1.0))[:3]
                      for j in ("Foot_L", "Foot_R", "Toes_L", "Toes_R")])
    heads = np.array(heads)                                   # (F, 4, 3): ankles L, R, balls L, R
    ankle, ball = heads[:, :2], heads[:, 2:]
    lift = ankle[:, :, 2].max(axis=0) - ankle[0, :, 2]
    lowest = float((ankle[..., 2] - ankle[0, :, 2]).min())
    contact = np.zeros((len(frames), 2))
    contact[1:-1] = result.contacts[:, list(FOOT_CONTACTS)]     # generated frames 2..60
    worst = []
    for leg in range(2):
        planted = contact[:, leg] > 0.5
        planted[:KEY_CLEAR + 1] = planted[-KEY_CLEAR - 1:] = False
        for a, b in _runs(planted):
            if b - a < MIN_RUN:
                continue
            for part in (ball[a:b, leg], ankle[a:b, leg]):
                down = part[:, 2] <= part[:, 2].min() + ON_FLOOR
                if down.sum() < 2:
                    continue
                xy = part[down, :2]
                worst.append((float(np.linalg.norm(xy - xy[0], axis=1).max()), leg, int(a + 1), int(b)))
    move = max(worst) if worst else None
    print(f"\n[{family}] foot lift L {lift[0] * 100:.1f} cm, R {lift[1] * 100:.1f} cm; lowest ankle "
          f"{lowest * 100:+.1f} cm; {len(worst)} planted parts, the one moving most: "
          + (f"{move[0] * 100:.2f} cm (leg {move[1]}, frames {move[2]}-{move[3]})" if move else "none"))
    _MEASURED[family] = lift, lowest, move
    return _MEASURED[family]


@pytest.mark.needs_model
@pytest.mark.parametrize("family", FAMILIES)
def test_feet_step_and_stay_above_the_floor_on_other_rigs(rigify_enabled, quality_model, family):
    lift, lowest, move = _fill(family, quality_model)
    assert move is not None, "no foot is planted during a 2 m walk"
    assert lift.min() >= LIFT, "a foot does not step"
    assert lowest > -FLOOR_TOLERANCE, "an ankle goes below the floor"


@pytest.mark.needs_model
@pytest.mark.parametrize("family", FAMILIES)
def test_no_treadmill_step_on_other_rigs(rigify_enabled, quality_model, family):
    """No planted foot slides back under a stalled body: before the timing candidates weighed the feet's
    planted slide, the 1.3x candidate did that on the Rigify meta-rig and the Mixamo rig (33-37 cm)."""
    _, _, move = _fill(family, quality_model)
    assert move is not None and move[0] < TREADMILL, "a planted foot slides back a step's length"


@pytest.mark.needs_model
@pytest.mark.xfail(strict=True, reason=(
    "known limitation: a planted foot still moves 1.0-3.8 cm on these standing-to-standing 2 m walks (Rigify "
    "meta-rig 3.8, Mixamo rig 1.5, renamed training skeleton 1.0; 3.6-5.0 before locks were planted where the foot "
    "settles): the network slides its last planted foot along the floor into the target key's place, and a lock "
    "next to a key lets go early enough to reach the key's foot without a snap"))
@pytest.mark.parametrize("family", FAMILIES)
def test_planted_feet_stay_on_other_rigs(rigify_enabled, quality_model, family):
    _, _, move = _fill(family, quality_model)
    assert move is not None and move[0] < PLANTED_MOVE, "a planted foot slides"
