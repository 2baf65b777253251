"""Headless batch baking: one argument parser for ``tools/bake.py`` and ``blender -c phasebetween``.

    blender -b shot.blend --python tools/bake.py -- --object Rig --output out.blend [options]
    python tools/bake.py -- --input shot.blend --object Rig --output out.blend [options]   # bpy module
    python tools/bake.py -- shot.blend --object Rig --output out.blend                      # same, positional
    blender -c phasebetween shot.blend --object Rig --output out.blend [options]           # extension installed

Without ``--frames`` every gap of the action is filled (see gap_rules); the output path is checked first.
Exit status 0 on success, 1 on a refusal or error (message on stderr), 2 on bad arguments.
"""
from __future__ import annotations

import argparse
import os
import re
import sys

import bpy

from . import cli_checks, pipeline, settings
from .runtime_bridge import DEFAULT_THREADS, PhaseBetweenError


_RANGE = re.compile(r"^\s*(-?\d+(?:\.\d*)?)\s*-\s*(-?\d+(?:\.\d*)?)\s*$")


def _frame_range(text: str) -> tuple[float, float]:
    match = _RANGE.match(text)
    if not match or float(match[2]) <= float(match[1]):
        raise argparse.ArgumentTypeError(f"expected START-END with START < END, got {text!r}")
    return float(match[1]), float(match[2])


def _unit(text: str) -> float:
    try:
        x = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1], got {text!r}") from None
    if not 0.0 <= x <= 1.0:
        raise argparse.ArgumentTypeError(f"expected a number in [0, 1], got {text!r}")
    return x


def build_parser(prog: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=prog, description="Fill keyframe gaps of an armature with PhaseBetween and save.")
    p.add_argument("blend", nargs="?", help="the .blend to open (same as --input)")
    p.add_argument("--input", help="the .blend to open (needed with the bpy module; the blender binary opens its own)")
    p.add_argument("--object", required=True, help="name of the armature object")
    p.add_argument("--frames", type=_frame_range,
                   help="only the gaps lying within START-END (scene frames; default: every gap)")
    p.add_argument("--style", help="AUTO or a style id of the model (default: the object's setting or AUTO)")
    p.add_argument("--style-strength", type=_unit, metavar="S",
                   help="how much of the style is blended in, 0..1 (default: the object's setting or 1)")
    p.add_argument("--tau", type=float, help="path blend 0..1 (default: the object's setting or 0.5)")
    p.add_argument("--path", help="name of a curve object the root should follow")
    p.add_argument("--no-foot-ik", action="store_true", help="turn off the foot IK pass")
    p.add_argument("--floor-height", type=float, metavar="Z",
                   help="world height of the floor the feet stand on (default: the object's setting, else the "
                        "floor the keys stand on)")
    p.add_argument("--sparse", action="store_true",
                   help="few Bezier keys per channel within the tolerances (default: the object's setting)")
    p.add_argument("--model",
                   help="ONNX model file (default: the add-on's Model File preference, else the shipped model)")
    p.add_argument("--threads", type=int,
                   help=f"onnxruntime threads (default: the add-on's Threads preference, else {DEFAULT_THREADS})")
    p.add_argument("--output", required=True, help="where to save the result (.blend)")
    return p


def _settings(obj, args) -> pipeline.InbetweenSettings:
    """The flags given; the object's settings and the add-on preferences for the others (settings.py)."""
    return settings.inbetween_settings(
        obj, bpy.context, model_path=args.model, threads=args.threads, style=args.style or None,
        style_strength=args.style_strength, tau=args.tau, path_object=args.path or None,
        foot_ik=False if args.no_foot_ik else None, key_mode="SPARSE" if args.sparse else None,
        floor_height=args.floor_height,
        frame_range=args.frames or (float("-inf"), float("inf")))


def _open(blend: str | None) -> None:
    if blend:
        if not os.path.isfile(blend):
            raise PhaseBetweenError(f"No such .blend file: {blend}")
        if os.path.abspath(blend) != os.path.abspath(bpy.data.filepath or ""):
            bpy.ops.wm.open_mainfile(filepath=os.path.abspath(blend))
    elif not bpy.data.filepath:
        raise PhaseBetweenError("No .blend file is open: pass it as --input shot.blend (or as the first argument).")


def run(argv: list[str], prog: str = "bake") -> int:
    args = build_parser(prog).parse_args(argv)
    try:
        cli_checks.check_output(args.output)
        _open(args.input or args.blend)
        obj = bpy.data.objects.get(args.object)
        if obj is None:
            armatures = sorted(o.name for o in bpy.data.objects if o.type == "ARMATURE")
            raise PhaseBetweenError(f"No object named {args.object!r}; "
                                    f"armatures in the file: {', '.join(armatures) or 'none'}.")
        scene = bpy.context.scene if obj.name in bpy.context.scene.objects else obj.users_scene[0]
        summary = pipeline.inbetween(obj, scene, _settings(obj, args), depsgraph=bpy.context.evaluated_depsgraph_get())
        os.makedirs(os.path.dirname(os.path.abspath(args.output)), exist_ok=True)
        bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath(args.output), copy=True)
    except PhaseBetweenError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 1
    for warning in summary.warnings:
        print(f"{prog}: warning: {warning}", file=sys.stderr)
    print(f"{summary.message()}; saved {args.output}")
    return 0


def script_argv(argv: list[str]) -> list[str]:
    """The arguments after ``--`` (both the blender binary and ``python script.py -- ...`` put them there)."""
    return argv[argv.index("--") + 1:] if "--" in argv else []


def command(argv: list[str]) -> int:
    """``blender -c phasebetween ARGS``: Blender passes the arguments after the command id."""
    try:
        return run(list(argv), prog="blender -c phasebetween")
    except SystemExit as exc:  # argparse: --help or bad arguments
        return int(exc.code or 0)
