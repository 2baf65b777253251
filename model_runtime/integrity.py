"""A model file's weights hash: computed, checked and stamped on the raw ONNX bytes (no onnx package).

The hash is sha256 over the graph's initializers (each serialized TensorProto in file
order: name, shape, type and raw weight bytes), written as the metadata entry
``phasebetween.weights_sha256``. Only the protobuf wire format is read here: an ONNX
file is a ModelProto whose field 7 is the GraphProto (field 5: initializers) and whose
field 14 entries are the metadata (key = field 1, value = field 2).
"""
from __future__ import annotations

import hashlib

KEY_WEIGHTS_SHA256 = "phasebetween.weights_sha256"

_MODEL_GRAPH, _MODEL_METADATA = 7, 14
_GRAPH_INITIALIZER = 5
_ENTRY_KEY, _ENTRY_VALUE = 1, 2
_VARINT, _I64, _LEN, _I32 = 0, 1, 2, 5


class WireFormatError(ValueError):
    """The bytes are not a well-formed protobuf message."""


def _varint(data, pos: int) -> tuple[int, int]:
    value = shift = 0
    while True:
        if pos >= len(data) or shift > 63:
            raise WireFormatError("truncated varint")
        b = data[pos]
        pos += 1
        value |= (b & 0x7F) << shift
        if b < 0x80:
            return value, pos
        shift += 7


def _encode_varint(value: int) -> bytes:
    out = bytearray()
    while True:
        b = value & 0x7F
        value >>= 7
        if value:
            out.append(b | 0x80)
        else:
            out.append(b)
            return bytes(out)


def fields(data, start: int = 0, end: int | None = None):
    """Top-level fields of the message in data[start:end]: (number, wire type, field start, payload start, end).

    A length-delimited field's payload is data[payload start:end]; the field's own bytes are data[field start:end].
    """
    end = len(data) if end is None else end
    pos = start
    while pos < end:
        field_start = pos
        tag, pos = _varint(data, pos)
        number, wire = tag >> 3, tag & 7
        if wire == _VARINT:
            _, pos = _varint(data, pos)
            payload = field_start
        elif wire == _I64:
            payload, pos = pos, pos + 8
        elif wire == _I32:
            payload, pos = pos, pos + 4
        elif wire == _LEN:
            size, payload = _varint(data, pos)
            pos = payload + size
        else:
            raise WireFormatError(f"unsupported wire type {wire}")
        if pos > end:
            raise WireFormatError("field runs past the end of the message")
        yield number, wire, field_start, payload, pos


def initializer_spans(data) -> list[tuple[int, int]]:
    """Byte ranges [(start, end), ...] of the serialized initializers (TensorProto) of the model's graph."""
    spans = []
    for number, wire, _fs, payload, end in fields(data):
        if number == _MODEL_GRAPH and wire == _LEN:
            spans += [(p, e) for n, w, _f, p, e in fields(data, payload, end) if n == _GRAPH_INITIALIZER and w == _LEN]
    return spans


def weights_sha256(data) -> str:
    """Hex sha256 over the graph's initializers (see module doc). data: the ONNX file's bytes."""
    view = memoryview(data)
    h = hashlib.sha256()
    for start, end in initializer_spans(data):
        h.update(view[start:end])
    return h.hexdigest()


def _metadata_entries(data):
    """(key, value, field start, end) of every metadata entry of the model."""
    for number, wire, field_start, payload, end in fields(data):
        if number == _MODEL_METADATA and wire == _LEN:
            entry = {n: bytes(data[p:e]) for n, w, _f, p, e in fields(data, payload, end) if w == _LEN}
            yield (entry.get(_ENTRY_KEY, b"").decode("utf-8", "replace"),
                   entry.get(_ENTRY_VALUE, b"").decode("utf-8", "replace"), field_start, end)


def metadata(data) -> dict[str, str]:
    """The model's metadata entries {key: value} read from the file's bytes."""
    return {k: v for k, v, _s, _e in _metadata_entries(data)}


def with_metadata(data: bytes, key: str, value: str | None) -> bytes:
    """The file's bytes with the metadata entry ``key`` set to ``value`` (None: removed); all else byte-identical.

    Existing entries of that key are cut out; the new entry is appended at the end of the model
    (a repeated field may appear anywhere in a protobuf message).
    """
    out = bytearray()
    pos = 0
    for k, _v, start, end in _metadata_entries(data):
        if k == key:
            out += data[pos:start]
            pos = end
    out += data[pos:]
    if value is not None:
        entry = b"".join(_encode_varint(n << 3 | _LEN) + _encode_varint(len(s)) + s
                         for n, s in ((_ENTRY_KEY, key.encode()), (_ENTRY_VALUE, value.encode())))
        out += _encode_varint(_MODEL_METADATA << 3 | _LEN) + _encode_varint(len(entry)) + entry
    return bytes(out)


def stamped(data: bytes) -> bytes:
    """The file's bytes with its weights hash written into the metadata (replacing an older one)."""
    return with_metadata(data, KEY_WEIGHTS_SHA256, weights_sha256(data))
