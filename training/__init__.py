"""Offline training of PhaseBetween's model (torch): BVH -> dataset -> PAE -> phases -> MoE -> ONNX.

Nothing outside ``training/`` and ``tools/`` imports this package; ``model_runtime``
never does (tests/runtime/test_import_wall.py). ``training.data_access`` and
``training.make_split`` need no torch.
"""
