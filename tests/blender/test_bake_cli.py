"""tools/bake.py with the bpy module (a real subprocess), and the ``blender -c phasebetween`` handler."""
from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import bpy
import pytest

from tests.blender import addon_helpers as h

REPO = Path(__file__).resolve().parents[2]
BAKE = REPO / "tools" / "bake.py"
N_INSIDE = (41 - 1 - 1) + (81 - 41 - 1)


@pytest.fixture()
def shot(addon, tmp_path):
    ob = h.import_bvh("walk.bvh")
    h.keep_keys(ob, (1, 41, 81))
    path = tmp_path / "shot.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path, ob.name


def bake(*args, timeout=300):
    return subprocess.run([sys.executable, str(BAKE), "--", *map(str, args)], capture_output=True, text=True,
                          timeout=timeout, cwd=REPO)


def hips_keys(blend, name) -> list[float]:
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    fc = h.channelbag(bpy.data.objects[name]).fcurves.find('pose.bones["Hips"].location', index=1)
    return [kp.co[0] for kp in fc.keyframe_points]


def test_bakes_every_gap_into_the_output_file(shot, tiny_model, tmp_path):
    blend, name = shot
    out = tmp_path / "out" / "baked.blend"
    proc = bake("--input", blend, "--object", name, "--model", tiny_model, "--output", out)
    assert proc.returncode == 0, proc.stderr
    assert "In-betweened 2 gap(s)" in proc.stdout
    assert hips_keys(out, name) == [float(f) for f in range(1, 82)]
    assert len(hips_keys(blend, name)) == 3  # the input file is not touched


def test_positional_blend_frames_and_options(shot, tiny_model, tmp_path):
    blend, name = shot
    out = tmp_path / "part.blend"
    proc = bake(blend, "--object", name, "--frames", "30-90", "--style", "sad", "--tau", "0.2", "--no-foot-ik",
                "--floor-height", "0", "--model", tiny_model, "--output", out)
    assert proc.returncode == 0, proc.stderr
    assert hips_keys(out, name) == [1.0] + [float(f) for f in range(41, 82)]


def baked_hips(blend, name):
    """(frames 2..80, 3) the Hips location baked into ``blend``, as Blender evaluates it."""
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    cb = h.channelbag(bpy.data.objects[name])
    curves = [cb.fcurves.find('pose.bones["Hips"].location', index=i) for i in range(3)]
    return [[fc.evaluate(f) for fc in curves] for f in range(2, 81)]


def test_style_strength_from_the_flag_and_from_the_object(shot, tiny_model, tmp_path):
    """Strength 0 bakes exactly Auto's motion, by the flag or by the object's saved setting; the full style
    (the flag's default) bakes another."""
    blend, name = shot
    for out, extra in (("auto.blend", ["--style", "AUTO"]),
                       ("zero.blend", ["--style", "elderly", "--style-strength", "0"]),
                       ("full.blend", ["--style", "elderly"])):
        proc = bake(blend, "--object", name, "--model", tiny_model, "--output", tmp_path / out, *extra)
        assert proc.returncode == 0, proc.stderr
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    props = bpy.data.objects[name].phasebetween
    props.style, props.style_strength = "elderly", 0.0
    saved = tmp_path / "saved_zero.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(saved))
    proc = bake(saved, "--object", name, "--model", tiny_model, "--output", tmp_path / "object.blend")
    assert proc.returncode == 0, proc.stderr
    auto = baked_hips(tmp_path / "auto.blend", name)
    assert baked_hips(tmp_path / "zero.blend", name) == auto
    assert baked_hips(tmp_path / "object.blend", name) == auto
    assert baked_hips(tmp_path / "full.blend", name) != auto


@pytest.mark.parametrize("value", ["1.5", "-0.2", "strong"])
def test_style_strength_outside_0_1_is_a_bad_argument(shot, tiny_model, tmp_path, value):
    blend, name = shot
    proc = bake(blend, "--object", name, "--style", "elderly", "--style-strength", value, "--model", tiny_model,
                "--output", tmp_path / "x.blend")
    assert proc.returncode == 2 and "expected a number in [0, 1]" in proc.stderr
    assert not (tmp_path / "x.blend").exists()


@pytest.mark.parametrize("args,message", [
    (["--object", "Nobody"], "No object named 'Nobody'"),
    (["--style", "nonsense"], "does not know style 'nonsense'"),
    (["--frames", "50-60"], "Frames 50-60 contain no whole gap to fill: the gap(s) 41-81 reach past it"),
])
def test_failures_exit_non_zero_with_the_message(shot, tiny_model, tmp_path, args, message):
    blend, name = shot
    argv = ["--input", blend, "--object", name, "--model", tiny_model, "--output", tmp_path / "x.blend"]
    if args[0] == "--object":
        argv[3] = args[1]
    else:
        argv += args
    proc = bake(*argv)
    assert proc.returncode == 1
    assert message in proc.stderr
    assert not (tmp_path / "x.blend").exists()


def test_module_mode_needs_the_blend(tiny_model, tmp_path):
    proc = bake("--object", "walk", "--output", tmp_path / "x.blend")
    assert proc.returncode == 1 and "--input shot.blend" in proc.stderr
    proc = bake("--input", tmp_path / "missing.blend", "--object", "walk", "--output", tmp_path / "x.blend")
    assert proc.returncode == 1 and "No such .blend file" in proc.stderr
    assert bake("--object").returncode == 2


def test_cli_command_handler(shot, tiny_model, tmp_path):
    """What `blender -c phasebetween ...` calls (registered with bpy.utils.register_cli_command)."""
    from phasebetween_addon import bake_cli, registration

    assert registration._cli_handle is not None
    blend, name = shot
    out = tmp_path / "cmd.blend"
    assert bake_cli.command([str(blend), "--object", name, "--model", tiny_model, "--output", str(out)]) == 0
    assert hips_keys(out, name) == [float(f) for f in range(1, 82)]
    assert bake_cli.command(["--bogus"]) == 2


@pytest.fixture()
def dense_shot(addon, tmp_path):
    """Motion capture keyed on every frame 1..120 with the keys strictly inside 40-100 cleared."""
    ob = h.import_bvh("walk.bvh")
    h.keep_keys(ob, [f for f in range(1, 121) if not 40 < f < 100])
    path = tmp_path / "dense.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path, ob.name


def generated_frames(blend, name) -> list[float]:
    bpy.ops.wm.open_mainfile(filepath=str(blend))
    fc = h.channelbag(bpy.data.objects[name]).fcurves.find('pose.bones["Hips"].location', index=1)
    return [kp.co[0] for kp in fc.keyframe_points if kp.type == "GENERATED"]


@pytest.mark.parametrize("frames", [None, "30-110", "40-100"])
def test_dense_shot_with_one_cleared_gap(dense_shot, tiny_model, tmp_path, frames):
    blend, name = dense_shot
    out = tmp_path / "baked.blend"
    proc = bake(blend, "--object", name, "--model", tiny_model, "--output", out,
                *(["--frames", frames] if frames else []))
    assert proc.returncode == 0, proc.stderr
    assert "In-betweened 1 gap(s) (40-100)" in proc.stdout
    assert generated_frames(out, name) == [float(f) for f in range(41, 100)]
    assert hips_keys(out, name) == [float(f) for f in range(1, 121)]


def test_rebaking_a_baked_file(dense_shot, tiny_model, tmp_path):
    blend, name = dense_shot
    once, twice = tmp_path / "once.blend", tmp_path / "twice.blend"
    assert bake(blend, "--object", name, "--model", tiny_model, "--output", once).returncode == 0
    proc = bake(once, "--object", name, "--model", tiny_model, "--output", twice)
    assert proc.returncode == 0, proc.stderr
    assert "In-betweened 1 gap(s) (40-100)" in proc.stdout
    assert generated_frames(twice, name) == [float(f) for f in range(41, 100)]
    assert hips_keys(twice, name) == [float(f) for f in range(1, 121)]


def test_a_range_through_dense_keys_without_a_whole_gap(dense_shot, tiny_model, tmp_path):
    blend, name = dense_shot
    proc = bake(blend, "--object", name, "--model", tiny_model, "--output", tmp_path / "x.blend", "--frames", "50-110")
    assert proc.returncode == 1
    assert "Frames 50-110 contain no whole gap to fill: the gap(s) 40-100 reach past it: widen the range" in proc.stderr
    assert not (tmp_path / "x.blend").exists()


@pytest.mark.parametrize("where", ["file", "folder"])
def test_unwritable_output_fails_before_any_work(tmp_path, where):
    """Checked first: before the (missing) input file is opened and the (missing) model is loaded."""
    blocker = tmp_path / "a_file"
    blocker.write_text("not a folder")
    out = blocker / "baked.blend" if where == "file" else tmp_path
    proc = bake("--input", tmp_path / "missing.blend", "--object", "walk", "--model", tmp_path / "missing.onnx",
                "--output", out)
    assert proc.returncode == 1
    assert ("is a file, not a folder" if where == "file" else "is a folder: give a file name") in proc.stderr
    assert "missing" not in proc.stderr.replace(str(tmp_path), "")


def test_sparse_keys_from_the_command_line(dense_shot, tiny_model, tmp_path):
    blend, name = dense_shot
    out = tmp_path / "sparse.blend"
    proc = bake(blend, "--object", name, "--model", tiny_model, "--output", out, "--sparse")
    assert proc.returncode == 0, proc.stderr
    assert "sparse keys" in proc.stdout
    inside = generated_frames(out, name)
    assert 0 < len(inside) < 59 and all(40 < f < 100 and f == int(f) for f in inside)
