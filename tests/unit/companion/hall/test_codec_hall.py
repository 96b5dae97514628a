"""Hall wire codec: shared vectors, CRC variant, and the decoder's behaviour on damaged streams."""
from __future__ import annotations

import json
import random
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from companion.hall import codec
from companion.hall.codec import (
    ADC_MAX,
    BAUD,
    FRAME_LEN,
    NOMINAL_RATE_HZ,
    FrameDecoder,
    crc16,
    decode_all,
    encode_frame,
    seq_delta,
    t_us_delta,
)
from arq_contracts.types import HallFrame

# Deterministic (same examples every run, as the house rules want) and no per-example deadline on
# the shared CI machine; the properties, not the timing, are under test.
PROPERTY = settings(max_examples=150)  # derandomized, no deadline: tests/conftest.py

VECTORS = json.loads((Path(__file__).parents[4] / "tests" / "data" / "hall_vectors.json").read_text())


def _crc16_bitwise(data: bytes) -> int:
    """Independent reference: CRC-16 poly 0x1021, init 0xFFFF, MSB first, no reflection, xorout 0."""
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) & 0xFFFF if crc & 0x8000 else (crc << 1) & 0xFFFF
    return crc


frames_st = st.builds(
    HallFrame,
    seq=st.integers(0, 0xFFFF),
    t_us=st.integers(0, 0xFFFFFFFF),
    adc=st.tuples(*[st.integers(0, ADC_MAX)] * 4),
)


def _stream(frames: list[HallFrame]) -> bytes:
    return b"".join(encode_frame(f) for f in frames)


# --- constants and the CRC ---------------------------------------------------------------------


def test_constants_fit_the_link():
    assert FRAME_LEN == 18
    # 8N1 = 10 bits per byte: the frame stream must fit the line with margin.
    assert FRAME_LEN * 10 * NOMINAL_RATE_HZ < 0.5 * BAUD
    assert ADC_MAX == 1023


def test_crc_is_ibm_3740_with_its_check_value():
    assert crc16(b"123456789") == 0x29B1 == int(VECTORS["crc"]["check"], 16)
    assert _crc16_bitwise(b"123456789") == 0x29B1


@PROPERTY
@given(st.binary(max_size=64))
def test_crc_matches_bitwise_reference(data):
    assert crc16(data) == _crc16_bitwise(data)


# --- shared vectors ----------------------------------------------------------------------------


@pytest.mark.parametrize("vec", VECTORS["frames"], ids=lambda v: v["name"])
def test_vector_encodes_to_its_hex(vec):
    frame = HallFrame(vec["seq"], vec["t_us"], tuple(vec["adc"]))
    raw = encode_frame(frame)
    assert raw.hex() == vec["hex"]
    # The CRC field is the independent bitwise CRC of bytes 2..15, little-endian.
    assert int.from_bytes(raw[16:18], "little") == _crc16_bitwise(raw[2:16])


@pytest.mark.parametrize("vec", VECTORS["frames"], ids=lambda v: v["name"])
def test_vector_decodes_to_its_values(vec):
    dec = FrameDecoder()
    assert dec.feed(bytes.fromhex(vec["hex"])) == [HallFrame(vec["seq"], vec["t_us"], tuple(vec["adc"]))]
    assert (dec.frames_ok, dec.bad_frames, dec.bytes_skipped, dec.pending) == (1, 0, 0, 0)


@pytest.mark.parametrize("vec", VECTORS["invalid_frames"], ids=lambda v: v["name"])
def test_invalid_vector_is_rejected(vec):
    frames, dec = decode_all(bytes.fromhex(vec["hex"]))
    assert frames == []
    assert dec.bad_frames == 1
    assert dec.bytes_skipped == FRAME_LEN


def test_all_vectors_back_to_back_decode_in_order():
    data = b"".join(bytes.fromhex(v["hex"]) for v in VECTORS["frames"])
    frames, dec = decode_all(data)
    assert [(f.seq, f.t_us, list(f.adc)) for f in frames] == [(v["seq"], v["t_us"], v["adc"]) for v in VECTORS["frames"]]
    assert dec.bytes_skipped == 0


# --- encoder input checks and counter helpers ---------------------------------------------------


@pytest.mark.parametrize("adc", [(1024, 0, 0, 0), (0, 0, 0, -1), (0, 0, 0)])
def test_encode_rejects_bad_adc(adc):
    with pytest.raises(ValueError, match="adc"):
        encode_frame(HallFrame(0, 0, adc))


def test_encode_wraps_counters_like_the_firmware():
    frames, _ = decode_all(encode_frame(HallFrame(65536 + 5, (1 << 32) + 7, (1, 2, 3, 4))))
    assert frames == [HallFrame(5, 7, (1, 2, 3, 4))]


def test_seq_and_time_deltas_wrap():
    assert seq_delta(65535, 0) == 1
    assert seq_delta(10, 10) == 0
    assert seq_delta(65530, 4) == 10
    assert t_us_delta(0xFFFFFF00, 0x100) == 0x200


# --- decoder properties (hypothesis) ----------------------------------------------------------


@PROPERTY
@given(st.lists(frames_st, max_size=20), st.data())
def test_any_chunking_gives_the_same_frames(frames, data):
    raw = _stream(frames)
    cuts = sorted(data.draw(st.lists(st.integers(0, len(raw)), max_size=10)))
    dec = FrameDecoder()
    got = []
    prev = 0
    for c in cuts + [len(raw)]:
        got += dec.feed(raw[prev:c])
        prev = c
    assert got == frames
    assert (dec.bad_frames, dec.bytes_skipped, dec.pending) == (0, 0, 0)


def test_split_at_every_byte_boundary_and_byte_by_byte():
    frames = [HallFrame(i, 1000 * i, (i, 2 * i, 3 * i, 1023 - i)) for i in range(3)]
    raw = _stream(frames)
    for cut in range(len(raw) + 1):
        dec = FrameDecoder()
        assert dec.feed(raw[:cut]) + dec.feed(raw[cut:]) == frames, cut
    dec = FrameDecoder()
    assert [f for b in raw for f in dec.feed(bytes([b]))] == frames


@settings(PROPERTY, max_examples=300)
@given(st.binary(max_size=2000))
def test_random_bytes_never_raise_and_are_accounted_for(garbage):
    dec = FrameDecoder()
    frames = dec.feed(garbage)
    # A random frame would need sync + reserved bits + CRC (~2**-56 per position): none expected.
    assert frames == []
    assert dec.bytes_skipped + dec.pending == len(garbage)


def test_many_random_bytes_accept_no_frame():
    rng = random.Random(3)
    dec = FrameDecoder()
    for _ in range(50):
        assert dec.feed(rng.randbytes(20_000)) == []
    assert dec.frames_ok == 0


def test_random_sync_candidates_with_valid_reserved_bits_are_rejected_by_crc():
    # Adversarial garbage: the sync and the zero reserved bits are right, only the CRC is random.
    # About 2**-16 of these pass; the expected count in 20,000 is 0.3, so the seed is fixed.
    rng = random.Random(11)
    chunks = []
    for _ in range(20_000):
        payload = rng.randbytes(2) + rng.randbytes(4) + b"".join(rng.randrange(1024).to_bytes(2, "little") for _ in range(4))
        chunks.append(codec.SYNC + payload + rng.randbytes(2))
    frames, dec = decode_all(b"".join(chunks))
    assert len(frames) <= 3  # binomial(20000, 2**-16): P(>3) < 4e-4
    assert dec.bad_frames >= 20_000 - 3


@PROPERTY
@given(st.lists(frames_st, min_size=1, max_size=12), st.binary(max_size=40), st.binary(max_size=40), st.data())
def test_garbage_between_frames_loses_nothing_intact(frames, pre, post, data):
    # Garbage before, after and between frames: every frame is recovered, nothing is invented.
    gaps = [data.draw(st.binary(max_size=25)) for _ in frames]
    raw = pre + b"".join(g + encode_frame(f) for g, f in zip(gaps, frames)) + post
    frames_out, dec = decode_all(raw)
    assert frames_out == frames
    assert dec.frames_ok * FRAME_LEN + dec.bytes_skipped == len(raw)


@PROPERTY
@given(st.lists(frames_st, min_size=2, max_size=12), st.data())
def test_truncated_frames_lose_only_themselves(frames, data):
    # Cut some frames short (a frame torn by a reset or a dropped USB packet).
    cut = data.draw(st.lists(st.booleans(), min_size=len(frames), max_size=len(frames)))
    parts, expected = [], []
    for f, c in zip(frames, cut):
        raw = encode_frame(f)
        if c:
            parts.append(raw[: data.draw(st.integers(1, FRAME_LEN - 1))])
        else:
            parts.append(raw)
            expected.append(f)
    got, dec = decode_all(b"".join(parts))
    assert got == expected


@PROPERTY
@given(st.lists(frames_st, min_size=1, max_size=12), st.data())
def test_bit_flips_never_accept_a_damaged_frame(frames, data):
    raw = bytearray(_stream(frames))
    nflips = data.draw(st.integers(1, 8))
    flips = data.draw(st.lists(st.integers(0, len(raw) * 8 - 1), min_size=nflips, max_size=nflips, unique=True))
    for b in flips:
        raw[b // 8] ^= 1 << (b % 8)
    per_frame: dict[int, int] = {}
    for b in flips:
        per_frame[b // 8 // FRAME_LEN] = per_frame.get(b // 8 // FRAME_LEN, 0) + 1
    got, _ = decode_all(bytes(raw))
    sent = set(frames)
    assert all(f in sent for f in got), "a frame was accepted that was not sent"
    intact = [f for k, f in enumerate(frames) if k not in per_frame]
    if max(per_frame.values()) <= 3:
        # CRC-16/IBM-3740 has Hamming distance 4 at this length: every 1-3 bit error is caught,
        # and the damaged frames cost nothing but themselves.
        assert got == intact
    else:
        got_iter = iter(got)
        assert all(any(g == f for g in got_iter) for f in intact)


@PROPERTY
@given(st.lists(frames_st, min_size=1, max_size=10), st.data())
def test_duplicated_and_reordered_frames_decode_as_sent(frames, data):
    order = data.draw(st.lists(st.integers(0, len(frames) - 1), min_size=1, max_size=30))
    sent = [frames[k] for k in order]
    got, dec = decode_all(_stream(sent))
    assert got == sent  # the codec passes duplicates and order through; gaps are the filter's business
    assert dec.bad_frames == 0


@PROPERTY
@given(st.lists(frames_st, min_size=1, max_size=8), st.binary(min_size=1, max_size=60), st.data())
def test_corruption_then_recovery_with_arbitrary_chunking(frames, burst, data):
    # A burst of garbage overwrites the middle of the stream; frames wholly outside it survive.
    raw = bytearray(_stream(frames))
    start = data.draw(st.integers(0, len(raw) - 1))
    end = min(len(raw), start + len(burst))
    raw[start:end] = burst[: end - start]
    expected = [f for k, f in enumerate(frames) if (k + 1) * FRAME_LEN <= start or k * FRAME_LEN >= end]
    step = data.draw(st.integers(1, 50))
    dec = FrameDecoder()
    got = [f for i in range(0, len(raw), step) for f in dec.feed(bytes(raw[i : i + step]))]
    sent = set(frames)
    assert all(f in sent for f in got)
    got_iter = iter(got)
    assert all(any(g == f for g in got_iter) for f in expected)


def test_feed_accepts_bytearray_and_memoryview():
    raw = encode_frame(HallFrame(1, 2, (3, 4, 5, 6)))
    assert FrameDecoder().feed(bytearray(raw)) == FrameDecoder().feed(memoryview(raw)) == [HallFrame(1, 2, (3, 4, 5, 6))]


def test_trailing_sync_byte_is_held_not_skipped():
    raw = encode_frame(HallFrame(1, 2, (3, 4, 5, 6)))
    dec = FrameDecoder()
    assert dec.feed(b"\x00\x01" + raw[:1]) == []
    assert (dec.bytes_skipped, dec.pending) == (2, 1)
    assert dec.feed(raw[1:]) == [HallFrame(1, 2, (3, 4, 5, 6))]


def test_protocol_doc_lists_the_shared_vectors():
    # docs/protocol.md copies the vectors; keep the copy honest.
    doc = (Path(__file__).parents[4] / "docs" / "protocol.md").read_text()
    for vec in VECTORS["frames"] + VECTORS["invalid_frames"]:
        assert f"`{vec['hex']}`" in doc, vec["name"]
    for vec in VECTORS["frames"]:
        row = f"| {vec['seq']} | {vec['t_us']} | {', '.join(map(str, vec['adc']))} | `{vec['hex']}` |"
        assert row in doc, vec["name"]
