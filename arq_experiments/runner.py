"""Lockstep coupling of the real companion with the simulated world, through the real bytes.

The companion's own control cycle (companion/cycle.py: the REAL CompanionCore and OffboardSession,
the same code that flies in real time) talks to `sim_bridge.lockstep.Lockstep` exactly as it talks
to PX4 in flight: MAVLink 2 packets built and parsed by pymavlink (whole datagrams through
companion/mavlink/fastparse.py, pymavlink's message classes without its byte-wise loop), Hall frames decoded from the
emulated Nano's serial bytes by the Hall codec. Only the ports differ: `LockstepMavlink` here and
companion.hall.link.HallBytesPort over Lockstep's in-memory byte buffers. Nothing of the
simulator's internals reaches the companion; only the experiment code here reads the ground truth
(to score a trial). Time is the simulation's: every control cycle (1/rate_hz) the runner steps the
cycle at `ls.t_s`, hands its bytes to the world and advances the world.
"""
from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, TYPE_CHECKING

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from arq_contracts.types import CoreSignals
from companion.config import CompanionConfig
from companion.control.se3 import pitch_of, tilt_of
from companion.core import CompanionCore
from companion.cycle import CompanionCycle, CycleResult
from companion.hall.link import HallBytesPort
from companion.mavlink.fastparse import parse_datagram
from companion.mavlink.session import OffboardSession
from companion.mocap import BytesMocapSource, MocapConfig, MocapRelay
from companion.outcome import link_lost_reason
from sim_bridge.dynamics.state import ARM_LEN, POS, QUAT, VEL
from companion.safe_landing import LandingReport, airborne
from arq_contracts.types import CoreOutputs

if TYPE_CHECKING:
    from sim_bridge.lockstep import Lockstep
    from sim_bridge.px4sitl.mocap import MocapStreamConfig


class _Wire:
    """A file-like sink for pymavlink's `send` (the companion's outgoing bytes)."""

    def __init__(self):
        self.buf = bytearray()

    def write(self, data) -> None:
        self.buf += data

    def take(self) -> bytes:
        out = bytes(self.buf)
        self.buf.clear()
        return out


class LockstepMavlink:
    """The companion's MAVLink port on Lockstep's in-memory link (a companion.transport.MavlinkPort).

    `recv` parses what the emulated PX4 sent since the last call; `send` collects the companion's
    packets until the runner hands them over with `take_sent()` (once per cycle, as a datagram burst).
    """

    def __init__(self, ls, system_id: int, component_id: int) -> None:
        self._ls = ls
        self._wire = _Wire()
        self.mav = mavlink2.MAVLink(self._wire, srcSystem=system_id, srcComponent=component_id)
        self.mav.robust_parsing = True

    def recv(self) -> list:
        # one datagram of whole packets per call: the fast path of pymavlink's parse_buffer
        return [m for m in parse_datagram(self.mav, self._ls.mavlink_out()) if m.get_type() != "BAD_DATA"]

    def send(self, msg: mavlink2.MAVLink_message) -> None:
        self.mav.send(msg)

    def take_sent(self) -> bytes:
        return self._wire.take()

    def close(self) -> None:
        pass


@dataclass
class Trace:
    """Per control cycle: ground truth, the companion's phase, reference, and wall contact (bool).

    Truth is sampled at the cycle's simulation time `t_s` (the companion's clock in lockstep). The
    companion's signals (CoreSignals of the cycle; NaN where unknown): its estimate `est_*` (the
    autopilot's, of time `t_autopilot_s`), its reference `ref_*` (ref_pitch_deg: of the attitude
    setpoint), its measured arm compression `defl_m` (L - l_j, companion's Hall chain), and each
    detector's detection time and direction in the cycle it fired (`hall_impact_*`, `imu_impact_*`).
    """

    t_s: list = field(default_factory=list)
    pos: list = field(default_factory=list)
    vel: list = field(default_factory=list)
    pitch_deg: list = field(default_factory=list)
    tilt_deg: list = field(default_factory=list)
    arm_length_m: list = field(default_factory=list)
    phase: list = field(default_factory=list)
    ref_pos: list = field(default_factory=list)
    est_pos: list = field(default_factory=list)
    wall_contact: list = field(default_factory=list)
    floor_contact: list = field(default_factory=list)
    t_autopilot_s: list = field(default_factory=list)
    est_vel: list = field(default_factory=list)
    est_pitch_deg: list = field(default_factory=list)
    ref_vel: list = field(default_factory=list)
    ref_pitch_deg: list = field(default_factory=list)
    defl_m: list = field(default_factory=list)
    hall_impact_t_s: list = field(default_factory=list)
    hall_impact_dir_nwu: list = field(default_factory=list)
    imu_impact_t_s: list = field(default_factory=list)
    imu_impact_dir_nwu: list = field(default_factory=list)

    def arrays(self) -> dict[str, np.ndarray]:
        return {k: np.asarray(v) for k, v in self.__dict__.items()}


def _known(v, n: int = 1):
    """A signal's value, or NaN (n of them) where the cycle did not know it."""
    if v is None:
        return np.nan if n == 1 else (np.nan,) * n
    return v


def _record_signals(tr: Trace, s) -> None:
    """The companion's side of the trace, from the cycle's CoreSignals (None: no signals at all)."""
    if s is None:
        s = CoreSignals(t_s=np.nan, phase="")
    tr.t_autopilot_s.append(_known(s.t_autopilot_s))
    tr.est_vel.append(_known(s.vel_nwu_m_s, 3))
    tr.est_pitch_deg.append(_known(s.pitch_deg))
    tr.ref_vel.append(_known(s.ref_vel_nwu_m_s, 3))
    tr.ref_pitch_deg.append(math.degrees(pitch_of(s.q_des_wxyz)) if s.q_des_wxyz is not None else np.nan)
    tr.defl_m.append(_known(s.deflection_m, 4))
    tr.hall_impact_t_s.append(_known(s.hall_impact_t_s))
    tr.hall_impact_dir_nwu.append(_known(s.hall_impact_dir_nwu, 3))
    tr.imu_impact_t_s.append(_known(s.imu_impact_t_s))
    tr.imu_impact_dir_nwu.append(_known(s.imu_impact_dir_nwu, 3))


@dataclass
class RunResult:
    trace: dict
    core: CompanionCore
    summary: dict
    first_contact_t_s: float | None
    max_body_accel_after_contact_m_s2: float
    failures: list
    landing: LandingReport | None = None  # the terminal-failure policy's, with land_if_airborne


class LockstepRun:
    """A companion mission flown in lockstep. `run(t_max_s, stop=...)` -> RunResult."""

    def __init__(self, robot: str, mission: str, config: CompanionConfig, seed: int = 0, walls=None,
                 start_pos_nwu_m=(0.0, 0.0, 0.0), physics_hz: int = 1000, hall_cut_at_s: float | None = None,
                 hall_relay: Callable[[bytes], bytes] | None = None,
                 hall_fault_s: tuple[float, float] = (0.0, math.inf), land_if_airborne: bool = False,
                 lockstep=None, **world_kw):
        """world_kw: passed to Lockstep/WorldConfig (e.g. autopilot=AutopilotConfig(...) for sensitivity runs).

        lockstep: an already running world with Lockstep's interface to fly instead of a new emulated
        one (arq_experiments.px4_lockstep: real PX4 SITL); robot, seed, walls, physics_hz,
        start_pos_nwu_m and world_kw are then the caller's business.

        Fault injection (issue 12's fault suite) on the emulated Nano's serial bytes:
        hall_cut_at_s: from this simulated time on (s), the bytes are read and discarded instead of
        reaching the companion -- a cut Hall cable in flight. None (default): every byte is delivered.
        hall_relay: what a bad line does to them (e.g. arq_experiments.faults.CorruptingRelay), applied
        while hall_fault_s[0] <= t < hall_fault_s[1] of simulated time; clean bytes outside.
        land_if_airborne: a run that ends (the core done, or a command failure) with the vehicle in the
        air gets the companion's terminal-failure policy, as `arq-companion run` does
        (companion/safe_landing.py), stepping the world meanwhile; off by default, so that the seeded
        experiments' traces end where they always did.
        """
        from sim_bridge.lockstep import Lockstep

        self.cfg = config
        rate = config.control.rate_hz
        self.steps_per_cycle = physics_hz / rate
        if abs(self.steps_per_cycle - round(self.steps_per_cycle)) > 1e-9:
            raise ValueError(f"physics_hz={physics_hz} is not a multiple of the control rate {rate:g} Hz")
        self.dt_s = round(self.steps_per_cycle) / physics_hz
        self.hall_cut_at_s = hall_cut_at_s
        self.hall_relay = hall_relay
        self.hall_fault_s = hall_fault_s
        self.land_if_airborne = land_if_airborne
        self.warnings: list[tuple[float, str]] = []  # (t_s, text): every warning the core emitted
        on_mocap = config.estimation.state_source == "mocap"
        if on_mocap and lockstep is None:
            # the companion flies on motion capture: the world publishes the UDP stream PX4 SITL's bridge would
            from sim_bridge.px4sitl.mocap import MocapStreamConfig

            world_kw.setdefault("mocap_stream", MocapStreamConfig())
        self.ls = lockstep if lockstep is not None else Lockstep(
            robot=robot, walls=walls, seed=seed, physics_hz=physics_hz, start_pos_nwu_m=start_pos_nwu_m, **world_kw)
        self.mavlink = LockstepMavlink(self.ls, config.link.system_id, config.link.component_id)
        self.hall = HallBytesPort(self._hall_bytes, lambda: self.ls.t_s)
        self.companion = CompanionCycle(CompanionCore(config, mission), OffboardSession(self.mavlink.mav, config),
                                        self.mavlink, self.hall)
        if on_mocap and lockstep is None:
            self.companion.mocap = mocap_relay(self.ls, self.ls.mocap.cfg)
        self.trace = Trace()
        self.companion_s: list[float] | None = None  # set to [] to time the companion side of each cycle
        self.link_lost: str | None = None  # why the run stopped on link loss (never with the emulated PX4)
        self._floor_idx = {i for i, w in enumerate(self.ls.world.walls) if w.floor}

    @property
    def core(self) -> CompanionCore:
        return self.companion.core

    @property
    def session(self) -> OffboardSession:
        return self.companion.session

    def _hall_bytes(self) -> bytes:
        data = self.ls.hall_out()
        t = self.ls.t_s
        if self.hall_cut_at_s is not None and t >= self.hall_cut_at_s:
            return b""  # drained all the same: the Nano keeps sending into a cut cable
        if self.hall_relay is not None and self.hall_fault_s[0] <= t < self.hall_fault_s[1]:
            return self.hall_relay(data)
        return data

    def cycle(self) -> CycleResult:
        """One control cycle: bytes in -> core.step -> bytes out -> advance the world by 1/rate."""
        t0 = time.perf_counter() if self.companion_s is not None else 0.0
        res = self.companion.step(self.ls.t_s)
        data = self.mavlink.take_sent()
        if self.companion_s is not None:  # benchmarks only: the companion's compute per cycle
            self.companion_s.append(time.perf_counter() - t0)
        if res.link_lost:
            self.link_lost = link_lost_reason(res.link_silent_s)
            return res
        self.ls.mavlink_in(data)
        out = res.outputs
        if out.warnings:
            self.warnings.extend((res.t_s, w) for w in out.warnings)
        self._record(out)
        self.ls.advance(self.dt_s)
        return res

    def _record(self, out) -> None:
        w = self.ls.world
        xl = w.state.x.tolist()  # one conversion per cycle; the trace's arrays are built once, at the end
        tr = self.trace
        q = xl[QUAT]
        tr.t_s.append(w.t_s)
        tr.pos.append(xl[POS])
        tr.vel.append(xl[VEL])
        tr.pitch_deg.append(math.degrees(pitch_of(q)))
        tr.tilt_deg.append(math.degrees(tilt_of(q)))
        tr.arm_length_m.append(xl[ARM_LEN] if len(xl) >= ARM_LEN.stop else _NAN4)
        tr.phase.append(out.phase)
        s, nan3 = out.signals, (np.nan, np.nan, np.nan)  # the companion's reference and estimate
        tr.ref_pos.append(s.ref_pos_nwu_m if s is not None and s.ref_pos_nwu_m is not None else nan3)
        tr.est_pos.append(s.pos_nwu_m if s is not None and s.pos_nwu_m is not None else nan3)
        _record_signals(tr, s)
        contacts = w.contacts()  # costly only while some wall is within the robot's reach
        tr.wall_contact.append(any(c.wall_index not in self._floor_idx for c in contacts))
        tr.floor_contact.append(any(c.wall_index in self._floor_idx for c in contacts))

    def run(self, t_max_s: float, stop: Callable[[LockstepRun], bool] | None = None) -> RunResult:
        """Cycle until the mission is done, `stop(self)` is true, or t_max_s of simulated time."""
        self.companion.open(self.ls.t_s)
        self.ls.mavlink_in(self.mavlink.take_sent())
        while self.ls.t_s < t_max_s and not self.core.done:
            if self.cycle().link_lost:
                break
            if self.session.failures:
                break
            if stop is not None and stop(self):
                break
        ended = self.core.done or bool(self.session.failures)
        landing = None
        if self.land_if_airborne and ended and self.link_lost is None and self.core.took_off \
                and airborne(self.session.tel.status()):
            landing = self.companion.safe_land(_LockstepClock(self), poll_s=self.dt_s)
        truth = self.ls.truth
        failures = list(self.session.failures) + ([self.link_lost] if self.link_lost else [])
        return RunResult(self.trace.arrays(), self.core, self.core.summary(), truth.first_contact_t_s,
                         truth.max_body_accel_after_contact_m_s2, failures, landing)


def mocap_relay(ls: Lockstep, stream_cfg: MocapStreamConfig) -> MocapRelay:
    """The companion's motion-capture input on a lockstep world's stream (`ls.mocap_out()`, simulated time),
    its ODOMETRY variances those of the stream's noise (as companion/mocap.py sends them to PX4)."""
    return MocapRelay(BytesMocapSource(ls.mocap_out, lambda: ls.t_s, same_clock=True),
                      MocapConfig(pos_std_m=stream_cfg.pos_noise_m, att_std_rad=stream_cfg.att_noise_rad,
                                  vel_std_m_s=stream_cfg.vel_noise_m_s))


class _LockstepClock:
    """A companion.clock.Clock on simulated time for the terminal-failure policy: sleeping hands the
    companion's bytes to the world and advances it by whole control cycles (Hall bytes drained)."""

    def __init__(self, run: LockstepRun) -> None:
        self._run = run

    def now_s(self) -> float:
        return self._run.ls.t_s

    def sleep_s(self, dt_s: float) -> None:
        run = self._run
        for _ in range(max(1, round(dt_s / run.dt_s))):
            run.ls.mavlink_in(run.mavlink.take_sent())
            run._hall_bytes()
            run._record(_LANDING_OUT)
            run.ls.advance(run.dt_s)


_LANDING_OUT = CoreOutputs(phase="safe_landing")
_NAN4 = (math.nan,) * 4
