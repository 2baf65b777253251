"""An armature's hierarchy and rest heads/tails for detection by structure (``model_runtime.rigs.structure``).

    read_rig_geometry(obj) -> rigs.RigGeometry   # bones in ``obj.data.bones`` order, world space, up = +Z

World space, so an armature whose data is Y up (an FBX import rotated by its object) is read standing.
"""
from __future__ import annotations

import numpy as np

from .runtime_bridge import rigs


def read_rig_geometry(obj) -> "rigs.RigGeometry":
    bones = list(obj.data.bones)
    index = {b.name: i for i, b in enumerate(bones)}
    parents = [index[b.parent.name] if b.parent is not None else -1 for b in bones]
    M = np.array(obj.matrix_world, dtype=np.float64)
    heads = np.array([tuple(b.head_local) for b in bones], np.float64) @ M[:3, :3].T + M[:3, 3]
    tails = np.array([tuple(b.tail_local) for b in bones], np.float64) @ M[:3, :3].T + M[:3, 3]
    return rigs.RigGeometry(tuple(b.name for b in bones), tuple(parents), heads, tails, np.array([0.0, 0.0, 1.0]))
