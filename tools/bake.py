"""Batch-bake PhaseBetween in-betweens into a .blend, headless.

    blender -b shot.blend --python tools/bake.py -- --object Rig --output out.blend [options]
    python tools/bake.py -- --input shot.blend --object Rig --output out.blend [options]   # bpy module
    python tools/bake.py -- shot.blend --object Rig --output out.blend [options]           # positional .blend

Options: --frames A-B (only gaps between keys inside A..B; default: every gap of
the action), --style S, --style-strength S (0..1), --tau T, --path CURVE, --no-foot-ik, --model PATH,
--threads N. With the bpy module nothing is opened for you: give the .blend as
--input or as the first argument. Exit status 0 on success, 1 on failure (the
message is on stderr), 2 on bad arguments. With the extension installed,
``blender -c phasebetween shot.blend --object Rig --output out.blend`` does the same.

The script uses the installed extension when Blender has it enabled, else the
repository's phasebetween_addon + model_runtime.
"""
from __future__ import annotations

import importlib
import os
import sys
from pathlib import Path

import bpy


def _addon():
    """(package, registered_here): the enabled extension, else the repository's add-on (registered now)."""
    for name, module in list(sys.modules.items()):
        if name.startswith("bl_ext.") and name.endswith(".phasebetween") and module is not None:
            return module, False
    repo = str(Path(__file__).resolve().parents[1])
    if repo not in sys.path:
        sys.path.insert(0, repo)
    package = importlib.import_module("phasebetween_addon")
    package.register()  # so the settings and rig map stored on the armature are read
    return package, True


def main() -> int:
    package, registered_here = _addon()
    bake_cli = importlib.import_module(package.__name__ + ".bake_cli")
    try:
        return bake_cli.run(bake_cli.script_argv(sys.argv), prog="bake.py")
    except SystemExit as exc:  # argparse: --help or bad arguments
        return int(exc.code or 0)
    finally:
        if registered_here:
            package.unregister()


if __name__ == "__main__":
    rc = main()
    sys.stdout.flush()
    sys.stderr.flush()
    if bpy.app.binary_path == "" and bpy.app.version < (5, 0, 0):
        os._exit(rc)  # bpy 4.5 as a module can hang at interpreter exit
    sys.exit(rc)
