"""The Nano's Hall wire format: the contract the firmware (firmware/arduino_hall/hall_protocol.h), the
companion's decoder and the simulator's emulated Nano all implement. Pure constants and functions.

The byte layout is specified in docs/protocol.md. One frame is FRAME_LEN = 18 bytes, little-endian:

    offset  size  field
    0       2     sync 0xA5 0x5A
    2       2     seq    uint16, +1 per sample, wraps at 2**16
    4       4     t_us   uint32, Nano clock [us] at the start of the arm-1 conversion, wraps at 2**32
    8       8     adc    4 x uint16, arms 1..4 (A0..A3), raw 10-bit counts; the top 6 bits must be 0
    16      2     crc    CRC-16/IBM-3740 (a.k.a. CCITT-FALSE) of bytes 2..15, little-endian

CRC-16/IBM-3740: poly 0x1021, init 0xFFFF, no reflection, xorout 0; check("123456789") = 0x29B1.
binascii.crc_hqx(data, 0xFFFF) computes it in C. The firmware's own C implementation is checked
against the same vectors (tests/firmware, tests/data/hall_vectors.json), so a shared mistake here
cannot cancel out.
"""
from __future__ import annotations

import struct
from binascii import crc_hqx

from arq_contracts.types import HallFrame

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
FRAME_STRUCT = struct.Struct("<2sHI4HH")
ADC_RESERVED_MASK = 0xFFFF & ~ADC_MAX  # 0xFC00
assert FRAME_STRUCT.size == FRAME_LEN and _PAYLOAD.size == PAYLOAD_LEN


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
    return pack_frame(frame.seq % SEQ_MODULUS, frame.t_us % T_US_MODULUS, *(int(a) for a in adc))


_CRC = struct.Struct("<H")


def pack_frame(seq: int, t_us: int, a1: int, a2: int, a3: int, a4: int) -> bytes:
    """The frame's bytes from already valid fields (seq < 2**16, t_us < 2**32, counts 0..ADC_MAX):
    `encode_frame` without its checks, for an emulator that produces valid fields 1000 times a second."""
    payload = _PAYLOAD.pack(seq, t_us, a1, a2, a3, a4)
    return SYNC + payload + _CRC.pack(crc_hqx(payload, CRC_INIT))


def seq_delta(prev_seq: int, seq: int) -> int:
    """Frames elapsed from `prev_seq` to `seq` on the wrapping 16-bit counter (1 = consecutive).

    0 means a duplicate; a result in 1..2**16-1 counts dropped frames as delta - 1. A gap of
    2**16 frames or more (65.5 s at 1 kHz) aliases; compare `t_us` for gaps that long.
    """
    return (seq - prev_seq) % SEQ_MODULUS


def t_us_delta(prev_t_us: int, t_us: int) -> int:
    """Microseconds from `prev_t_us` to `t_us` on the wrapping 32-bit Nano clock (71.6 min period)."""
    return (t_us - prev_t_us) % T_US_MODULUS
