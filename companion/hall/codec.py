"""Decoder for the Nano's Hall frames: pure bytes -> HallFrame, no I/O, no clock.

The wire format (layout, CRC, constants, the encoder) is the shared contract in
arq_contracts/hall_wire.py; its names are re-exported here for the companion's callers.

The decoder accepts a frame only when the sync matches, all reserved ADC bits are zero and the
CRC matches: about 2**-56 per byte position of random data (docs/protocol.md). On a failed
candidate it skips one byte and searches for the next sync, so the frames lost after a corruption
are only the ones whose own bytes were damaged.
"""
from __future__ import annotations

from binascii import crc_hqx

from arq_contracts.hall_wire import (ADC_MAX, ADC_REF_VOLTS, ADC_RESERVED_MASK, BAUD, CRC_CHECK_123456789, CRC_INIT,  # noqa: F401
                                     FRAME_LEN, FRAME_STRUCT, NOMINAL_RATE_HZ, PAYLOAD_LEN, SEQ_MODULUS, SYNC,
                                     T_US_MODULUS, crc16, encode_frame, seq_delta, t_us_delta)
from arq_contracts.types import HallFrame


class FrameDecoder:
    """Incremental decoder: feed bytes in any chunking, get the complete valid frames back.

    Never raises on bad data. Counters:
      frames_ok      frames accepted
      bad_frames     candidates that started with the sync but failed the reserved-bit or CRC check
      bytes_skipped  bytes discarded while searching for a frame (garbage, damaged frames)
    At most FRAME_LEN - 1 bytes are held back between calls (`pending` of them).
    """

    __slots__ = ("_buf", "frames_ok", "bad_frames", "bytes_skipped")

    def __init__(self) -> None:
        self._buf = b""
        self.frames_ok = 0
        self.bad_frames = 0
        self.bytes_skipped = 0

    @property
    def pending(self) -> int:
        """Bytes held back waiting for the rest of a possible frame."""
        return len(self._buf)

    def feed(self, chunk: bytes) -> list[HallFrame]:
        """Decode `chunk` (bytes-like) together with any bytes held from earlier calls."""
        buf = self._buf + bytes(chunk) if self._buf else bytes(chunk)
        out: list[HallFrame] = []
        append = out.append
        unpack_from = FRAME_STRUCT.unpack_from
        find = buf.find
        n = len(buf)
        last_start = n - FRAME_LEN  # a frame must start at or before this index
        pos = 0
        skipped = 0
        bad = 0
        while True:
            i = find(SYNC, pos)
            if i < 0:
                # Keep a trailing first sync byte: it may begin a frame in the next chunk.
                keep = n - 1 if n > pos and buf[n - 1] == 0xA5 else n
                skipped += keep - pos
                pos = keep
                break
            skipped += i - pos
            if i > last_start:
                pos = i  # incomplete candidate: wait for more bytes
                break
            _, seq, t_us, a1, a2, a3, a4, crc = unpack_from(buf, i)
            if (a1 | a2 | a3 | a4) & ADC_RESERVED_MASK or crc_hqx(buf[i + 2 : i + 16], CRC_INIT) != crc:
                bad += 1
                skipped += 1  # drop the first sync byte only; the next sync may be inside this one
                pos = i + 1
                continue
            append(HallFrame(seq, t_us, (a1, a2, a3, a4)))
            pos = i + FRAME_LEN
        self._buf = buf[pos:]
        self.frames_ok += len(out)
        self.bad_frames += bad
        self.bytes_skipped += skipped
        return out

    def flush(self) -> int:
        """End of stream: count the held-back bytes as skipped and drop them; returns how many."""
        n = len(self._buf)
        self.bytes_skipped += n
        self._buf = b""
        return n


def decode_all(data: bytes) -> tuple[list[HallFrame], FrameDecoder]:
    """Decode a complete capture; trailing partial bytes count as skipped. Returns (frames, decoder)."""
    dec = FrameDecoder()
    frames = dec.feed(data)
    dec.flush()
    return frames, dec
