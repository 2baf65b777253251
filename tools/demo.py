"""Demo: two keyed poses two seconds apart, filled by PhaseBetween, saved as a .blend and a picture.

    .venv/bin/python tools/demo.py [--bvh tests/fixtures/walk.bvh] [--keys 20 80] [--model PATH] [--out out/]

Headless (the bpy module): imports a fixture BVH with Blender's importer, keeps
only the keys at two frames of the motion (60 frames = 2 s apart by default),
runs bpy.ops.phasebetween.inbetween, and writes out/demo.blend and out/demo.png:
stick figures of the baked pose as Blender evaluates it (frame_set), the two
keys in black and generated frames in colour, side by side along the direction
of travel. Blender's renderers do not draw bones, so the picture is drawn with
matplotlib. Exit status 2 when the model has not been trained/shipped yet.
"""
from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

import bpy
import numpy as np

REPO = Path(__file__).resolve().parents[1]

SHIPPED_MODEL = REPO / "phasebetween_addon" / "models" / "phasebetween.onnx"


def keyed_armature(bvh: Path, keys: tuple[int, int]):
    """The BVH imported (training skeleton), every key deleted except those at the two frames."""
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.import_anim.bvh(filepath=str(bvh), global_scale=0.01, update_scene_fps=True, update_scene_duration=True)
    ob = bpy.context.object
    ad = ob.animation_data
    channelbag = ad.action.layers[0].strips[0].channelbag(ad.action_slot)
    for fc in channelbag.fcurves:
        for kp in reversed(list(fc.keyframe_points)):
            if int(round(kp.co[0])) not in keys:
                fc.keyframe_points.remove(kp, fast=True)
        for kp in fc.keyframe_points:
            kp.select_control_point = True
        fc.update()
    return ob


def bone_segments(ob, frame: int) -> np.ndarray:
    """World (head, tail) of every bone below the root at a frame, as Blender evaluates it -> (B, 2, 3)."""
    bpy.context.scene.frame_set(frame)
    mw = np.array(ob.matrix_world)
    segs = np.array([[tuple(pb.head), tuple(pb.tail)] for pb in ob.pose.bones if pb.parent is not None])
    return segs @ mw[:3, :3].T + mw[:3, 3]


def draw(ob, keys: tuple[int, int], path: Path, n_frames: int = 9) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    frames = np.linspace(keys[0], keys[1], n_frames).round().astype(int)
    poses = {f: bone_segments(ob, f) for f in frames}
    travel = poses[frames[-1]][:, 0, :2].mean(0) - poses[frames[0]][:, 0, :2].mean(0)
    axis = travel / max(np.linalg.norm(travel), 1e-6)
    spacing = 0.6  # metres between figures beyond the travel itself
    fig, ax = plt.subplots(figsize=(2 + 1.4 * n_frames, 3.6), dpi=110)
    colours = plt.cm.viridis(np.linspace(0.1, 0.9, n_frames))
    for k, f in enumerate(frames):
        segs = poses[f]
        x = segs[..., :2] @ axis + k * spacing
        z = segs[..., 2]
        key = f in keys
        for (x0, x1), (z0, z1) in zip(x, z, strict=False):
            ax.plot([x0, x1], [z0, z1], color="black" if key else colours[k], lw=2.2 if key else 1.6)
        ax.text(x.mean(), -0.12, f"{'key ' if key else ''}{f}", ha="center", fontsize=8)
    ax.set_aspect("equal")
    ax.axis("off")
    ax.set_title(f"PhaseBetween: frames {keys[0]}-{keys[1]} filled ({(keys[1] - keys[0]) / 30:.1f} s at 30 fps)")
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--bvh", type=Path, default=REPO / "tests" / "fixtures" / "walk.bvh")
    p.add_argument("--keys", type=int, nargs=2, default=(20, 80), metavar=("START", "END"))
    p.add_argument("--model", type=Path, help="ONNX model (default: the shipped one)")
    p.add_argument("--out", type=Path, default=REPO / "out")
    a = p.parse_args()
    model = a.model or SHIPPED_MODEL
    if not model.is_file():
        print(f"demo: the model has not been trained/shipped yet ({model} does not exist). Train and export it "
              "(see README.md), or try the demo with a test model: --model PATH from tools/make_tiny_model.py.",
              file=sys.stderr)
        return 2
    import phasebetween_addon

    phasebetween_addon.register()
    try:
        ob = keyed_armature(a.bvh, tuple(a.keys))
        with bpy.context.temp_override(active_object=ob, object=ob):
            result = bpy.ops.phasebetween.inbetween(model_path=str(model))
        if result != {"FINISHED"}:
            return 1
        a.out.mkdir(parents=True, exist_ok=True)
        blend, png = a.out / "demo.blend", a.out / "demo.png"
        draw(ob, tuple(a.keys), png)
        bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    finally:
        phasebetween_addon.unregister()
    print(f"wrote {blend}\nwrote {png}")
    return 0


if __name__ == "__main__":
    rc = main()
    sys.stdout.flush()
    sys.stderr.flush()
    if bpy.app.version < (5, 0, 0):
        os._exit(rc)
    sys.exit(rc)
