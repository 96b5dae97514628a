"""The bridge's fast path (HIL_SENSOR packed, HIL_ACTUATOR_CONTROLS decoded without pymavlink's
message objects and parser) against pymavlink on the same inputs and the same bytes."""
import math

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from sim_bridge.px4sitl import hil_codec as hc

M = mavlink2


def _cases(rng, n=200):
    for k in range(n):
        accel = tuple(rng.normal(0.0, 60.0, 3))  # past 16 g sometimes: the clipping is shared
        gyro = tuple(rng.normal(0.0, 20.0, 3))
        mag = tuple(rng.normal(0.0, 0.3, 3)) if k % 2 else None
        baro = hc.baro_at(float(rng.uniform(-1, 30))) if k % 5 == 0 else None
        if k % 7 == 0:
            accel, gyro = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)  # trailing-zero payload cut
        yield int(rng.integers(0, 2**63)), accel, gyro, mag, baro, int(k % 3 == 0)


def test_hil_sensor_frames_are_pymavlinks_bytes():
    rng = np.random.default_rng(0)
    mav = M.MAVLink(None, srcSystem=1, srcComponent=51)
    for k, (t_us, a, g, mag, baro, imu_id) in enumerate(_cases(rng)):
        mav.seq = k % 256
        ref = hc.hil_sensor(t_us, a, g, mag, baro, imu_id).pack(mav)
        assert hc.frame_v2(hc.hil_sensor_payload(t_us, a, g, mag, baro, imu_id), k % 256, 1, 51) == ref


def _answer(mav, t_us, controls, mode, flags):
    return M.MAVLink_hil_actuator_controls_message(t_us, controls, mode, flags).pack(mav)


def test_actuator_controls_decode_as_pymavlink_does():
    rng = np.random.default_rng(1)
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    for k in range(200):
        u = list(rng.uniform(-0.5, 1.5, 16))
        if k % 4 == 0:
            u[int(rng.integers(0, 4))] = math.nan
        if k % 5 == 0:
            u = [0.0] * 16  # disarmed: PX4 sends zeros, mode 0 cuts the payload short
        mode, flags = (129 if k % 2 else 0), int(k % 3 != 0)
        frame = _answer(mav, int(rng.integers(0, 2**63)), u, mode, flags)
        (ref,) = M.MAVLink(None).parse_buffer(frame)
        assert hc.actuator_command_from_frame(frame) == hc.actuator_command(ref)


def test_a_damaged_or_foreign_frame_is_not_an_answer():
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    frame = bytearray(_answer(mav, 4000, [0.5] * 16, 129, 1))
    frame[20] ^= 0x01
    assert hc.actuator_command_from_frame(bytes(frame)) is None  # pymavlink drops it too (bad CRC)
    assert hc.actuator_command_from_frame(M.MAVLink_heartbeat_message(2, 12, 0, 0, 0, 3).pack(mav)) is None


def test_take_frames_splits_a_stream_as_pymavlink_parses_it():
    rng = np.random.default_rng(2)
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    mav1 = M.MAVLink(None, srcSystem=1, srcComponent=1)
    mav1.WIRE_PROTOCOL_VERSION = "1.0"
    frames = []
    for k in range(60):
        if k % 3 == 0:
            frames.append(M.MAVLink_heartbeat_message(2, 12, 0, 0, 0, 3).pack(mav))
        else:
            frames.append(_answer(mav, 4000 * k, list(rng.uniform(0, 1, 16)), 129, 1))
    frames.append(M.MAVLink_heartbeat_message(2, 12, 0, 0, 0, 3).pack(mav1, force_mavlink1=True))
    stream = b"\x00\x17" + b"".join(frames)  # junk before the first frame is skipped
    buf, got = bytearray(), []
    cuts = sorted(int(c) for c in rng.integers(0, len(stream), 25))
    for a, b in zip([0] + cuts, cuts + [len(stream)]):  # arbitrary recv boundaries
        buf += stream[a:b]
        got += hc.take_frames(buf)
    assert not buf and [f for _, f in got] == frames
    ref = M.MAVLink(None).parse_buffer(b"".join(frames))
    assert [i for i, _ in got] == [m.get_msgId() for m in ref]


def test_the_link_frames_payloads_in_its_own_sequence():
    from sim_bridge.px4sitl.bridge import SimulatorLink

    link = SimulatorLink(0)
    try:
        sent = []
        link.conn = type("Conn", (), {"sendall": lambda self, d: sent.append(d)})()
        p = hc.hil_sensor_payload(1000, (0, 0, 9.81), (0, 0, 0))
        link.send([p, hc.hil_sensor(2000, (0, 0, 9.81), (0, 0, 0)), p])
        msgs = M.MAVLink(None).parse_buffer(sent[0])
        assert [m.get_seq() for m in msgs] == [0, 1, 2] and [m.time_usec for m in msgs] == [1000, 2000, 1000]
        assert [m.get_srcComponent() for m in msgs] == [M.MAV_COMP_ID_SYSTEM_CONTROL + 1] * 3
    finally:
        link.conn = None
        link.close()
