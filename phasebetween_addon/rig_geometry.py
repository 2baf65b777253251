"""An armature's hierarchy and rest heads/tails for detection by structure (``model_runtime.rigs.structure``),
and the floor its rest pose stands on.

    read_rig_geometry(obj) -> rigs.RigGeometry   # bones in ``obj.data.bones`` order, world space, up = +Z
    rest_floor_z(obj, foot_bones) -> float       # world height of the rest pose's soles
    canonical_floor(obj, retargeter, z) -> float | None   # a world floor height -> GapRequest.floor_height
    floor_warnings(requests, gap_list, retargeter) -> tuple[str, ...]   # a floor set far from the keys' feet

World space, so an armature whose data is Y up (an FBX import rotated by its object) is read standing.
"""
from __future__ import annotations

import numpy as np

from .runtime_bridge import floor, quat, rigs, skeleton


def read_rig_geometry(obj) -> "rigs.RigGeometry":
    bones = list(obj.data.bones)
    index = {b.name: i for i, b in enumerate(bones)}
    parents = [index[b.parent.name] if b.parent is not None else -1 for b in bones]
    M = np.array(obj.matrix_world, dtype=np.float64)
    heads = np.array([tuple(b.head_local) for b in bones], np.float64) @ M[:3, :3].T + M[:3, 3]
    tails = np.array([tuple(b.tail_local) for b in bones], np.float64) @ M[:3, :3].T + M[:3, 3]
    return rigs.RigGeometry(tuple(b.name for b in bones), tuple(parents), heads, tails, np.array([0.0, 0.0, 1.0]))


def _deformed_meshes(obj):
    return [o for o in obj.children_recursive if o.type == "MESH" and len(o.data.vertices)
            and any(m.type == "ARMATURE" and m.object == obj for m in o.modifiers)]


def rest_floor_z(obj, foot_bones) -> float:
    """World height of the floor the armature's rest pose stands on: the lowest vertex of the meshes it deforms
    (their rest shape), else the lowest head or tail of ``foot_bones`` (the mapped feet and toes)."""
    lows = []
    for mesh in _deformed_meshes(obj):
        co = np.empty(3 * len(mesh.data.vertices), np.float64)
        mesh.data.vertices.foreach_get("co", co)
        M = np.array(mesh.matrix_world, dtype=np.float64)
        lows.append(float((co.reshape(-1, 3) @ M[2, :3] + M[2, 3]).min()))
    if lows:
        return min(lows)
    M = np.array(obj.matrix_world, dtype=np.float64)
    ends = [tuple(getattr(obj.data.bones[b], end)) for b in foot_bones if b in obj.data.bones
            for end in ("head_local", "tail_local")]
    return float((np.array(ends, np.float64) @ M[2, :3] + M[2, 3]).min()) if ends else float(M[2, 3])


def canonical_floor(obj, retargeter, z: float | None) -> float | None:
    """A floor at world height ``z`` -> the runtime's canonical floor height (``GapRequest.floor_height``):
    its height above the rest pose's floor (:func:`rest_floor_z`) in canonical metres, as the retargeter puts
    the rest pose's feet on the canonical floor. None stays None."""
    if z is None:
        return None
    bones = [retargeter.rig_map.bones[j] for j in ("Foot_L", "Foot_R", "Toes_L", "Toes_R")]
    rest = rest_floor_z(obj, [b for b in bones if b])
    return retargeter.height_to_canonical(z) - retargeter.height_to_canonical(rest)


FAR_FLOOR = 0.05
"""A floor height set more than this (canonical m) from the floor a gap's keys stand on gets a warning."""


def floor_warnings(requests, gap_list, retargeter) -> tuple[str, ...]:
    """A warning per gap whose requested floor (``GapRequest.floor_height``) is more than :data:`FAR_FLOOR` from
    the floor its keys stand on: the feet are lifted onto it, or lowered to it as far as the legs reach."""
    S = skeleton.SKELETON
    out = []
    for (a, b), req in zip(gap_list, requests, strict=True):
        if req.floor_height is None:
            continue
        keys = [quat.fk(q, p, S.offsets, S.parents)[0] for q, p in
                ((req.start_local_rot, req.start_hips_pos), (req.target_local_rot, req.target_hips_pos))]
        own = floor.keys_floor(np.stack(keys))
        if own is None or abs(req.floor_height - own) <= FAR_FLOOR:
            continue
        d = (req.floor_height - own) / retargeter.scale          # scene units
        where = "above" if d > 0 else "below"
        then = "the feet are lifted onto it" if d > 0 else "planted feet are lowered to it as far as the legs reach"
        out.append(f"Floor Height is {abs(d):.3g} m {where} the floor the keys stand on in the gap {a:g}-{b:g}: "
                   f"{then}. Turn Floor Height off to use the keys' floor.")
    return tuple(out)
