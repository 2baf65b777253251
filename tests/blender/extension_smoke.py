"""Run in a fresh bpy process (see test_extension_install.py): install the zip, enable it, in-between a BVH.

    python extension_smoke.py -- ZIP BVH     (BLENDER_USER_RESOURCES pointing at an empty folder)

Prints one line per check; exits 0 only if all passed.
"""
import importlib.util
import os
import shutil
import sys

import bpy


def main(zip_path: str, bvh: str) -> int:
    print("onnxruntime importable before install:", importlib.util.find_spec("onnxruntime") is not None)
    bpy.ops.extensions.package_install_files(filepath=zip_path, repo="user_default", enable_on_install=True)
    module = "bl_ext.user_default.phasebetween"
    print("enabled:", module in bpy.context.preferences.addons)
    if module not in bpy.context.preferences.addons:
        return 1
    import onnxruntime

    print("onnxruntime from:", onnxruntime.__file__)
    bpy.ops.import_anim.bvh(filepath=bvh, global_scale=0.01, update_scene_fps=True)
    ob = bpy.context.object
    ad = ob.animation_data
    cb = ad.action.layers[0].strips[0].channelbag(ad.action_slot)
    for fc in cb.fcurves:
        for kp in reversed(list(fc.keyframe_points)):
            if kp.co[0] not in (10.0, 50.0):
                fc.keyframe_points.remove(kp, fast=True)
        for kp in fc.keyframe_points:
            kp.select_control_point = True
    ob.phasebetween.style = "normal"
    prefs = bpy.context.preferences.addons[module].preferences
    print("threads default:", prefs.threads)
    prefs.threads = 2                                  # the user's preference must reach onnxruntime
    with bpy.context.temp_override(active_object=ob, object=ob):
        result = bpy.ops.phasebetween.inbetween()
    fc = cb.fcurves.find('pose.bones["Hips"].location', index=0)
    print("result:", result, "hips keys:", len(fc.keyframe_points))
    bridge = sys.modules[module + ".runtime_bridge"]
    print("session threads:", bridge._cache["model"].session._sess.get_session_options().intra_op_num_threads)
    print("runtime module:", bridge.retarget.__name__,
          "top-level model_runtime loaded:", "model_runtime" in sys.modules)
    # the bake command (what `blender -c phasebetween` runs) uses the preferences too: a model file and threads
    pref_model = os.path.abspath("preferred.onnx")
    shutil.copyfile(bridge._cache["key"][0], pref_model)
    prefs.model_path, prefs.threads = pref_model, 3
    bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath("shot.blend"))
    baked = sys.modules[module + ".bake_cli"].command(["shot.blend", "--object", ob.name, "--output", "baked.blend"])
    print("bake command:", baked, "model:", bridge._cache["key"][0] == pref_model,
          "threads:", bridge._cache["model"].session._sess.get_session_options().intra_op_num_threads)
    bpy.ops.preferences.addon_disable(module=module)
    return 0 if result == {"FINISHED"} and len(fc.keyframe_points) == 41 and baked == 0 else 1


if __name__ == "__main__":
    args = sys.argv[sys.argv.index("--") + 1:]
    rc = main(*args)
    sys.stdout.flush()
    os._exit(rc)  # also keeps bpy 4.5 from hanging at exit
