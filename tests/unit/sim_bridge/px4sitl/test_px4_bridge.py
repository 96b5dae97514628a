"""The lockstep bridge against a scripted stand-in for PX4's simulator_mavlink client (no PX4 needed):
what PX4 receives per step, how answers are matched to steps, and what happens when PX4 goes quiet."""
import socket
import threading

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from sim_bridge.dynamics import QUAD, floor
from sim_bridge.px4sitl.bridge import BridgeConfig, Px4Bridge, SimulatorLink
from sim_bridge.px4sitl.mocap import MocapStream, MocapStreamConfig
from sim_bridge.px4sitl.process import Px4Error
from sim_bridge.px4sitl.world import Px4World
from sim_bridge.world import WorldConfig

M = mavlink2


class FakeProcess:
    def check_alive(self) -> None:
        pass

    def error(self, what: str) -> Px4Error:
        return Px4Error(f"PX4 {what}")


class FakePx4(threading.Thread):
    """Connects like simulator_mavlink and answers each HIL_SENSOR with motors at `u` (armed, lockstep),
    stamped with the sensor's time; stops answering after `answers` steps (None: never)."""

    def __init__(self, port: int, u: float = 0.5, answers: int | None = None, stale_first: bool = False):
        super().__init__(daemon=True)
        self.sock = socket.create_connection(("127.0.0.1", port))
        self.u, self.answers, self.stale_first = u, answers, stale_first
        self.received: list = []
        self._mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
        self._parser = M.MAVLink(None)
        self.stop = False

    def run(self) -> None:
        n = 0
        while not self.stop:
            try:
                data = self.sock.recv(65536)
            except OSError:
                return
            if not data:
                return
            for m in self._parser.parse_buffer(data) or ():
                self.received.append(m)
                if m.get_type() != "HIL_SENSOR" or (self.answers is not None and n >= self.answers):
                    continue
                out = b""
                if self.stale_first and n > 0:  # a late answer to the previous step arrives first
                    out += M.MAVLink_hil_actuator_controls_message(m.time_usec - 4000, [0.0] * 16, 129, 1).pack(self._mav)
                out += M.MAVLink_hil_actuator_controls_message(m.time_usec, [self.u] * 4 + [0.0] * 12, 129, 1).pack(self._mav)
                self.sock.sendall(out)
                n += 1


def make_world(answer_timeout_s: float = 1.0):
    link = SimulatorLink(0)
    cfg = BridgeConfig(answer_timeout_s=answer_timeout_s)
    bridge = Px4Bridge(link, cfg, MocapStream(MocapStreamConfig(), np.random.default_rng(0)),
                       QUAD.max_thrust_per_motor_N, np.random.default_rng(1), FakeProcess())
    world = Px4World(WorldConfig(robot="quad", walls=(floor(),), seed=0), bridge)
    return link, bridge, world


@pytest.fixture
def rig():
    link, bridge, world = make_world()
    yield link, bridge, world
    link.close()


def connect(link, **kw) -> FakePx4:
    fake = FakePx4(link.port, **kw)
    link.accept(5.0, lambda: None)
    fake.start()
    return fake


def test_each_step_sends_px4_what_it_needs_in_order(rig):
    link, bridge, world = rig
    fake = connect(link, u=0.0)  # motors off: the robot rests on the floor
    world.advance(0.2)
    fake.stop = True
    sensors = [m for m in fake.received if m.get_type() == "HIL_SENSOR"]
    assert [m.time_usec for m in sensors] == list(range(0, 200_000, 4000))  # 250 Hz, PX4's clock = ours
    assert all(m.fields_updated & 0x3F == 0x3F for m in sensors)
    assert [k for k, m in enumerate(sensors) if m.fields_updated & 0x1C0] == list(range(0, 50, 2))  # mag 125 Hz
    assert [k for k, m in enumerate(sensors) if m.fields_updated & 0x1A00] == list(range(0, 50, 5))  # baro 50 Hz
    # at rest on the floor: the accelerometer reads -g on FRD z
    assert np.mean([m.zacc for m in sensors[1:]]) == pytest.approx(-9.81, abs=0.05)
    # motion capture: 200 Hz, each sent right after the HIL_SENSOR of the step that delivers it, >= 5 ms late
    last_sensor_us, odo = None, []
    for m in fake.received:
        if m.get_type() == "HIL_SENSOR":
            last_sensor_us = m.time_usec
        elif m.get_type() == "ODOMETRY":
            odo.append((m.time_usec, last_sensor_us))
            assert m.estimator_type == M.MAV_ESTIMATOR_TYPE_VISION
    assert [c for c, _ in odo] == list(range(0, 195_000, 5000))  # the last step (196 ms) delivers 190 ms
    delays = [d - c for c, d in odo]
    assert min(delays) >= 5000 and max(delays) < 9000
    assert np.mean(delays) == pytest.approx(6500, abs=300)  # what EKF2_EV_DELAY is set to
    gt = [m for m in fake.received if m.get_type() == "HIL_STATE_QUATERNION"]
    assert len(gt) == 10  # 50 Hz, PX4's ground-truth log only


def test_px4s_motor_commands_drive_our_motors(rig):
    link, bridge, world = rig
    connect(link, u=0.5)
    world.advance(0.3)
    assert world.armed and world.truth().armed
    # 10 time constants of the 30 ms motor lag: the rotors are at half of their maximum thrust
    assert world.truth().rotor_thrusts_N == pytest.approx([0.5 * QUAD.max_thrust_per_motor_N] * 4, rel=1e-3)
    # every step from PX4's first answer on waited for its own answer (before it, PX4 "boots" and
    # steps do not wait: on a loaded machine the stand-in may miss the first one or two)
    before_first = round(bridge.stats.first_answer_t_s / bridge.cfg.step_s)
    assert before_first < 10 and bridge.stats.answers == bridge.stats.steps - before_first


def test_answers_are_matched_to_their_step(rig):
    link, bridge, world = rig
    connect(link, u=0.5, stale_first=True)  # every answer preceded by a zero-thrust answer to the previous step
    world.advance(0.3)
    assert world.truth().rotor_thrusts_N == pytest.approx([0.5 * QUAD.max_thrust_per_motor_N] * 4, rel=1e-3)


def test_px4_going_quiet_is_an_error_not_a_hang():
    link, bridge, world = make_world(answer_timeout_s=0.05)
    try:
        connect(link, answers=20)
        with pytest.raises(Px4Error, match="stopped answering the simulator"):
            world.advance(5.0)
        assert 20 <= world.t_s / 0.004 <= 20 + bridge.cfg.max_missed_answers + 1
    finally:
        link.close()


def test_on_the_companion_route_the_mocap_leaves_as_the_udp_stream_not_as_odometry(rig):
    from arq_contracts import mocap_wire as mw
    import struct

    link, bridge, world = rig
    datagrams: list[bytes] = []
    bridge.mocap_sink = datagrams.append
    fake = connect(link, u=0.0)
    world.advance(0.2)
    fake.stop = True
    assert [m for m in fake.received if m.get_type() == "ODOMETRY"] == []  # nothing for PX4 on this link
    poses = [struct.unpack(mw.POSE_FORMAT, d) for d in datagrams]
    assert all(len(d) == mw.POSE_LEN for d in datagrams)
    assert [p[3] for p in poses] == list(range(len(poses)))  # seq
    assert [p[4] for p in poses] == list(range(0, 195_000, 5000))  # 200 Hz captures, the same as the direct path
    assert all(p[0] == mw.MAGIC and p[1] == mw.VERSION and p[2] == mw.FLAG_VELOCITY | mw.FLAG_SIM_CLOCK for p in poses)
    # at rest on the floor, level: the pose is the world's, in NWU / FLU
    assert np.allclose([p[5:8] for p in poses], world.truth().pos_nwu_m, atol=0.01)
    assert np.allclose([p[8:12] for p in poses], (1.0, 0.0, 0.0, 0.0), atol=0.01)
