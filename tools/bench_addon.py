"""Wall time of bpy.ops.phasebetween.inbetween on a 21-joint rig: one 120-frame gap, and 10 such gaps at once.

    .venv/bin/python tools/bench_addon.py [--model PATH] [--repeat 5] [--json PATH]

The rig is tests/fixtures/walk.bvh imported with Blender's BVH importer (the
training skeleton: 21 joints + the static joint_Root). Keys are the fixture's
poses at its first and last frame, 120 frames apart (alternating for 10 gaps).
Times include reading the keys, the runtime and baking the F-curves; "cold" is
the first call (loads onnxruntime and the model), "warm" the median of the rest.
--json writes ``gap120_s`` and ``gap10_s`` (warm medians), ``gap120_cold_s`` and ``gap10_over_gap1``.
Without --model the shipped model is used, else a tiny random one
(tools/make_tiny_model.py; same layouts, toy size).
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import bpy
import numpy as np

import phasebetween_addon
from phasebetween_addon import gaps, runtime_bridge

REPO = Path(__file__).resolve().parents[1]

GAP = 120


def keyed_rig(n_gaps: int):
    """The fixture with keys only at 1, 1 + 120, ..., alternating its first and last pose; all selected."""
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.import_anim.bvh(filepath=str(REPO / "tests" / "fixtures" / "walk.bvh"), global_scale=0.01,
                            update_scene_fps=True, update_scene_duration=True)
    ob = bpy.context.object
    frames = 1.0 + GAP * np.arange(n_gaps + 1)
    for fc in gaps.channelbag_of(ob).fcurves:
        first, last = fc.keyframe_points[0].co[1], fc.keyframe_points[-1].co[1]
        values = np.where(np.arange(n_gaps + 1) % 2 == 0, first, last)
        kps = fc.keyframe_points
        kps.clear()
        kps.add(len(frames))
        kps.foreach_set("co", np.stack([frames, values], -1).astype(np.float32).ravel())
        kps.foreach_set("select_control_point", np.ones(len(frames), bool))
        fc.update()
    bpy.context.scene.frame_end = int(frames[-1])
    return ob


def time_operator(n_gaps: int, model_path: str, repeat: int) -> list[float]:
    times = []
    for _ in range(repeat):
        ob = keyed_rig(n_gaps)
        with bpy.context.temp_override(active_object=ob, object=ob):
            start = time.perf_counter()
            result = bpy.ops.phasebetween.inbetween(model_path=model_path)
            times.append(time.perf_counter() - start)
        assert result == {"FINISHED"}
    return times


def tiny_model(folder: str) -> str:
    """tools/make_tiny_model.py needs the onnx package: this interpreter's, else the dev venv's."""
    out = os.path.join(folder, "tiny.onnx")
    for python in (sys.executable, str(REPO / ".venv" / "bin" / "python")):
        if subprocess.run([python, str(REPO / "tools" / "make_tiny_model.py"), "--out", out],
                          capture_output=True).returncode == 0:
            return out
    raise SystemExit("bench_addon: no shipped model and no interpreter with `onnx` to make a tiny one: "
                     "pass --model PATH")


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--model", help="ONNX model (default: the shipped one, else a tiny random model)")
    p.add_argument("--repeat", type=int, default=5)
    p.add_argument("--json", type=Path, default=None)
    a = p.parse_args()
    if a.repeat < 2:
        p.error("--repeat must be at least 2 (the first call is the cold one)")
    res = {}
    phasebetween_addon.register()
    try:
        with tempfile.TemporaryDirectory() as tmp:
            shipped = REPO / "phasebetween_addon" / "models" / "phasebetween.onnx"
            model = a.model or (str(shipped) if shipped.is_file() else tiny_model(tmp))
            info = runtime_bridge.load_inbetweener(model).info
            runtime_bridge.forget_model()
            print(f"bpy {bpy.app.version_string}, model: {info.get('name')} ({model})")
            for n_gaps, key in ((1, f"gap{GAP}"), (10, "gap10")):
                t = time_operator(n_gaps, model, a.repeat)
                res[f"{key}_s"] = statistics.median(t[1:])
                if n_gaps == 1:
                    res[f"{key}_cold_s"] = t[0]
                print(f"{n_gaps:2d} gap(s) x {GAP} frames, 21 joints: cold {t[0]:.3f} s, "
                      f"warm median {statistics.median(t[1:]):.3f} s (min {min(t[1:]):.3f}, {len(t) - 1} runs)")
            res["gap10_over_gap1"] = res["gap10_s"] / res[f"gap{GAP}_s"]
            print(f"10 gaps / 1 gap (warm medians): {res['gap10_over_gap1']:.2f}")
    finally:
        phasebetween_addon.unregister()
    if a.json:
        a.json.parent.mkdir(parents=True, exist_ok=True)
        a.json.write_text(json.dumps({"bpy": bpy.app.version_string, **res}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    rc = main()
    sys.stdout.flush()
    if bpy.app.version < (5, 0, 0):
        os._exit(rc)
    sys.exit(rc)
