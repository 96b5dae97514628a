"""Wire codec for the Nano's Hall frames: pure bytes <-> HallFrame, no I/O, no clock.

The byte layout is specified in docs/protocol.md and mirrored in
firmware/arduino_hall/hall_protocol.h. One frame is FRAME_LEN = 18 bytes, little-endian:

    offset  size  field
    0       2     sync 0xA5 0x5A
    2       2     seq    uint16, +1 per sample, wraps at 2**16
    4       4     t_us   uint32, Nano clock [us] at the start of the arm-1 conversion, wraps at 2**32
    8       8     adc    4 x uint16, arms 1..4 (A0..A3), raw 10-bit counts; the top 6 bits must be 0
    16      2     crc    CRC-16/IBM-3740 (a.k.a. CCITT-FALSE) of bytes 2..15, little-endian

CRC-16/IBM-3740: poly 0x1021, init 0xFFFF, no reflection, xorout 0; check("123456789") = 0x29B1.
binascii.crc_hqx(data, 0xFFFF) computes it in C.

The decoder accepts a frame only when the sync matches, all reserved ADC bits are zero and the
CRC matches: about 2**-56 per byte position of random data (docs/protocol.md). On a failed
candidate it skips one byte and searches for the next sync, so the frames lost after a corruption
are only the ones whose own bytes were damaged.
"""
from __future__ import annotations

import struct
from binascii import crc_hqx

from companion.types import HallFrame

#: Serial line rate [bit/s], 8N1; exact on a 16 MHz ATmega328P with U2X.
BAUD = 1_000_000
#: Frames per second the firmware sends (one frame = one sample of all four channels).
NOMINAL_RATE_HZ = 1000
#: Largest raw ADC count (10-bit converter, 5 V reference).
ADC_MAX = 1023
#: ADC reference [V]: volts = counts * ADC_REF_VOLTS / 1024 (datasheet transfer function).
ADC_REF_VOLTS = 5.0

SYNC = b"\xa5\x5a"
FRAME_LEN = 18
PAYLOAD_LEN = 14  # seq + t_us + 4 adc, the bytes the CRC covers
SEQ_MODULUS = 1 << 16
T_US_MODULUS = 1 << 32
CRC_INIT = 0xFFFF
CRC_CHECK_123456789 = 0x29B1

_PAYLOAD = struct.Struct("<HI4H")
_FRAME = struct.Struct("<2sHI4HH")
_ADC_RESERVED_MASK = 0xFFFF & ~ADC_MAX  # 0xFC00
assert _FRAME.size == FRAME_LEN and _PAYLOAD.size == PAYLOAD_LEN


def crc16(data: bytes) -> int:
    """CRC-16/IBM-3740 (CCITT-FALSE) of `data`, the frame check of this protocol."""
    return crc_hqx(data, CRC_INIT)


def encode_frame(frame: HallFrame) -> bytes:
    """The FRAME_LEN bytes the firmware writes for `frame`.

    `seq` and `t_us` are taken modulo 2**16 and 2**32, as the firmware's counters wrap; the
    decoded frame carries the wrapped values (use `seq_delta` to compare sequence numbers).
    Raises ValueError for ADC counts outside 0..ADC_MAX or negative counters (a caller bug).
    """
    adc = tuple(frame.adc)
    if len(adc) != 4:
        raise ValueError(f"HallFrame.adc needs 4 counts, got {len(adc)}")
    for j, a in enumerate(adc):
        if not 0 <= int(a) <= ADC_MAX:
            raise ValueError(f"HallFrame.adc[{j}] = {a} is outside 0..{ADC_MAX}")
    if frame.seq < 0 or frame.t_us < 0:
        raise ValueError(f"HallFrame.seq and t_us must be >= 0, got {frame.seq}, {frame.t_us}")
    payload = _PAYLOAD.pack(frame.seq % SEQ_MODULUS, frame.t_us % T_US_MODULUS, *(int(a) for a in adc))
    return SYNC + payload + struct.pack("<H", crc16(payload))


def seq_delta(prev_seq: int, seq: int) -> int:
    """Frames elapsed from `prev_seq` to `seq` on the wrapping 16-bit counter (1 = consecutive).

    0 means a duplicate; a result in 1..2**16-1 counts dropped frames as delta - 1. A gap of
    2**16 frames or more (65.5 s at 1 kHz) aliases; compare `t_us` for gaps that long.
    """
    return (seq - prev_seq) % SEQ_MODULUS


def t_us_delta(prev_t_us: int, t_us: int) -> int:
    """Microseconds from `prev_t_us` to `t_us` on the wrapping 32-bit Nano clock (71.6 min period)."""
    return (t_us - prev_t_us) % T_US_MODULUS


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
        unpack_from = _FRAME.unpack_from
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
            if (a1 | a2 | a3 | a4) & _ADC_RESERVED_MASK or crc_hqx(buf[i + 2 : i + 16], CRC_INIT) != crc:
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
