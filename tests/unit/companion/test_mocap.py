"""companion/mocap.py: the UDP stream's decoder, the ODOMETRY it forwards, late/missing poses as EKF2 sees them.

The stream is encoded by the simulator's own code (sim_bridge/px4sitl/mocap.py): two independent
implementations of arq_contracts.mocap_wire meet here.
"""
from __future__ import annotations

import math
import socket
import struct
import time

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as M

from arq_contracts import mocap_wire as mw
from arq_contracts.errors import UserError
from companion.mocap import (BytesMocapSource, MocapConfig, MocapRelay, MocapState, decode_pose, encode_odometry,
                             open_source)
from sim_bridge.px4sitl.mocap import MocapSample, encode_pose

Q30 = (math.cos(math.radians(15)), 0.0, 0.0, math.sin(math.radians(15)))  # yaw +30 deg (NWU: towards west)


def sample(t: float, x: float = 1.0, vel=(0.5, -0.25, 0.125)) -> MocapSample:
    return MocapSample(t, (x, 2.0, 1.5), vel, Q30)


def mav():
    return M.MAVLink(None, srcSystem=1, srcComponent=191)


def test_the_simulators_datagram_decodes_to_the_same_pose():
    d = encode_pose(sample(1.25), 7)
    assert len(d) == mw.POSE_LEN == 56 and d[:4] == b"ARQM"
    p = decode_pose(d, 2.0)
    assert p.t_s == 2.0 and p.seq == 7 and p.t_capture_s == pytest.approx(1.25)
    assert p.pos_nwu_m == pytest.approx((1.0, 2.0, 1.5)) and p.vel_nwu_m_s == pytest.approx((0.5, -0.25, 0.125))
    assert p.q_wxyz == pytest.approx(Q30, abs=1e-7)
    assert not p.clock_comparable  # the simulator's capture time is simulation time (FLAG_SIM_CLOCK)
    no_vel = decode_pose(encode_pose(MocapSample(0.0, (0.0, 0.0, 0.0), None, (1.0, 0.0, 0.0, 0.0)), 0), 0.0)
    assert no_vel.vel_nwu_m_s is None


@pytest.mark.parametrize("bad", [
    b"", b"ARQM", encode_pose(sample(0.0), 0)[:-1],
    b"XXXX" + encode_pose(sample(0.0), 0)[4:],
    encode_pose(sample(0.0), 0)[:4] + b"\x02" + encode_pose(sample(0.0), 0)[5:],  # another version
    struct.pack(mw.POSE_FORMAT, mw.MAGIC, mw.VERSION, 0, 0, 0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 0, 0, 0),
    struct.pack(mw.POSE_FORMAT, mw.MAGIC, mw.VERSION, 0, 0, 0, math.nan, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0, 0, 0),
])
def test_what_is_not_a_pose_is_refused(bad):
    assert decode_pose(bad, 0.0) is None


def test_odometry_is_vision_in_local_ned():
    p = decode_pose(encode_pose(sample(1.0), 0), 1.005)
    m = encode_odometry(mav(), p, MocapConfig(pos_std_m=0.002))
    assert m.estimator_type == M.MAV_ESTIMATOR_TYPE_VISION
    assert m.frame_id == M.MAV_FRAME_LOCAL_NED and m.child_frame_id == M.MAV_FRAME_LOCAL_NED
    assert (m.x, m.y, m.z) == pytest.approx((1.0, -2.0, -1.5))  # NWU -> NED
    assert (m.vx, m.vy, m.vz) == pytest.approx((0.5, 0.25, -0.125))
    # yaw +30 deg in NWU (left) is -30 deg in NED (right of north)
    w, x, y, z = m.q
    assert math.degrees(math.atan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))) == pytest.approx(-30.0, abs=1e-4)
    assert m.pose_covariance[0] == pytest.approx(4e-6) and m.pose_covariance[21 - 1] == pytest.approx(math.radians(0.2) ** 2)
    m.pack(mav())  # a valid MAVLink 2 message


class Feed:
    def __init__(self):
        self.q: list[bytes] = []
        self.t = 0.0

    def take(self):
        out, self.q = self.q, []
        return out


def relay(cfg=MocapConfig(), same_clock=True):
    f = Feed()
    return f, MocapRelay(BytesMocapSource(f.take, lambda: f.t, same_clock=same_clock), cfg)


def test_each_fresh_pose_is_forwarded_once_at_the_mocap_rate():
    f, r = relay()
    sent = 0
    for k in range(200):  # 1 s of 200 Hz poses, 5 ms latency, read at 250 Hz
        f.t = k * 0.004
        while len(f.q) + sent < int((f.t - 0.005) / 0.005) + 1 and f.t >= 0.005:
            n = len(f.q) + sent
            f.q.append(encode_pose(sample(n * 0.005), n))
        msgs, warnings = r.step(f.t, mav())
        sent += len(msgs)
        assert warnings == []
    assert sent == r.forwarded > 150 and r.state is MocapState.OK
    assert r.age_s(f.t) <= 0.005 + 1e-9


def test_missing_poses_follow_ekf2s_ev_timeouts_and_are_said():
    f, r = relay()
    f.t = 1.0
    f.q.append(encode_pose(sample(0.995), 0))
    r.step(1.0, mav())
    said = {}
    for k in range(1, 1500):
        f.t = 1.0 + k * 0.004
        _, w = r.step(f.t, mav())
        for line in w:
            said[r.state] = (round(f.t - 1.0, 3), line)
    assert said[MocapState.INTERMITTENT][0] == pytest.approx(0.204, abs=0.005)
    assert said[MocapState.LOST][0] == pytest.approx(0.404, abs=0.005) and "dead-reckons" in said[MocapState.LOST][1]
    assert said[MocapState.DEAD][0] == pytest.approx(5.004, abs=0.005) and r.pose_stale
    f.q.append(encode_pose(sample(f.t - 0.005), 1))
    _, w = r.step(f.t + 0.004, mav())
    assert r.state is MocapState.OK and not r.pose_stale and "resumed" in w[0]


def test_late_duplicate_and_out_of_order_poses_are_dropped():
    f, r = relay(MocapConfig(max_excess_delay_s=0.02))
    f.t = 1.0
    f.q += [encode_pose(sample(0.995), 10)]
    assert len(r.step(1.0, mav())[0]) == 1
    f.t = 1.004
    f.q += [encode_pose(sample(0.995), 10), encode_pose(sample(0.990), 9)]  # the same again, an older one
    assert r.step(1.004, mav())[0] == [] and r.dropped_old == 2
    f.t = 1.2
    f.q += [encode_pose(sample(1.150), 11)]  # 50 ms in transit where 5 ms was seen: 45 ms late
    msgs, warnings = r.step(1.2, mav())
    assert msgs == [] and r.dropped_late == 1 and "late" in warnings[0]
    f.t = 1.204
    f.q += [encode_pose(sample(1.199), 12)]
    assert len(r.step(1.204, mav())[0]) == 1
    # a burst (poses held back, then delivered together): all but the newest 20 ms are late, whatever the clock
    f, r = relay(same_clock=False)
    f.t = 2.0
    f.q += [encode_pose(sample(1.88 + 0.006 * k), 100 + k) for k in range(21)]  # newest captured at 2.0 s
    assert len(r.step(2.0, mav())[0]) == 4 and r.dropped_late == 17  # 2.0, 1.994, 1.988, 1.982 kept

    # the sequence number wraps at 2**16: 65535 then 0 is in order
    f, r = relay()
    f.t = 1.0
    f.q += [encode_pose(sample(0.995), 65535), encode_pose(sample(0.9955), 65536)]
    assert len(r.step(1.0, mav())[0]) == 2 and r.dropped_old == 0


def test_a_simulation_clock_slower_than_ours_is_not_taken_for_lateness():
    # `arq-sim serve` on a loaded machine: simulated time runs at half the wall clock's rate, so
    # arrival - capture grows 5 ms per pose; PX4 (on the same simulated clock) sees no delay
    f, r = relay(same_clock=False)
    for k in range(200):
        f.t = 10.0 + 0.010 * k
        f.q.append(encode_pose(sample(1.0 + 0.005 * k), k))
        msgs, warnings = r.step(f.t, mav())
        assert len(msgs) == 1 and warnings == []
    assert r.dropped_late == 0
    # the same arrivals on a comparable clock are late: 0.5 s behind after 1 s
    f, r = relay(same_clock=True)
    for k in range(200):
        f.t = 10.0 + 0.010 * k
        f.q.append(encode_pose(sample(1.0 + 0.005 * k), k))
        r.step(f.t, mav())
    assert r.dropped_late > 150


def test_udp_source_reads_the_stream_and_counts_garbage():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    src = open_source(f"udpin://127.0.0.1:{port}", lambda: 3.0)
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            tx.sendto(encode_pose(sample(2.99), 1), ("127.0.0.1", port))
            tx.sendto(b"garbage", ("127.0.0.1", port))
            tx.sendto(encode_pose(sample(2.995), 2), ("127.0.0.1", port))
        got = []
        deadline = time.monotonic() + 2.0
        while len(got) < 2 and time.monotonic() < deadline:
            got += src.poll()
            time.sleep(0.01)
        assert [p.seq for p in got] == [1, 2] and all(p.t_s == 3.0 for p in got)
        assert src.bad == 1
    finally:
        src.close()


@pytest.mark.parametrize("url", ["", "udp://1.2.3.4:5", "udpin://127.0.0.1:70000", "motioncapture://vicon",
                                 "tcp://127.0.0.1:5"])
def test_bad_mocap_urls_are_one_line_errors(url):
    with pytest.raises(UserError, match="--mocap"):
        open_source(url, lambda: 0.0)


def test_motioncapture_package_mock_system():
    pytest.importorskip("motioncapture", reason="the optional `mocap` extra (pip install 'arq-stack[mocap]')")
    clock = time.monotonic
    src = open_source("motioncapture://mock/arq?rigid_bodies=arq(1.0,2.0,0.5,1,0,0,0)", clock)
    try:
        r = MocapRelay(src)
        deadline = time.monotonic() + 3.0
        msgs = []
        while len(msgs) < 3 and time.monotonic() < deadline:
            msgs += r.step(clock(), mav())[0]
            time.sleep(0.01)
        assert len(msgs) >= 3 and r.state is MocapState.OK
        assert (msgs[0].x, msgs[0].y, msgs[0].z) == pytest.approx((1.0, -2.0, -0.5))
        assert np.isnan(msgs[0].vx)  # the package gives no velocity
    finally:
        src.close()
