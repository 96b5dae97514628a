"""The real companion flying real PX4 SITL in lockstep with our physics, on simulated time.

arq_experiments.runner.LockstepRun (the companion's own CompanionCycle, the same Trace and scoring)
over `Px4Lockstep`, a world with sim_bridge.lockstep.Lockstep's interface whose autopilot is PX4
(sim_bridge.px4sitl): PX4 is a process on UDP, as on the robot, and the world steps one PX4
exchange per companion cycle (both 4 ms). Each cycle, at sim time t:

  1. `mavlink_out()` drains PX4's telemetry for t: what is queued on the companion's UDP socket,
     and more while a PX4 MAVLink sender thread is still runnable (PX4's senders wake when its
     clock moves, i.e. at our HIL_SENSOR, and run SCHED_FIFO above every ordinary process, so they
     have almost always sent before the actuator answer is in; docs/px4.md section 5);
  2. the companion cycle steps (the Nano's bytes since the last cycle come from the world);
  3. `mavlink_in()` sends its bytes to PX4 (UDP 14580+i), which stamps them on its clock (= t);
  4. `advance(4 ms)`: one HIL_SENSOR -> PX4 -> HIL_ACTUATOR_CONTROLS exchange.
With MocapRoute.COMPANION (the default) the motion capture due in that exchange leaves as the
UDP stream's datagrams (`mocap_out`), which the companion's MocapRelay forwards to PX4 as ODOMETRY
in its next cycle (step 2): simulator -> companion -> PX4, as on the robot.

PX4 is not bit-reproducible (its threads run on the wall clock between our steps), so two runs of a
seed differ slightly.
"""
from __future__ import annotations

import dataclasses
import select
import socket
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Callable, Iterator, Mapping, TYPE_CHECKING
from collections.abc import Sequence

from pymavlink.dialects.v20 import common as mavlink2

from arq_contracts.errors import UserError
from arq_contracts.px4 import PX4_COMPONENT_ID, PX4_SYSTEM_ID
from arq_experiments.runner import LockstepRun, mocap_relay
from companion.config import CompanionConfig
from sim_bridge.px4sitl.process import ThreadProbe
from sim_bridge.px4sitl.session import MocapRoute, Px4Sitl, Px4SitlConfig

if TYPE_CHECKING:
    from sim_bridge.dynamics.params import RobotParams
    from sim_bridge.dynamics.shapes import Obstacle
    from sim_bridge.world import Truth

QUIET_S = 0.0005  # the quiet-window drain (no thread probe): drained once nothing arrived for this long
DRAIN_MAX_S = 0.02
SENDER_THREADS = "mavlink_if"  # PX4's MAVLink sender threads (mavlink_if0 GCS, if1 offboard, ...)
_POLL_S = 0.0001


def heartbeats(data: bytes) -> list[tuple[int, int, int, int]]:
    """(sysid, compid, custom_mode, base_mode) of each HEARTBEAT in a MAVLink byte stream, found by
    walking the frame headers (nothing else is decoded: the companion's own parser does that)."""
    out = []
    i, n = 0, len(data)
    while i + 8 <= n:
        stx = data[i]
        if stx == 0xFD:  # MAVLink 2: len, incompat, compat, seq, sys, comp, msgid[3], payload, crc[2], sig[13]?
            ln = data[i + 1]
            end = i + 12 + ln + (13 if data[i + 2] & 0x01 else 0)
            if data[i + 7] == 0 and data[i + 8] == 0 and data[i + 9] == 0:
                p = bytes(data[i + 10:i + 10 + ln]).ljust(9, b"\0")  # trailing zeros are truncated on the wire
                out.append((data[i + 5], data[i + 6], int.from_bytes(p[0:4], "little"), p[6]))
        elif stx == 0xFE:  # MAVLink 1: len, seq, sys, comp, msgid, payload, crc[2]
            ln = data[i + 1]
            end = i + 8 + ln
            if data[i + 5] == 0 and ln >= 9:
                p = data[i + 6:i + 6 + ln]
                out.append((data[i + 3], data[i + 4], int.from_bytes(p[0:4], "little"), p[6]))
        else:
            i += 1
            continue
        i = end
    return out


def take_queued(sock: socket.socket, buf: bytearray, out: bytearray) -> None:
    """Append every datagram already queued on the (non-blocking) socket to `out`, through `buf`."""
    view = memoryview(buf)
    while True:
        try:
            n = sock.recv_into(buf)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            return
        out += view[:n]


def drain_udp(sock: socket.socket, quiet_s: float = QUIET_S, max_s: float = DRAIN_MAX_S,
              sender_busy: Callable[[], bool] | None = None, buf: bytearray | None = None) -> bytes:
    """PX4's telemetry for the instant. With `sender_busy` (whether a PX4 MAVLink sender thread is
    still runnable): what is queued, plus what arrives while a sender runs. Without it: everything
    that arrives until the socket has been quiet for quiet_s. At most max_s either way."""
    buf = buf if buf is not None else bytearray(65536)
    out = bytearray()
    t_end = time.monotonic() + max_s
    if sender_busy is not None:
        take_queued(sock, buf, out)
        while sender_busy() and time.monotonic() < t_end:
            select.select([sock], [], [], _POLL_S)
            take_queued(sock, buf, out)
        return bytes(out)
    while True:
        r, _, _ = select.select([sock], [], [], quiet_s)
        if not r:
            return bytes(out)
        take_queued(sock, buf, out)
        if time.monotonic() > t_end:
            return bytes(out)


class Px4Lockstep:
    """sim_bridge.lockstep.Lockstep's interface over a started Px4Sitl: the companion's link is
    PX4's own offboard link (UDP 14540+i <- 14580+i), the Nano's bytes come from the world."""

    def __init__(self, sitl: Px4Sitl, measure_telemetry_age: bool = False, mocap_route: MocapRoute | None = None,
                 probe_senders: bool = True):
        """probe_senders: drain the telemetry by watching PX4's MAVLink sender threads (/proc; the
        quiet-window drain where there is none, or with False: the old path, for benchmarks)."""
        self.sitl = sitl
        self.world = sitl.world
        self.mocap_route = MocapRoute(mocap_route or sitl.cfg.mocap_route)
        self._mocap: list[bytes] = []
        if self.mocap_route is MocapRoute.COMPANION:  # from now on the poses go through the companion
            sitl.bridge.mocap_sink = self._mocap.append
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)  # never drop telemetry
        try:
            self.sock.bind(("127.0.0.1", sitl.offboard_port))
        except OSError as exc:
            self.sock.close()
            raise UserError(f"udp 127.0.0.1:{sitl.offboard_port} (PX4's offboard link): cannot bind ({exc.strerror or exc})")
        self.sock.setblocking(False)
        self.px4_addr = ("127.0.0.1", 14580 + sitl.instance)
        #: how old PX4's telemetry is when the companion gets it [ms] (benchmarks: measure_telemetry_age)
        self.telemetry_age_ms: list[float] = []
        self._age_parser = mavlink2.MAVLink(None) if measure_telemetry_age else None
        probe = ThreadProbe(sitl.process.proc.pid, SENDER_THREADS) if probe_senders else None
        self._senders = probe if probe else None
        self._buf = bytearray(65536)
        #: how often a drain found a PX4 MAVLink sender still runnable and waited for it (0.1 ms polls)
        self.sender_busy_polls = 0

    @property
    def t_s(self) -> float:
        return self.world.t_s

    @property
    def physics_dt_s(self) -> float:
        return self.world.dt_s

    @property
    def truth(self) -> Truth:
        return self.world.truth()

    def advance(self, dt_s: float) -> None:
        self.world.advance(dt_s)

    def mavlink_out(self, link_id: str = "companion") -> bytes:
        data = drain_udp(self.sock, sender_busy=self._sender_busy if self._senders is not None else None,
                         buf=self._buf)
        if data:  # PX4's flight mode for the world's commander view (the experiments' scoring reads it)
            for sysid, compid, custom_mode, base_mode in heartbeats(data):
                if (sysid, compid) == (PX4_SYSTEM_ID, PX4_COMPONENT_ID):
                    self.world.autopilot.commander.report_heartbeat(custom_mode, base_mode)
        if self._age_parser is not None and data:
            t_ms = self.world.t_s * 1000.0
            for m in self._age_parser.parse_buffer(data) or ():
                if getattr(m, "time_boot_ms", None) is not None:
                    self.telemetry_age_ms.append(t_ms - m.time_boot_ms)
        return data

    def _sender_busy(self) -> bool:
        busy = self._senders.runnable()
        self.sender_busy_polls += busy
        return busy

    def mavlink_in(self, data: bytes, link_id: str = "companion") -> None:
        if data:
            self.sock.sendto(data, self.px4_addr)

    def hall_out(self) -> bytes:
        return self.world.take_hall()

    def mocap_out(self) -> list[bytes]:
        """The motion-capture datagrams published since the last call (MocapRoute.COMPANION)."""
        out = self._mocap[:]
        self._mocap.clear()  # in place: the bridge's sink appends to this list
        return out

    def close(self) -> None:
        """The companion is gone: PX4 gets the mocap on the direct path again (the world may go on)."""
        if self.sitl.bridge is not None:
            self.sitl.bridge.mocap_sink = None
        self.sock.close()


def px4_lockstep_run(sitl: Px4Sitl, mission: str, config: CompanionConfig,
                     measure_telemetry_age: bool = False, mocap_route: MocapRoute | None = None,
                     probe_senders: bool = True) -> LockstepRun:
    """A LockstepRun of `mission` on a started Px4Sitl (close `run.ls` when done).

    mocap_route (default: the Px4SitlConfig's): COMPANION gives the companion a motion-capture
    input (companion.mocap.MocapRelay over the world's UDP-stream datagrams) that forwards every
    pose to PX4 as ODOMETRY, as on the robot; DIRECT leaves the bridge sending it to PX4 itself.
    """
    if abs(1.0 / config.control.rate_hz - sitl.cfg.bridge.step_s) > 1e-9:
        raise UserError(f"the companion's rate {config.control.rate_hz:g} Hz must equal PX4's lockstep rate "
                        f"{1.0 / sitl.cfg.bridge.step_s:g} Hz")
    ls = Px4Lockstep(sitl, measure_telemetry_age, mocap_route, probe_senders)
    run = LockstepRun(sitl.cfg.robot, mission, config, physics_hz=sitl.cfg.physics_hz, lockstep=ls)
    if ls.mocap_route is MocapRoute.COMPANION:
        run.companion.mocap = mocap_relay(ls, sitl.cfg.mocap)
    return run


@contextmanager
def open_px4_run(robot: str, mission: str, config: CompanionConfig, seed: int = 0,
                 walls: Sequence[Obstacle] | None = None, start_pos_nwu_m: Sequence[float] = (0.0, 0.0, 0.0),
                 px4_dir: str | None = None, run_dir: str | Path | None = None, params: RobotParams | None = None,
                 start_yaw_rad: float = 0.0, sitl_options: Mapping[str, Any] | None = None,
                 run_tag: str | None = None, **world_kw: Any) -> Iterator[LockstepRun]:
    """PX4 booted for one trial (its own instance and run folder), the run ready to fly:

        with open_px4_run("arq", "wall", cfg, seed=3, px4_dir=None) as run:   # $ARQ_PX4_DIR
            res = run.run(60.0, stop=...)

    run_dir: where PX4's console and ULog stay (run_dir_for(run_dir, run_tag) below it: DATE-TIME-run_tag,
    run_tag default px4-ROBOT-MISSION-SEED); None: a temporary folder, removed afterwards (a 20 s trial
    logs ~8 MB). params: a RobotParams for the world and for PX4's airframe parameters;
    start_yaw_rad: the initial heading. Other world
    options (the emulated autopilot's) cannot apply to PX4: UserError. sitl_options: other
    Px4SitlConfig fields (benchmarks and diagnostics: bridge, extra_params, mocap, mocap_route).
    """
    if world_kw:
        raise UserError(f"{', '.join(sorted(world_kw))} cannot be used with --autopilot px4 (emulated autopilot only)")
    import shutil
    import tempfile

    from sim_bridge.px4sitl.locate import locate_px4
    from sim_bridge.px4sitl.session import run_dir_for

    build = locate_px4(px4_dir)
    cfg = Px4SitlConfig(robot=robot, walls=tuple(walls) if walls is not None else None, seed=seed,
                        start_pos_nwu_m=tuple(float(v) for v in start_pos_nwu_m), start_yaw_rad=float(start_yaw_rad),
                        params=params)
    if sitl_options:
        cfg = dataclasses.replace(cfg, **sitl_options)
    keep = run_dir is not None
    d = run_dir_for(run_dir, run_tag or f"px4-{robot}-{mission}-{seed}") if keep else Path(tempfile.mkdtemp(prefix="arq-px4-"))
    try:
        with Px4Sitl(build, cfg, d) as sitl:
            run = px4_lockstep_run(sitl, mission, config)
            try:
                yield run
            finally:
                run.ls.close()
    finally:
        if not keep:
            shutil.rmtree(d, ignore_errors=True)
