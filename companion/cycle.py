"""One companion control cycle over injected ports: the only place the cycle is written.

    cycle = CompanionCycle(core, session, mavlink_port, hall_port)
    cycle.open(t_s)                # ask the autopilot for its telemetry streams
    res = cycle.step(t_s)          # inputs -> OffboardSession -> CompanionCore.step -> setpoint + commands out

Each step, at the time t_s the caller's clock gives it (companion/clock.py):
 1. every MAVLink message waiting on the port is folded into the OffboardSession, stamped t_s;
 2. the Hall frames that arrived are taken from the Hall port (stamped on arrival by the port),
    with its decoder's counters (the core judges the link's health from them);
    with a motion-capture input (companion/mocap.py), its fresh poses are forwarded to PX4 as
    ODOMETRY, and a pose gone for EKF2_NOAID_TOUT withholds the autopilot's pose from the core
    (so the core's stale-pose rule acts); its warnings and `mocap_age_s` join the step's outputs;
    with `[estimation].state_source = "mocap"` the core gets its position, velocity and yaw from
    those poses instead (companion/state_source.py);
 3. if the autopilot has been silent for link_loss_s the step stops here (`link_lost`): no setpoint
    goes out, so PX4's offboard-loss failsafe takes over;
 4. CompanionCore.step(t_s, inputs) decides; its setpoint, its requests and the session's due
    heartbeat and command retries are sent.
The real-time shell (companion/runtime.py) calls `step` on the monotonic clock at the control rate;
the lockstep runners (arq_experiments/runner.py) call it on simulated time between world steps.
What ends a run and with which exit code is decided from the result by companion/outcome.py;
`safe_land` is the cycle's terminal mode when a run ended in the air (companion/safe_landing.py).
"""
from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

from arq_contracts.types import CoreOutputs, HallLinkCounts, Request, StampedHallFrame
from companion.clock import Clock
from companion.core import CompanionCore
from companion.mavlink.session import OffboardSession
from arq_contracts.errors import UserError
from companion.safe_landing import LandingReport, SafeLanding, SafeLandingConfig
from companion.state_source import MocapStateSelector, StateSource
from companion.transport import HallPort, MavlinkPort

if TYPE_CHECKING:
    from pymavlink.dialects.v20 import common as mavlink2


@dataclass(frozen=True)
class CycleResult:
    """What one cycle did. `outputs` is None when the link was lost (the core was not stepped)."""

    t_s: float
    outputs: CoreOutputs | None
    core_compute_s: float = 0.0  # wall time spent in CompanionCore.step (logged as cycle_us)
    link_silent_s: float | None = None  # set when the link is lost: how long the autopilot has been silent

    @property
    def link_lost(self) -> bool:
        return self.outputs is None


class CompanionCycle:
    """CompanionCore + OffboardSession over a MavlinkPort and an optional HallPort (see module docstring)."""

    def __init__(self, core: CompanionCore, session: OffboardSession, mavlink: MavlinkPort,
                 hall: HallPort | None = None, mocap=None) -> None:
        self.core = core
        self.session = session
        self.mavlink = mavlink
        self.hall = hall
        self.mocap = mocap  # a companion.mocap.MocapRelay, or None (the autopilot gets its pose elsewhere)
        # [estimation].state_source = "mocap": the core flies on the mocap input's state (companion/state_source.py)
        self.state = None
        if core.cfg.estimation.state_source == StateSource.MOCAP.value:
            self.state = MocapStateSelector(core.cfg.estimation)

    def open(self, t_s: float, heartbeat: mavlink2.MAVLink_message | None = None) -> None:
        """Start the session: fold in the autopilot's first `heartbeat` (if the shell waited for one)
        and request the telemetry streams."""
        if self.state is not None and self.mocap is None:
            raise UserError('config [estimation].state_source = "mocap" needs a motion-capture input (--mocap URL)')
        if heartbeat is not None:
            self.session.receive(t_s, heartbeat)
        for m in self.session.stream_requests():
            self.mavlink.send(m)

    def receive(self, t_s: float) -> int:
        """Fold every waiting MAVLink message into the session; returns how many arrived."""
        msgs = self.mavlink.recv()
        receive = self.session.receive
        for msg in msgs:
            receive(t_s, msg)
        return len(msgs)

    def step(self, t_s: float) -> CycleResult:
        session = self.session
        self.receive(t_s)
        frames, counts = self._hall_input()
        mocap_warnings: list[str] = []
        if self.mocap is not None:  # forwarded first: PX4's estimator needs the pose whatever we decide
            msgs, mocap_warnings = self.mocap.step(t_s, self.mavlink.mav)
            for m in msgs:
                self.mavlink.send(m)
        if session.link_lost(t_s):
            return CycleResult(t_s, None, link_silent_s=t_s - session.tel.t_last_s)
        inputs = session.inputs(frames, counts)
        if self.mocap is not None and self.mocap.pose_stale:
            inputs = dataclasses.replace(inputs, vehicle=None)  # PX4 dead-reckoned too long: not a pose
        if self.state is not None:
            vehicle, state_warnings = self.state.select(t_s, self.mocap.fresh, inputs.vehicle)
            inputs = dataclasses.replace(inputs, vehicle=vehicle)
            mocap_warnings += state_warnings
        t0 = time.perf_counter()
        out = self.core.step(t_s, inputs)
        compute_s = time.perf_counter() - t0
        if self.mocap is not None:
            out = _with_mocap(out, self.mocap.age_s(t_s), mocap_warnings)
        for m in session.apply(t_s, out) + session.due(t_s):
            self.mavlink.send(m)
        return CycleResult(t_s, out, compute_s)

    def _hall_input(self) -> tuple[tuple[StampedHallFrame, ...], HallLinkCounts | None]:
        if self.hall is None:
            return (), None
        frames = tuple(self.hall.poll())
        st = self.hall.stats  # after the poll: they count at least the frames it returned
        return frames, HallLinkCounts(st.frames_ok, st.bad_frames, st.bytes_skipped)

    def request(self, t_s: float, *requests: Request) -> None:
        """Send `requests` (e.g. HOLD when the shell ends a run) without a setpoint; tracked until ACKed."""
        for m in self.session.apply(t_s, CoreOutputs(requests=requests), stream=False):
            self.mavlink.send(m)

    def tend(self, t_s: float, *requests: Request) -> None:
        """Outside the control loop (the safe landing): `requests`, the heartbeat and command retries, no setpoint."""
        session = self.session
        for m in session.apply(t_s, CoreOutputs(requests=requests), stream=False) + session.due(t_s):
            self.mavlink.send(m)

    def safe_land(self, clock: Clock, cfg: SafeLandingConfig | None = None, poll_s: float = 0.01) -> LandingReport:
        """The terminal-failure policy (companion/safe_landing.py) on `clock`, polling every `poll_s`,
        until the vehicle is disarmed, the link is lost or the landing's max_wait_s is over."""
        session = self.session
        landing = SafeLanding(clock.now_s(), cfg)
        while not landing.done:
            t = clock.now_s()
            self.receive(t)
            if session.link_lost(t):
                landing.link_lost(t)
                break
            self.tend(t, *landing.update(t, session.tel.status(), session.tel.vehicle()))
            if not landing.done:
                clock.sleep_s(poll_s)
        return landing.report()

    @property
    def commands_pending(self) -> bool:
        return bool(self.session.pending)


def _with_mocap(out: CoreOutputs, age_s: float | None, warnings: list[str]) -> CoreOutputs:
    """The core's outputs with the motion-capture input's warnings and its `mocap_age_s` signal."""
    signals = out.signals
    if signals is not None:
        signals = dataclasses.replace(signals, mocap_age_s=age_s)
    return dataclasses.replace(out, warnings=tuple(out.warnings) + tuple(warnings), signals=signals)
