"""The real companion flying real PX4 SITL in lockstep with our physics, on simulated time.

Like arq_experiments.runner.LockstepRun, but the autopilot is PX4 (sim_bridge.px4sitl): PX4 is a
process on UDP, as on the robot; the world steps one PX4 exchange per companion cycle (both 4 ms).
Each cycle, at sim time t:

  1. drain PX4's telemetry for t: read the companion's UDP socket until it is quiet (PX4's MAVLink
     thread wakes when its clock moves, i.e. after our HIL_SENSOR, and sends within a fraction of a ms);
  2. the Nano's bytes since the last cycle; core.step(t, inputs) -> setpoints and requests;
  3. send them to PX4 (UDP 14580+i), which stamps them on its clock (= t);
  4. advance the world 4 ms: one HIL_SENSOR -> PX4 -> HIL_ACTUATOR_CONTROLS exchange.

PX4 is not bit-reproducible (its threads run on the wall clock between our steps), so two runs of a
seed differ slightly. (When companion/cycle.py's transport interface lands on main this becomes
one more transport of it.)
"""
from __future__ import annotations

import math
import select
import socket
import time
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from arq_contracts.errors import UserError
from arq_contracts.types import StampedHallFrame
from companion.config import CompanionConfig
from companion.control.se3 import pitch_of, tilt_of
from companion.core import CompanionCore
from companion.hall.codec import FrameDecoder
from companion.mavlink.session import OffboardSession
from arq_experiments.runner import RunResult, Trace
from sim_bridge.px4sitl.session import Px4Sitl, Px4SitlConfig

QUIET_S = 0.0005  # telemetry drained once nothing arrived for this long after the step
DRAIN_MAX_S = 0.02


class _Wire:
    def __init__(self):
        self.buf = bytearray()

    def write(self, data) -> None:
        self.buf += data


def drain_udp(sock: socket.socket, quiet_s: float = QUIET_S, max_s: float = DRAIN_MAX_S) -> bytes:
    """Everything that arrives until the socket has been quiet for quiet_s (at most max_s)."""
    out = bytearray()
    t_end = time.monotonic() + max_s
    while True:
        r, _, _ = select.select([sock], [], [], quiet_s)
        if not r:
            return bytes(out)
        while True:
            try:
                out += sock.recv(65535)
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
        if time.monotonic() > t_end:
            return bytes(out)


class _WorldView:
    """What LockstepRun's `ls` offers the experiments: the world, its time, its ground truth."""

    def __init__(self, world):
        self.world = world

    @property
    def t_s(self) -> float:
        return self.world.t_s

    @property
    def truth(self):
        return self.world.truth()


class Px4LockstepRun:
    """A companion mission on a started Px4Sitl; `run(t_max_s, stop=...)` -> runner.RunResult.

    Offers what arq_experiments.runner.LockstepRun offers the experiments (`ls.world`, `ls.t_s`,
    `ls.truth`, `core`, the same Trace columns), so they score PX4 trials with the same code.
    """

    def __init__(self, sitl: Px4Sitl, mission: str, config: CompanionConfig):
        if abs(1.0 / config.control.rate_hz - sitl.cfg.bridge.step_s) > 1e-9:
            raise UserError(f"the companion's rate {config.control.rate_hz:g} Hz must equal PX4's lockstep rate "
                            f"{1.0 / sitl.cfg.bridge.step_s:g} Hz")
        self.sitl = sitl
        self.world = sitl.world
        self.ls = _WorldView(sitl.world)
        self.cfg = config
        self.dt_s = sitl.cfg.bridge.step_s
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)  # never drop telemetry
        try:
            self.sock.bind(("127.0.0.1", sitl.offboard_port))
        except OSError as exc:
            self.sock.close()
            raise UserError(f"udp 127.0.0.1:{sitl.offboard_port} (PX4's offboard link): cannot bind ({exc.strerror or exc})")
        self.sock.setblocking(False)
        self.px4_addr = ("127.0.0.1", 14580 + sitl.instance)
        self.wire = _Wire()
        self.mav = mavlink2.MAVLink(self.wire, srcSystem=config.link.system_id, srcComponent=config.link.component_id)
        self.mav.robust_parsing = True
        self.session = OffboardSession(self.mav, config)
        self.decoder = FrameDecoder()
        self.core = CompanionCore(config, mission)
        self.trace = Trace()
        self.telemetry_age_ms: list[float] = []
        self.wall_s = self.sim_s = 0.0
        self._floor_idx = {i for i, w in enumerate(self.world.walls) if w.name == "floor"}

    def _send(self) -> None:
        data = bytes(self.wire.buf)
        self.wire.buf.clear()
        if data:
            self.sock.sendto(data, self.px4_addr)

    def cycle(self) -> None:
        w, t = self.world, self.world.t_s
        mav_bytes = drain_udp(self.sock)
        hall_bytes = w.take_hall()
        for msg in self.mav.parse_buffer(mav_bytes) or ():
            boot_ms = getattr(msg, "time_boot_ms", None)
            if boot_ms is not None:  # how old PX4's telemetry is when the companion gets it
                self.telemetry_age_ms.append(t * 1000.0 - boot_ms)
            self.session.receive(t, msg)
        frames = tuple(StampedHallFrame(t, f) for f in self.decoder.feed(hall_bytes)) if hall_bytes else ()
        out = self.core.step(t, self.session.inputs(frames))
        for m in self.session.apply(t, out) + self.session.due(t):
            self.mav.send(m)
        self._send()
        self._record(out)
        w.advance(self.dt_s)

    def _record(self, out) -> None:
        """The row LockstepRun._record writes (same Trace columns)."""
        w = self.world
        x = w.state.x
        tr = self.trace
        q = tuple(x[6:10])
        tr.t_s.append(w.t_s)
        tr.pos.append(x[0:3].copy())
        tr.vel.append(x[3:6].copy())
        tr.pitch_deg.append(math.degrees(pitch_of(q)))
        tr.tilt_deg.append(math.degrees(tilt_of(q)))
        tr.arm_length_m.append(x[13:17].copy() if len(x) >= 17 else np.full(4, np.nan))
        tr.phase.append(out.phase)
        s, nan3 = out.signals, (np.nan, np.nan, np.nan)  # the companion's reference and estimate
        tr.ref_pos.append(s.ref_pos_nwu_m if s is not None and s.ref_pos_nwu_m is not None else nan3)
        tr.est_pos.append(s.pos_nwu_m if s is not None and s.pos_nwu_m is not None else nan3)
        contacts = w.contacts()
        tr.wall_contact.append(any(c.wall_index not in self._floor_idx for c in contacts))
        tr.floor_contact.append(any(c.wall_index in self._floor_idx for c in contacts))

    def run(self, t_max_s: float, stop=None) -> RunResult:
        w0, t0 = time.monotonic(), self.world.t_s
        try:
            for m in self.session.stream_requests():
                self.mav.send(m)
            self._send()
            while self.world.t_s - t0 < t_max_s and not self.core.done:
                self.cycle()
                if self.session.failures:
                    break
                if stop is not None and stop(self):
                    break
        finally:
            self.sock.close()
            self.wall_s, self.sim_s = time.monotonic() - w0, self.world.t_s - t0
        truth = self.world.truth()
        return RunResult(self.trace.arrays(), self.core, self.core.summary(), truth.first_contact_t_s,
                         truth.max_body_accel_after_contact_m_s2, list(self.session.failures))


@contextmanager
def open_px4_run(robot: str, mission: str, config: CompanionConfig, seed: int = 0, walls=None,
                 start_pos_nwu_m=(0.0, 0.0, 0.0), px4_dir: str | None = None,
                 run_dir: str | Path | None = None) -> Iterator[Px4LockstepRun]:
    """PX4 booted for one trial (its own instance and run folder), the run ready to fly:

        with open_px4_run("arq", "wall", cfg, seed=3, px4_dir=None) as run:   # $ARQ_PX4_DIR
            res = run.run(60.0, stop=...)

    run_dir: where PX4's console and ULog stay (run_dir_for(run_dir, tag) below it); None: a
    temporary folder, removed afterwards (a 20 s trial logs ~8 MB).
    """
    import shutil
    import tempfile

    from sim_bridge.px4sitl.locate import locate_px4
    from sim_bridge.px4sitl.session import run_dir_for

    build = locate_px4(px4_dir)
    cfg = Px4SitlConfig(robot=robot, walls=tuple(walls) if walls is not None else None, seed=seed,
                        start_pos_nwu_m=tuple(float(v) for v in start_pos_nwu_m))
    keep = run_dir is not None
    d = run_dir_for(run_dir, f"px4-{robot}-{mission}-{seed}") if keep else Path(tempfile.mkdtemp(prefix="arq-px4-"))
    try:
        with Px4Sitl(build, cfg, d) as sitl:
            yield Px4LockstepRun(sitl, mission, config)
    finally:
        if not keep:
            shutil.rmtree(d, ignore_errors=True)
