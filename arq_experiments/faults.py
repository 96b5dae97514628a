"""Fault injection on the wires between the simulator and the companion (issue 12's fault suite).

`ByteCorruption` describes what a bad serial line does to the Nano's stream, per byte that crosses it:
a random bit flipped (EMI, a marginal baud clock), a random byte inserted (noise on an idle line
read as a start bit), a stray sync word A5 5A inserted (the worst case for a framing decoder: a
plausible frame start inside a good frame). `CorruptingRelay` applies it to a byte stream, seeded,
in any chunking: the same seed and the same bytes give the same output whatever the chunk sizes
(each input byte consumes the same random draws).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from arq_contracts.errors import UserError
from arq_contracts.hall_wire import SYNC


@dataclass(frozen=True)
class ByteCorruption:
    """Per input byte: P(one bit flipped), P(a random byte inserted after it), P(A5 5A inserted after it)."""

    flip_prob: float = 0.0
    insert_prob: float = 0.0
    sync_prob: float = 0.0

    def __post_init__(self) -> None:
        for name in ("flip_prob", "insert_prob", "sync_prob"):
            p = getattr(self, name)
            if not (math.isfinite(p) and 0.0 <= p < 1.0):
                raise UserError(f"{name} must be in [0, 1), got {p!r}")

    @property
    def is_clean(self) -> bool:
        return self.flip_prob == 0.0 and self.insert_prob == 0.0 and self.sync_prob == 0.0


class CorruptingRelay:
    """relay(data) -> the bytes a corrupted line delivers for `data` (see the module docstring)."""

    def __init__(self, corruption: ByteCorruption, seed: int = 0) -> None:
        self.corruption = corruption
        self._rng = np.random.default_rng(seed)
        self.bytes_in = 0
        self.bits_flipped = 0
        self.bytes_inserted = 0
        self.syncs_inserted = 0

    def __call__(self, data: bytes) -> bytes:
        n = len(data)
        if n == 0:
            return b""
        self.bytes_in += n
        c = self.corruption
        # Five draws per input byte, always, so the stream does not depend on how it is chunked.
        u = self._rng.random((n, 5))
        bit = (u[:, 3] * 8).astype(np.uint8)
        junk = (u[:, 4] * 256).astype(np.uint8)
        buf = np.frombuffer(data, dtype=np.uint8).copy()
        flip = u[:, 0] < c.flip_prob
        buf[flip] ^= np.left_shift(np.uint8(1), bit[flip])
        self.bits_flipped += int(flip.sum())
        ins = u[:, 1] < c.insert_prob
        syn = u[:, 2] < c.sync_prob
        if not ins.any() and not syn.any():
            return buf.tobytes()
        self.bytes_inserted += int(ins.sum())
        self.syncs_inserted += int(syn.sum())
        out = bytearray()
        sync = SYNC
        for i in range(n):
            out.append(int(buf[i]))
            if ins[i]:
                out.append(int(junk[i]))
            if syn[i]:
                out += sync
        return bytes(out)
