"""bpy side of retargeting: an armature's rest data, its rig map (stored on the armature), its Retargeter.

    read_rig_rest(obj, bone_names=None) -> retarget.RigRest       # rest matrices + object matrix_world
    read_pose_matrices(obj, frames, bone_names=None) -> (F, B, 4, 4)   # evaluated PoseBone.matrix (frame_set)
    load_rig_map(obj) -> rigs.RigMap | None                        # what is stored on obj.data
    store_rig_map(obj, rig_map)                                    # writes obj.data.phasebetween_rig
    rig_map_for_preset(obj, preset) -> rigs.RigMap                 # "AUTO" = detect, else a named preset
    rig_map_issues(obj) -> (missing_required, absent_bones)         # what the Rig panel flags in red
    make_retargeter(obj, rest=None) -> retarget.Retargeter         # stored or detected map, the rig's rest
    retargeter(rig_map, rest) -> retarget.Retargeter               # how the add-on makes every Retargeter

The rig map lives on the Armature data block (``Armature.phasebetween_rig``: a preset name and one
(joint, bone) item per canonical joint), so it is saved in the .blend and shared by objects that share
the armature. Register with :data:`RIG_CLASSES` / :func:`register` (property groups first).

Which module: this one for the rig (rest, rig map, Retargeter) and for the pose as Blender evaluates it
(``read_pose_matrices``: constraints, drivers, NLA; read by the control-rig fill, whose bones follow
constraints); :mod:`.armature_io` for the action's keys, evaluated from the F-curves without changing the
frame (what the fill reads and writes).
"""
from __future__ import annotations

import bpy
import numpy as np

from .rig_geometry import read_rig_geometry
from .runtime_bridge import InputError, retarget, rigs, skeleton

SKELETON = skeleton.SKELETON

# ------------------------------------------------------------------ rest and poses
def _bones_in_order(obj, bone_names):
    if obj is None or obj.type != "ARMATURE":
        raise InputError("Select an armature object (the character to in-between).")
    if bone_names is None:
        return list(obj.pose.bones)
    try:
        return [obj.pose.bones[n] for n in bone_names]
    except KeyError as exc:
        raise InputError(f"Armature '{obj.name}' has no bone {exc}; re-read the rig.") from None


def read_rig_rest(obj, bone_names=None, update: bool = True) -> "retarget.RigRest":
    """Armature object -> RigRest (bones in ``bone_names`` order, default ``obj.pose.bones`` order).

    update: refresh ``matrix_world`` first (it is stale after a Python edit until a depsgraph update).
    """
    pbs = _bones_in_order(obj, bone_names)
    if update:
        bpy.context.view_layer.update()
    names = tuple(pb.name for pb in pbs)
    index = {n: i for i, n in enumerate(names)}
    parents = []
    for pb in pbs:
        if pb.parent is not None and pb.parent.name not in index:
            raise InputError(f"Bone '{pb.name}' has parent '{pb.parent.name}' outside the bones read.")
        parents.append(index[pb.parent.name] if pb.parent is not None else -1)
    rest = np.array([np.array(pb.bone.matrix_local, dtype=np.float64) for pb in pbs])
    connected = tuple(bool(pb.bone.use_connect) for pb in pbs)
    return retarget.RigRest(names, tuple(parents), rest, np.array(obj.matrix_world, dtype=np.float64), connected)


def read_pose_matrices(obj, frames, bone_names=None) -> np.ndarray:
    """Evaluated armature-space pose (constraints, drivers, NLA included) at scene frames -> (F, B, 4, 4).

    Uses ``scene.frame_set`` (fractional frames as subframes) and restores the current frame.
    """
    pbs = _bones_in_order(obj, bone_names)
    scene = bpy.context.scene
    keep = (scene.frame_current, scene.frame_subframe)
    all_names = [pb.name for pb in obj.pose.bones]
    pick = [all_names.index(pb.name) for pb in pbs]
    buf = np.empty(len(all_names) * 16, np.float32)
    out = np.empty((len(frames), len(pbs), 4, 4))
    try:
        for i, f in enumerate(frames):
            whole = int(np.floor(f))
            scene.frame_set(whole, subframe=float(f) - whole)
            obj.pose.bones.foreach_get("matrix", buf)
            out[i] = buf.reshape(-1, 4, 4).transpose(0, 2, 1)[pick]   # memory is column-major
    finally:
        scene.frame_set(keep[0], subframe=keep[1])
    return out


# ------------------------------------------------------------------ rig map storage
def _bone_edited(self, _context):
    """A joint's bone was edited (panel or Python): the map is no longer a preset's."""
    owner = getattr(self.id_data, "phasebetween_rig", None)
    if owner is not None and owner.preset and owner.preset != "custom":
        owner.preset = "custom"
    if self.confidence < 1.0:
        self.confidence = 1.0   # the user's pick


class PHASEBETWEEN_PG_rig_joint(bpy.types.PropertyGroup):
    joint: bpy.props.StringProperty(name="Joint", description="Canonical joint of the model's skeleton")
    bone: bpy.props.StringProperty(
        name="Bone", update=_bone_edited,
        description="Bone of this armature that plays the joint (empty: none; required joints must be mapped)")
    confidence: bpy.props.FloatProperty(
        name="Confidence", default=1.0, min=0.0, max=1.0,
        description="How sure detection by structure was of this bone (1: a name preset or the user's pick)")


class PHASEBETWEEN_PG_rig_map(bpy.types.PropertyGroup):
    preset: bpy.props.StringProperty(name="Rig Preset", description="Rig family the map came from, or 'custom'")
    joints: bpy.props.CollectionProperty(type=PHASEBETWEEN_PG_rig_joint)
    summary: bpy.props.StringProperty(name="Detection", description="What detection found, and how sure it is")


RIG_CLASSES = (PHASEBETWEEN_PG_rig_joint, PHASEBETWEEN_PG_rig_map)
"""Register in this order, before anything pointing at them."""


def register() -> None:
    for cls in RIG_CLASSES:
        bpy.utils.register_class(cls)
    bpy.types.Armature.phasebetween_rig = bpy.props.PointerProperty(type=PHASEBETWEEN_PG_rig_map)


def unregister() -> None:
    del bpy.types.Armature.phasebetween_rig
    for cls in reversed(RIG_CLASSES):
        bpy.utils.unregister_class(cls)


def _armature(obj):
    if obj is None or obj.type != "ARMATURE":
        raise InputError("Select an armature object (the character to in-between).")
    return obj.data


def load_rig_map(obj) -> "rigs.RigMap | None":
    """The rig map stored on the armature, or None when none was stored."""
    store = _armature(obj).phasebetween_rig
    if not store.preset:
        return None
    bones = {it.joint: (it.bone or None) for it in store.joints if it.joint in SKELETON.names}
    confidence = None
    if store.preset == rigs.STRUCTURE:
        confidence = {it.joint: it.confidence for it in store.joints if it.bone and it.joint in SKELETON.names}
    return rigs.RigMap(store.preset, bones, confidence)


def store_rig_map(obj, rig_map: "rigs.RigMap") -> None:
    """Write the rig map on the armature (one item per canonical joint, in skeleton order)."""
    store = _armature(obj).phasebetween_rig
    store.joints.clear()
    for joint in SKELETON.names:
        item = store.joints.add()
        item.joint = joint
        item.bone = rig_map.bones[joint] or ""
        item.confidence = (rig_map.confidence or {}).get(joint, 1.0)
    store.preset = rig_map.preset
    store.summary = rig_map.summary()


_detected: dict = {}
"""Object pointer -> (fingerprint, RigMap) of its last detection: what the Rig panel shows before a map is stored."""


def _fingerprint(obj) -> tuple:
    """What detection reads: the bone names and hierarchy, their rest heads and tails, the object's matrix."""
    bones = _armature(obj).bones
    heads, tails = np.empty(3 * len(bones), np.float32), np.empty(3 * len(bones), np.float32)
    bones.foreach_get("head_local", heads)
    bones.foreach_get("tail_local", tails)
    names = tuple((b.name, b.parent.name if b.parent else "") for b in bones)
    return names, heads.tobytes(), tails.tobytes(), np.array(obj.matrix_world, np.float64).tobytes()


def detect_rig_map(obj) -> "rigs.RigMap":
    """The best name preset; by structure (hierarchy and rest pose) where no preset maps every required joint.

    Remembered while the armature is unchanged (:func:`cached_detection`).
    """
    key = _fingerprint(obj)
    found = _detected.get(obj.as_pointer())
    if found is not None and found[0] == key:
        return found[1]
    rig_map = rigs.detect([b.name for b in _armature(obj).bones], read_rig_geometry(obj))
    _detected[obj.as_pointer()] = (key, rig_map)
    return rig_map


def cached_detection(obj) -> "rigs.RigMap | None":
    """The last detection of this armature while it is unchanged, else None; never detects (safe while drawing)."""
    found = _detected.get(obj.as_pointer())
    return found[1] if found is not None and found[0] == _fingerprint(obj) else None


AUTO_PRESET = "AUTO"


def rig_map_for_preset(obj, preset: str = AUTO_PRESET) -> "rigs.RigMap":
    """The rig map of a named preset (``rigs.PRESETS``) for this armature; ``"AUTO"``: the best-matching one."""
    if preset == AUTO_PRESET:
        return detect_rig_map(obj)
    try:
        return rigs.map_with_preset(preset, [b.name for b in _armature(obj).bones])
    except ValueError as exc:
        raise InputError(str(exc)) from None


def preset_items() -> list[tuple[str, str, str]]:
    """EnumProperty items: Auto-detect, then every known rig family."""
    return [(AUTO_PRESET, "Auto-detect", "The rig family whose bone names match best; where none fits, "
                                         "the humanoid found from the hierarchy and rest pose")] + [
        (p.name, p.label, f"Map the joints with the {p.label} name table") for p in rigs.PRESETS]


def rig_map_issues(obj) -> tuple[list[str], list[tuple[str, str]]]:
    """Problems of the stored map: required joints without a bone (skeleton order), and (joint, bone)
    pairs naming a bone the armature does not have.  Nothing stored: both empty."""
    store = _armature(obj).phasebetween_rig
    if not store.preset:
        return [], []
    bones = obj.data.bones
    mapped = {it.joint: it.bone for it in store.joints}
    missing = [j for j in rigs.REQUIRED_JOINTS if not mapped.get(j)]
    absent = [(it.joint, it.bone) for it in store.joints if it.bone and it.bone not in bones]
    return missing, absent


RIG_FEET = "stance"
"""A rig's rest feet are read as planted flat (model_runtime.retarget.STANCE_PITCH_DEG)."""


def retargeter(rig_map: "rigs.RigMap", rest: "retarget.RigRest", feet: str = RIG_FEET) -> "retarget.Retargeter":
    """The runtime's Retargeter as every fill uses it: the rig's rest feet read as planted (RIG_FEET).

    ``feet="aligned"`` is the runtime's other mode, which no fill uses (tests compare the two).
    """
    return retarget.Retargeter(rig_map, rest, feet=feet)


def make_retargeter(obj, rest: "retarget.RigRest | None" = None, feet: str = RIG_FEET) -> "retarget.Retargeter":
    """The armature's Retargeter: the rig map stored on it, else auto-detected (not stored); ``rest`` default
    ``read_rig_rest(obj)``.

    Raises InputError (required joints unmapped, ...) with a message naming the joints.
    """
    rig_map = load_rig_map(obj) or detect_rig_map(obj)
    if rig_map.missing_required:
        raise InputError(
            f"Armature '{obj.name}': no bone is mapped to {', '.join(rig_map.missing_required)} "
            f"(rig preset '{rig_map.preset}'). Pick the bones in the PhaseBetween panel (Rig) and try again."
        )
    return retargeter(rig_map, read_rig_rest(obj) if rest is None else rest, feet)
