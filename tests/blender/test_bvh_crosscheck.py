"""Our BVH FK (model_runtime.motion.from_bvh) agrees with Blender's own BVH importer on every frame (real bpy)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from model_runtime import motion
from model_runtime.skeleton import SKELETON, to_blender
from training import bvh

bpy = pytest.importorskip("bpy")

FIXTURES = sorted((Path(__file__).resolve().parents[1] / "fixtures").glob("*.bvh"))


def world_heads(ob) -> np.ndarray:
    """(B, 3) world positions of every pose bone's head, in ob.pose.bones order."""
    buf = np.empty(len(ob.pose.bones) * 3, np.float32)
    ob.pose.bones.foreach_get("head", buf)
    M = np.array(ob.matrix_world)
    return buf.reshape(-1, 3).astype(np.float64) @ M[:3, :3].T + M[:3, 3]


def test_fixtures_exist():
    assert len(FIXTURES) >= 3


@pytest.mark.parametrize("path", FIXTURES, ids=lambda p: p.name)
def test_blender_importer_matches_our_fk_on_every_frame(path):
    bpy.ops.wm.read_factory_settings(use_empty=True)
    # the importer's defaults: axis_forward='-Z', axis_up='Y'; the file is in centimetres
    assert bpy.ops.import_anim.bvh(filepath=str(path), global_scale=0.01) == {"FINISHED"}
    ob = bpy.context.object
    bpy.context.view_layer.update()
    names = [pb.name for pb in ob.pose.bones]
    cols = [names.index(n) for n in SKELETON.names]
    m = motion.from_bvh(bvh.read_bvh(path))
    ours = to_blender(m.world_pos)                      # internal Y up -> Blender Z up, metres
    worst = 0.0
    scene = bpy.context.scene
    for f in range(m.n_frames):
        scene.frame_set(1 + f)                          # the importer starts at frame 1
        theirs = world_heads(ob)[cols]
        worst = max(worst, float(np.linalg.norm(theirs - ours[f], axis=-1).max()))
    print(f"{path.name}: {m.n_frames} frames, max joint distance {worst * 1000:.4f} mm")
    assert worst < 1e-3
    # and the motion really moves: it is not two static skeletons agreeing
    assert np.linalg.norm(ours[-1, 0] - ours[0, 0]) > 0.3 or np.ptp(ours[:, :, 1], axis=0).max() > 0.2
