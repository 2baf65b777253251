"""Offline training of PhaseBetween's model (torch): BVH -> dataset -> PAE -> phases -> MoE -> ONNX.

Only ``evaluation/``, ``tools/`` and the tests import this package; ``model_runtime``
and the add-on never do, and it never imports ``evaluation`` (tests/runtime/test_import_wall.py).
``training.bvh``, ``training.data_access``, ``training.make_split`` and ``training.style_recogniser``
need no torch.
"""
