"""Declarative feature layouts: ordered tables of named slots.

A :class:`Layout` derives every offset, the total width, named slices,
pack/unpack and a fingerprint from its rows; no other code writes an offset
as a number.  A slot holds ``count`` items of ``width`` values each (for
example 20 joints x 3 position values), expressed in a named ``space``.
"""
from __future__ import annotations

import dataclasses
import hashlib
import json

import numpy as np


@dataclasses.dataclass(frozen=True)
class Slot:
    name: str       # unique within the layout, e.g. "state.pos"
    count: int      # number of items (keys, joints, ...)
    width: int      # values per item
    space: str      # the frame the values are expressed in (documentation + fingerprint)
    items: str = ""  # what the items are, e.g. "joints", "keys", "keys x channels"

    @property
    def size(self) -> int:
        return self.count * self.width


class Layout:
    """An ordered tuple of slots with derived offsets."""

    def __init__(self, name: str, slots: tuple[Slot, ...]):
        names = [s.name for s in slots]
        if len(set(names)) != len(names):
            raise ValueError(f"duplicate slot names in layout {name}")
        self.name = name
        self.slots = tuple(slots)
        self._offsets = {}
        off = 0
        for s in self.slots:
            self._offsets[s.name] = off
            off += s.size
        self.size = off

    def __len__(self) -> int:
        return self.size

    def slot(self, name: str) -> Slot:
        for s in self.slots:
            if s.name == name:
                return s
        raise KeyError(f"layout {self.name} has no slot {name!r}")

    def slice(self, *names: str) -> slice:
        """Contiguous slice covering the named slots (which must be adjacent), or a prefix group.

        ``slice("phase")`` covers every slot whose name is "phase" or starts with "phase.".
        """
        chosen = [s for s in self.slots if any(s.name == n or s.name.startswith(n + ".") for n in names)]
        if not chosen:
            raise KeyError(f"layout {self.name} has no slots {names}")
        idx = [self.slots.index(s) for s in chosen]
        if idx != list(range(idx[0], idx[-1] + 1)):
            raise ValueError(f"slots {names} are not contiguous in {self.name}")
        start = self._offsets[chosen[0].name]
        return slice(start, start + sum(s.size for s in chosen))

    def pack(self, values: dict[str, np.ndarray]) -> np.ndarray:
        """dict name -> array (..., count, width) -> (..., size) float32."""
        missing = [s.name for s in self.slots if s.name not in values]
        extra = [k for k in values if k not in self._offsets]
        if missing or extra:
            raise KeyError(f"pack {self.name}: missing {missing}, unknown {extra}")
        s0 = self.slots[0]
        batch_shape = np.shape(values[s0.name])[:-2]
        out = np.empty(tuple(batch_shape) + (self.size,), dtype=np.float32)
        for s in self.slots:
            v = np.asarray(values[s.name], dtype=np.float32)
            if v.shape != tuple(batch_shape) + (s.count, s.width):
                raise ValueError(f"pack {self.name}.{s.name}: shape {v.shape}, expected (..., {s.count}, {s.width})")
            o = self._offsets[s.name]
            out[..., o:o + s.size] = v.reshape(tuple(batch_shape) + (s.size,))
        return out

    def unpack(self, x: np.ndarray) -> dict[str, np.ndarray]:
        """(..., size) -> dict name -> (..., count, width) views."""
        if x.shape[-1] != self.size:
            raise ValueError(f"{self.name}: expected width {self.size}, got {x.shape[-1]}")
        out = {}
        for s in self.slots:
            o = self._offsets[s.name]
            out[s.name] = x[..., o:o + s.size].reshape(x.shape[:-1] + (s.count, s.width))
        return out

    def get(self, x: np.ndarray, name: str) -> np.ndarray:
        s = self.slot(name)
        o = self._offsets[name]
        return x[..., o:o + s.size].reshape(x.shape[:-1] + (s.count, s.width))

    def offset(self, name: str) -> int:
        return self._offsets[name]

    def as_dict(self) -> dict:
        return {"name": self.name, "size": self.size, "slots": [dataclasses.asdict(s) for s in self.slots]}

    def fingerprint(self) -> str:
        return hashlib.sha256(json.dumps(self.as_dict(), sort_keys=True).encode()).hexdigest()[:16]

    def describe(self) -> str:
        rows = [f"{self.name} ({self.size})"]
        for s in self.slots:
            o = self._offsets[s.name]
            rows.append(f"  {o:5d}-{o + s.size - 1:5d}  {s.name:24s} {s.count:3d} x {s.width:2d}  [{s.space}]")
        return "\n".join(rows)


def diff(a: dict, b: dict) -> list[str]:
    """Human-readable differences between two ``Layout.as_dict()`` descriptions."""
    out = []
    sa = {s["name"]: s for s in a.get("slots", [])}
    sb = {s["name"]: s for s in b.get("slots", [])}
    for n in sa:
        if n not in sb:
            out.append(f"slot {n!r} only in the model")
        elif sa[n] != sb[n]:
            out.append(f"slot {n!r} differs: model {sa[n]} vs code {sb[n]}")
    for n in sb:
        if n not in sa:
            out.append(f"slot {n!r} only in the code")
    if not out and [s["name"] for s in a["slots"]] != [s["name"] for s in b["slots"]]:
        out.append("slot order differs")
    return out
