"""BVH files written by `tools/evaluate.py --dump-bvh` load in Blender's importer with our FK's joint positions."""
from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest

from model_runtime import quat
from model_runtime.inbetween import Inbetweener
from model_runtime.skeleton import SKELETON, to_blender
from tools import evaluate as ev
from evaluation import data, dump, methods

bpy = pytest.importorskip("bpy")

FIXTURES = Path(__file__).resolve().parents[1] / "fixtures"
N = 30


def world_heads(ob) -> np.ndarray:
    buf = np.empty(len(ob.pose.bones) * 3, np.float32)
    ob.pose.bones.foreach_get("head", buf)
    M = np.array(ob.matrix_world)
    return buf.reshape(-1, 3).astype(np.float64) @ M[:3, :3].T + M[:3, 3]


def test_dumped_windows_import_with_our_joint_positions(tmp_path, tiny_model):
    takes_dir = tmp_path / "takes"
    takes_dir.mkdir()
    shutil.copy(FIXTURES / "walk.bvh", takes_dir / "walk.bvh")
    out = tmp_path / "dump"
    assert ev.main(["--data", str(takes_dir), "--lengths", str(N), "--model", tiny_model, "--methods", "model",
                    "--dump-bvh", str(out), "--quiet"]) == 0
    w = data.make_windows(data.load_takes(takes_dir), N)
    rot, hips = methods.run_model(Inbetweener.load(tiny_model), w, methods.ModelSetting("main", True))
    lr, hp = w.with_transition(rot, hips)
    want = to_blender(quat.fk(lr, hp, SKELETON.offsets, SKELETON.parents)[0])   # (S, T, J, 3) metres, Z up
    assert len(w) == 2
    for s in range(len(w)):
        path = dump.window_file(out, "model", w, s)
        bpy.ops.wm.read_factory_settings(use_empty=True)
        assert bpy.ops.import_anim.bvh(filepath=str(path), global_scale=0.01, frame_start=1) == {"FINISHED"}
        ob = bpy.context.object
        assert ob.type == "ARMATURE"
        cols = [[pb.name for pb in ob.pose.bones].index(n) for n in SKELETON.names]
        worst = 0.0
        for f in range(N + 20):
            bpy.context.scene.frame_set(f + 1)
            worst = max(worst, float(np.max(np.abs(world_heads(ob)[cols] - want[s, f]))))
        assert worst < 1e-3, f"{path.name}: Blender's joints are {1000 * worst:.2f} mm off our FK"
