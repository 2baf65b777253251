"""The training skeleton's own names (a BVH of the training data imported by Blender's importer)."""
from ..skeleton import SKELETON
from .preset import RigPreset

PRESET = RigPreset(
    name="canonical",
    label="PhaseBetween / training BVH",
    candidates={n: (n,) for n in SKELETON.names},
)
