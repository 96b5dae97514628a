"""The simulator side of PX4's simulator_mavlink link: a TCP server (PX4 connects to 4560+i) and
the lockstep exchange, one step per HIL_SENSOR:

    send HIL_SENSOR(t) [+ ODOMETRY due at t] [+ HIL_STATE_QUATERNION(t)]
    wait for the HIL_ACTUATOR_CONTROLS PX4 computes from it (its time_usec is PX4's clock, i.e. t)
    -> motor commands for [t, t + step]

PX4's clock only moves with our HIL_SENSOR time stamps: when we stop, PX4's time stops. Before
PX4's first answer (it boots, and skips a few) steps are paced to the wall clock and not waited
for; after it, every step waits for its answer, with a timeout (PX4 dead or stuck -> Px4Error).
"""
from __future__ import annotations

import select
import socket
import time
from dataclasses import dataclass, field
from typing import Callable, TYPE_CHECKING
from collections.abc import Iterable, Sequence

from pymavlink.dialects.v20 import common as mavlink2

from arq_contracts.errors import UserError
from arq_contracts.types import ImuSample

from . import hil_codec as hc
from ..dynamics.state import OMEGA, POS, QUAT, VEL
from .mocap import MocapStream, encode_pose
from .process import Px4Error

if TYPE_CHECKING:
    import numpy as np

M = mavlink2


class _Sink:
    def __init__(self):
        self.buf = bytearray()

    def write(self, data) -> None:
        self.buf += data


class SimulatorLink:
    """TCP server for one PX4 (PX4 is the client and retries every 0.5 ms until we listen)."""

    def __init__(self, port: int, host: str = "127.0.0.1"):
        self.port = int(port)
        self.server = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.server.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.server.bind((host, self.port))
        except OSError as exc:
            self.server.close()
            raise UserError(f"simulator port tcp://{host}:{self.port}: cannot bind ({exc.strerror or exc}); port in use?")
        self.server.listen(1)
        self.port = self.server.getsockname()[1]  # (port 0: any free one, for tests)
        self.conn: socket.socket | None = None
        self._sink = _Sink()
        self._mav = mavlink2.MAVLink(self._sink, srcSystem=1, srcComponent=M.MAV_COMP_ID_SYSTEM_CONTROL + 1)
        self._parser = mavlink2.MAVLink(None)
        self._parser.robust_parsing = True
        self._rx = bytearray()  # receive_answers: bytes of an incomplete frame
        self.closed_by_peer = False

    def accept(self, timeout_s: float, alive: Callable[[], None]) -> None:
        """Wait for PX4 to connect; `alive()` raises if PX4 died meanwhile."""
        deadline = time.monotonic() + timeout_s
        while self.conn is None:
            r, _, _ = select.select([self.server], [], [], 0.1)
            if r:
                self.conn, _ = self.server.accept()
                self.conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                return
            alive()
            if time.monotonic() > deadline:
                raise Px4Error(f"PX4 did not connect to the simulator port tcp 127.0.0.1:{self.port} within {timeout_s:g} s")

    def encode(self, msgs: Iterable[mavlink2.MAVLink_message | hc.Payload]) -> bytes:
        """pymavlink messages and hil_codec.Payloads as the bytes of one write (one sequence)."""
        mav = self._mav
        for m in msgs:
            if isinstance(m, hc.Payload):
                self._sink.write(hc.frame_v2(m, mav.seq, mav.srcSystem, mav.srcComponent))
                mav.seq = (mav.seq + 1) % 256
            else:
                mav.send(m)
        data = bytes(self._sink.buf)
        self._sink.buf.clear()
        return data

    def send(self, msgs: Iterable[mavlink2.MAVLink_message | hc.Payload]) -> None:
        """Send pymavlink messages and hil_codec.Payloads in one write."""
        data = self.encode(msgs)
        try:
            self.conn.sendall(data)
        except OSError as exc:
            self.closed_by_peer = True
            raise Px4Error(f"PX4 closed the simulator link ({exc.strerror or exc})") from None

    def _recv_within(self, timeout_s: float) -> bytes:
        """The bytes that arrive within timeout_s (b"": none, or PX4 closed the link: closed_by_peer)."""
        r, _, _ = select.select([self.conn], [], [], max(0.0, timeout_s))
        if not r:
            return b""
        try:
            data = self.conn.recv(65536)
        except OSError:
            data = b""
        if not data:
            self.closed_by_peer = True
        return data

    def receive(self, timeout_s: float) -> list:
        """Messages that arrive within timeout_s (returns as soon as some have)."""
        data = self._recv_within(timeout_s)
        return (self._parser.parse_buffer(data) or []) if data else []

    def receive_answers(self, timeout_s: float) -> list[hc.ActuatorCommand]:
        """The HIL_ACTUATOR_CONTROLS that arrive within timeout_s, decoded without pymavlink's parser
        (hil_codec.take_frames / actuator_command_from_frame); PX4's other messages are skipped."""
        data = self._recv_within(timeout_s)
        if not data:
            return []
        rx = self._rx
        rx += data
        out = []
        for msg_id, frame in hc.take_frames(rx):
            if msg_id == M.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS:
                cmd = hc.actuator_command_from_frame(frame)
                if cmd is not None:
                    out.append(cmd)
                else:  # MAVLink 1, signed, or damaged: pymavlink's verdict
                    out += [hc.actuator_command(m) for m in self._parser.parse_buffer(frame) or ()
                            if m.get_type() == "HIL_ACTUATOR_CONTROLS"]
        return out

    def close(self) -> None:
        for s in (self.conn, self.server):
            if s is not None:
                try:
                    s.close()
                except OSError:
                    pass
        self.conn = None


@dataclass(frozen=True)
class BridgeConfig:
    step_s: float = 0.004  # HIL_SENSOR period: 250 Hz, PX4's IMU_INTEG_RATE for simulation
    mag_every: int = 2  # 125 Hz
    baro_every: int = 5  # 50 Hz
    ground_truth_every: int = 5  # HIL_STATE_QUATERNION at 50 Hz, the rate PX4 logs it (0: never)
    gps: bool = False  # HIL_GPS at 10 Hz, for users who want GPS instead of mocap
    mag_noise_gauss: float = 0.002
    baro_noise_hPa: float = 0.012
    answer_timeout_s: float = 3.0  # after PX4's first answer, per step
    max_missed_answers: int = 3  # consecutive timed-out steps before PX4 counts as stuck
    #: HIL_SENSOR packed and HIL_ACTUATOR_CONTROLS decoded without pymavlink's message objects and
    #: parser (the same bytes; hil_codec's fast path). False: pymavlink's, the reference
    fast_codec: bool = True
    site: hc.Site = field(default_factory=hc.Site)


@dataclass
class BridgeStats:
    steps: int = 0
    answers: int = 0
    missed: int = 0
    wait_s: float = 0.0  # wall time spent waiting for PX4's answers
    first_answer_t_s: float | None = None


class Px4Bridge:
    """One lockstep step per `exchange(t, imu, x, accel)`. `process` (a Px4Process) turns a
    timeout into a Px4Error with the tail of PX4's log (and says so when PX4 has exited)."""

    def __init__(self, link: SimulatorLink, cfg: BridgeConfig, mocap: MocapStream, max_thrust_per_motor_N: float,
                 rng, process, realtime_before_first_answer: bool = True):
        self.link = link
        self.cfg = cfg
        self.mocap = mocap
        self.f_max_N = float(max_thrust_per_motor_N)
        self.rng = rng
        self.process = process
        self.pace_boot = realtime_before_first_answer
        self.stats = BridgeStats()
        self.last: hc.ActuatorCommand | None = None
        self.armed = False
        self.statustext: list[str] = []
        self._k = 0
        self._wall_prev: float | None = None
        #: None: the mocap goes to PX4 on this link as ODOMETRY (the direct path). A callable: each
        #: pose leaves as one datagram of the motion-capture UDP stream (arq_contracts.mocap_wire),
        #: handed to it for the companion to forward to PX4 (a MocapUdpPublisher's send, a list's append)
        self.mocap_sink: Callable[[bytes], None] | None = None
        self._mocap_seq = 0

    def sensor_messages(self, t_s: float, imu: ImuSample, x: np.ndarray, accel_nwu_m_s2: Sequence[float]) -> list:
        """What PX4 gets at t_s: HIL_SENSOR (+ mag, baro on their rates), due mocap, ground truth."""
        c = self.cfg
        t_us = int(round(t_s * 1e6))
        q = x[QUAT].tolist()
        mag = baro = None
        if self._k % c.mag_every == 0:
            m = hc.mag_body_frd_gauss(q, c.site)
            n = self.rng.normal(0.0, c.mag_noise_gauss, 3).tolist()
            mag = (m[0] + n[0], m[1] + n[1], m[2] + n[2])
        if self._k % c.baro_every == 0:
            b = hc.baro_at(float(x[POS][2]), c.site)
            baro = hc.Baro(b.abs_pressure_hPa + float(self.rng.normal(0.0, c.baro_noise_hPa)), b.pressure_alt_m,
                           b.temperature_degC)
        sensor = hc.hil_sensor_payload if c.fast_codec else hc.hil_sensor
        msgs = [sensor(t_us, imu.accel_flu_m_s2, imu.gyro_flu_rad_s, mag, baro)]
        mc = self.mocap.cfg
        for s in self.mocap.due(t_s):
            if self.mocap_sink is None:
                msgs.append(hc.odometry(int(round(s.t_capture_s * 1e6)), s.pos_nwu_m, s.q_wxyz, s.vel_nwu_m_s,
                                        mc.pos_noise_m, mc.att_noise_rad, mc.vel_noise_m_s))
            else:
                self.mocap_sink(encode_pose(s, self._mocap_seq))
                self._mocap_seq += 1
        if c.gps and self._k % max(1, round(0.1 / c.step_s)) == 0:
            msgs.append(hc.hil_gps(t_us, x[POS].tolist(), x[VEL].tolist(), c.site))
        if c.ground_truth_every and self._k % c.ground_truth_every == 0:
            msgs.append(hc.hil_state_quaternion(t_us, x[POS].tolist(), x[VEL].tolist(), q, x[OMEGA].tolist(),
                                                accel_nwu_m_s2, c.site))
        return msgs

    def exchange(self, t_s: float, imu: ImuSample, x: np.ndarray, accel_nwu_m_s2: Sequence[float]) -> list[float]:
        """Send the step's messages, wait for PX4's answer, return the rotor thrust commands [N]."""
        t_us = int(round(t_s * 1e6))
        msgs = self.sensor_messages(t_s, imu, x, accel_nwu_m_s2)
        self._k += 1
        self.stats.steps += 1
        if self.last is None and self.pace_boot:
            # PX4 boots in wall time: do not race its clock ahead while nothing answers
            now = time.monotonic()
            if self._wall_prev is not None:
                delay = self._wall_prev + self.cfg.step_s - now
                if delay > 0:
                    time.sleep(delay)
            self._wall_prev = time.monotonic()
        self.link.send(msgs)
        w0 = time.monotonic()
        got = self._await_answer(t_us)
        self.stats.wait_s += time.monotonic() - w0
        if got:
            self.stats.answers += 1
            if self.stats.first_answer_t_s is None:
                self.stats.first_answer_t_s = t_s
        if self.last is None:
            return [0.0, 0.0, 0.0, 0.0]
        self.armed = self.last.armed
        return hc.motor_thrusts_N(self.last, self.f_max_N)

    def _await_answer(self, t_us: int) -> bool:
        """True when the answer to the step at t_us came (an answer stamped >= t_us)."""
        booting = self.last is None
        timeout = 0.002 if booting else self.cfg.answer_timeout_s
        deadline = time.monotonic() + timeout
        fast = self.cfg.fast_codec
        while True:
            wait_s = max(0.0, deadline - time.monotonic())
            if fast:
                cmds = self.link.receive_answers(wait_s)
            else:
                cmds = [hc.actuator_command(m) for m in self.link.receive(wait_s)
                        if m.get_type() == "HIL_ACTUATOR_CONTROLS"]
            for cmd in cmds:
                self.last = cmd
                if cmd.time_us >= t_us:
                    self.stats.missed = 0
                    return True
            if self.link.closed_by_peer:
                time.sleep(0.2)  # let an exit code appear
                self.process.check_alive()
                raise self.process.error("closed the simulator link")
            if time.monotonic() >= deadline:
                if booting:
                    return False
                self.process.check_alive()
                self.stats.missed += 1
                if self.stats.missed >= self.cfg.max_missed_answers:
                    raise self.process.error(f"stopped answering the simulator ({self.stats.missed} steps of "
                                             f"{timeout:g} s without HIL_ACTUATOR_CONTROLS)")
                return False
