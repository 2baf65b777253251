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
                "--model", tiny_model, "--output", out)
    assert proc.returncode == 0, proc.stderr
    assert hips_keys(out, name) == [1.0] + [float(f) for f in range(41, 82)]


@pytest.mark.parametrize("args,message", [
    (["--object", "Nobody"], "No object named 'Nobody'"),
    (["--style", "nonsense"], "does not know style 'nonsense'"),
    (["--frames", "50-60"], "hold 0 keyframe"),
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
