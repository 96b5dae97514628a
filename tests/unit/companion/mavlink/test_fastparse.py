"""The fast datagram parser against pymavlink's own parse_buffer: same messages, same parser state."""
from __future__ import annotations

import random

import pytest
from pymavlink.dialects.v20 import common as M

from companion.mavlink.fastparse import parse_datagram


class _Sink:
    def __init__(self) -> None:
        self.buf = bytearray()

    def write(self, data) -> None:
        self.buf += data


def _packets(rng: random.Random, n: int, sender: M.MAVLink, sink: _Sink) -> list[bytes]:
    """n packets of the kinds the companion gets (and some it does not), with random field values."""
    out = []
    for _ in range(n):
        f = [rng.uniform(-50, 50) for _ in range(8)]
        k = rng.randrange(9)
        if k == 0:
            m = sender.highres_imu_encode(rng.randrange(2**40), *f[:6], 0.2, 0.0, -0.4, 1013.0, 0.0, f[6], 25.0, 8191)
        elif k == 1:
            m = sender.attitude_quaternion_encode(rng.randrange(2**32), 1.0, f[0] / 100, 0.0, 0.0, *f[1:4], [0.0] * 4)
        elif k == 2:  # zero trailing fields: MAVLink 2 trims them from the payload
            m = sender.local_position_ned_encode(rng.randrange(2**32), f[0], f[1], f[2], 0.0, 0.0, 0.0)
        elif k == 3:
            m = sender.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 157, rng.randrange(2**32), 4)
        elif k == 4:  # char array: pymavlink's path
            m = sender.statustext_encode(4, b"Takeoff detected"[: rng.randrange(1, 17)])
        elif k == 5:
            m = sender.command_ack_encode(M.MAV_CMD_COMPONENT_ARM_DISARM, rng.randrange(5))
        elif k == 6:  # arrays: pymavlink's path
            m = sender.odometry_encode(1, 1, 8, *f[:3], [1.0, 0.0, 0.0, 0.0], *f[3:6], 0, 0, 0, [0.0] * 21, [0.0] * 21,
                                       0, 0, 100)
        elif k == 7:
            m = sender.sys_status_encode(1, 2, 3, 0, 16000, 1200, 90, 0, 0, 0, 0, 0, 0)
        else:
            m = sender.extended_sys_state_encode(0, rng.randrange(5))
        sender.send(m)
        out.append(bytes(sink.buf))
        sink.buf.clear()
    return out


def _state(mav: M.MAVLink) -> tuple:
    return (mav.total_bytes_received, mav.total_packets_received, mav.total_receive_errors, mav.buf_len(),
            mav.expected_length, mav.have_prefix_error)


def _same(got: list, want: list) -> None:
    assert [m.get_type() for m in got] == [m.get_type() for m in want]
    for a, b in zip(got, want):
        assert type(a) is type(b)
        if b.get_type() == "BAD_DATA":
            assert (bytes(a.data), a.reason) == (bytes(b.data), b.reason)
            continue
        assert a.to_dict() == b.to_dict()
        assert (a._msgbuf, a._payload, a._crc, a._signed, a._link_id) == (b._msgbuf, b._payload, b._crc, b._signed,
                                                                        b._link_id)
        assert type(a._msgbuf) is type(b._msgbuf) and type(a._payload) is type(b._payload)
        assert vars(a._header) == vars(b._header)
        assert a.get_srcSystem() == b.get_srcSystem() and a.get_seq() == b.get_seq()


def _check(datagrams: list[bytes]) -> None:
    fast, ref = M.MAVLink(None), M.MAVLink(None)
    fast.robust_parsing = ref.robust_parsing = True
    for d in datagrams:
        _same(parse_datagram(fast, d), ref.parse_buffer(d) or [])
        assert _state(fast) == _state(ref)


@pytest.mark.parametrize("seed", range(20))
def test_clean_datagrams_decode_as_pymavlink(seed):
    rng = random.Random(seed)
    sink = _Sink()
    sender = M.MAVLink(sink, srcSystem=1, srcComponent=1)
    pk = _packets(rng, 200, sender, sink)
    dgrams, i = [], 0
    while i < len(pk):
        k = rng.randrange(1, 6)
        dgrams.append(b"".join(pk[i:i + k]))
        i += k
    _check(dgrams)


@pytest.mark.parametrize("seed", range(20))
def test_damaged_split_and_mixed_streams_decode_as_pymavlink(seed):
    rng = random.Random(100 + seed)
    sink = _Sink()
    sender = M.MAVLink(sink, srcSystem=1, srcComponent=1)
    signer = M.MAVLink(sink, srcSystem=1, srcComponent=1)
    signer.signing.secret_key = bytes(range(32))
    signer.signing.sign_outgoing = True
    v1 = M.MAVLink(sink, srcSystem=1, srcComponent=1)
    v1.WIRE_PROTOCOL_VERSION = "1.0"
    stream = bytearray()
    for p in _packets(rng, 300, sender, sink):
        r = rng.random()
        if r < 0.05:
            p = bytearray(p)
            p[rng.randrange(len(p))] ^= 1 << rng.randrange(8)  # a bit flip: bad CRC, length or header
        elif r < 0.08:
            p = bytes(rng.randrange(256) for _ in range(rng.randrange(1, 20))) + p  # garbage before it
        elif r < 0.10:
            signer.send(signer.heartbeat_encode(2, 12, 0, 0, 3))  # signed: incompat flag set
            p = bytes(sink.buf) + p
            sink.buf.clear()
        elif r < 0.12:
            sender.send(sender.heartbeat_encode(2, 12, 0, 0, 3), force_mavlink1=True)
            p = bytes(sink.buf) + p
            sink.buf.clear()
        stream += p
    cuts = sorted(rng.sample(range(1, len(stream)), 120))  # datagrams that end inside packets, too
    _check([bytes(stream[a:b]) for a, b in zip([0] + cuts, cuts + [len(stream)])])


def test_unknown_message_id_and_empty_input():
    sink = _Sink()
    sender = M.MAVLink(sink, srcSystem=1, srcComponent=1)
    sender.send(sender.heartbeat_encode(2, 12, 0, 0, 3))
    p = bytearray(sink.buf)
    p[7] = 0xFF  # msgid 255 + CRC now wrong: pymavlink reports it; so must we
    _check([b"", bytes(p), bytes(sink.buf), b""])


def test_parser_with_a_callback_or_signing_uses_pymavlink():
    sink = _Sink()
    sender = M.MAVLink(sink, srcSystem=1, srcComponent=1)
    sender.send(sender.heartbeat_encode(2, 12, 0, 0, 3))
    seen = []
    mav = M.MAVLink(None)
    mav.set_callback(lambda m: seen.append(m.get_type()))
    assert [m.get_type() for m in parse_datagram(mav, bytes(sink.buf))] == ["HEARTBEAT"]
    assert seen == ["HEARTBEAT"]
