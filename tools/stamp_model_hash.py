"""Write a model's weights hash into its metadata, changing nothing else in the file.

    python tools/stamp_model_hash.py [MODEL.onnx ...]    # default: phasebetween_addon/models/phasebetween.onnx

Only the metadata entry ``phasebetween.weights_sha256`` is (re)written (model_runtime.integrity):
every other byte, the weights included, stays as it was, which is checked before the file is replaced.
"""
from __future__ import annotations

import argparse
import os
import pathlib
import sys

from model_runtime import integrity

REPO = pathlib.Path(__file__).resolve().parents[1]

DEFAULT_MODEL = REPO / "phasebetween_addon" / "models" / "phasebetween.onnx"


def stamp(path: pathlib.Path) -> str:
    """Stamp ``path`` in place; returns the hash."""
    data = path.read_bytes()
    new = integrity.stamped(data)
    spans_old, spans_new = integrity.initializer_spans(data), integrity.initializer_spans(new)
    if [data[a:b] for a, b in spans_old] != [new[a:b] for a, b in spans_new]:
        raise SystemExit(f"{path}: the weights would change; not written")
    if integrity.with_metadata(new, integrity.KEY_WEIGHTS_SHA256, None) != \
            integrity.with_metadata(data, integrity.KEY_WEIGHTS_SHA256, None):
        raise SystemExit(f"{path}: more than the hash entry would change; not written")
    tmp = path.with_suffix(".stamping.tmp")
    tmp.write_bytes(new)
    os.replace(tmp, path)
    return integrity.metadata(new)[integrity.KEY_WEIGHTS_SHA256]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("models", nargs="*", type=pathlib.Path, default=[DEFAULT_MODEL])
    for path in ap.parse_args(argv).models:
        print(f"{path}: {integrity.KEY_WEIGHTS_SHA256} = {stamp(path)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
