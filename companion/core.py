"""CompanionCore: the companion's whole decision logic, one `step(t_s, inputs)` per control cycle.

No I/O and no clock: the shell (companion/runtime.py in flight, arq_experiments/runner.py in
lockstep) stamps the inputs and passes the time in. The core

1. feeds every Hall frame to the Hall pipeline (ARQ) and every IMU sample to the IMU detector;
   judges the Hall link (estimation/hall_health.py: loss, damage, implausible values, with
   hysteresis) and lets the arbiter (estimation/arbiter.py) choose the event: Hall, Hall confirmed
   by the IMU, or the IMU alone when the stream is silent or bad; one warning per mode change;
2. sequences the mission: wait for telemetry -> stream setpoints -> OFFBOARD + ARM -> take-off ->
   hover -> mission (hover | wall | step | circle) -> hover -> land -> done; the wall mission with
   `[mission].wall_repeats` = N > 1 flies N approaches in one flight (Fig. 10): after each recovery
   it holds the recovery setpoint, flies back to the start point, settles and approaches again;
3. overlays the recovery supervisor (NOMINAL -> IMPACT -> RECOVER -> HOVER, eq. 17) in flight;
4. runs the SE(3) controller on the resulting reference and emits an AttitudeTarget (thrust in N;
   the MAVLink codec normalizes it), or a PositionTarget while on the ground before take-off;
5. asks its shell for autopilot actions (Request.OFFBOARD, ARM, LAND, HOLD), repeating a request
   once a second until the autopilot's status reflects it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum
from typing import Any, Callable, Protocol, TYPE_CHECKING

import numpy as np

from companion.config import CompanionConfig
from arq_contracts.errors import UserError
from companion.control.recovery import Phase, RecoveryParams, RecoverySupervisor
from companion.control.se3 import SE3Controller, gains_from_config
from companion.control.trajectory import Circle, Hover, MinJerk, StepSetpoints, WallApproach
from companion.estimation.arbiter import ArbiterConfig, DetectorMode, HallSilence, ImpactArbiter
from companion.estimation.hall_health import HallCounters, HallHealthMonitor
from companion.rotation import pitch_of, tilt_of, yaw_of
from arq_contracts.types import (
    ArmState, AttitudeTarget, AutopilotStatus, CoreInputs, CoreOutputs, CoreSignals, FlatOutput, ImpactEvent,
    PositionTarget, Request, Vec3, VehicleState,
)

if TYPE_CHECKING:
    from companion.estimation.imu_impact import ImuImpactDetector
    from companion.estimation.pipeline import HallPipeline

MISSIONS = ("hover", "wall", "step", "circle")
REQUEST_RETRY_S = 1.0
AIRBORNE_M = 0.1  # integrator frozen and detectors ignored below this height above the start


def default_hall_pipeline(config: CompanionConfig) -> HallPipeline:
    """The Hall chain (companion.estimation.pipeline) with the configured calibration."""
    from companion.estimation.pipeline import HallPipeline
    from companion.hall.calibration import Calibration

    path = config.recovery.calibration
    cal = Calibration.load(path) if path else Calibration.physical_default()
    return HallPipeline(cal)


def default_imu_detector(config: CompanionConfig) -> ImuImpactDetector:
    from companion.estimation.imu_impact import ImuImpactConfig, ImuImpactDetector

    return ImuImpactDetector(ImuImpactConfig(mass_kg=config.vehicle.mass_kg))


class Stage(str, Enum):
    """Mission stages, in flight order; `CoreOutputs.phase` is the value (or the supervisor's phase).

    A str enum, as Request and Phase: `Stage.LAND == "land"`, so readers that compare with the name work.
    """

    WAIT = "wait"  # for the autopilot's status: is the vehicle already armed?
    PRESTREAM = "prestream"  # stream position setpoints, then ask for OFFBOARD and ARM
    TAKEOFF = "takeoff"
    HOVER_PRE = "hover_pre"  # settle before the mission
    MISSION = "mission"  # the queue of mission trajectories (hover | wall | step | circle)
    HOVER_POST = "hover_post"
    LAND = "land"  # descend under our control to just above the ground
    LANDING = "landing"  # PX4's LAND finishes and disarms
    DONE = "done"


ON_GROUND = frozenset({Stage.WAIT, Stage.PRESTREAM})
IN_AIR = frozenset({Stage.TAKEOFF, Stage.HOVER_PRE, Stage.MISSION, Stage.HOVER_POST, Stage.LAND})
SUPERVISED = frozenset({Stage.HOVER_PRE, Stage.MISSION, Stage.HOVER_POST})  # the recovery supervisor runs


class Trajectory(Protocol):
    """A reference trajectory (companion.control.trajectory, or _Timed)."""

    def update(self, t_s: float) -> FlatOutput: ...

    def end_time(self) -> float: ...


class _MissionPiece(Protocol):
    """A mission trajectory built when its turn comes, so that it starts where the last one ended."""

    def build(self, t_s: float, here_ref: FlatOutput) -> Trajectory: ...


@dataclass
class _Mission:
    """Mission progress: the current stage, its reference, and when it started."""

    stage: Stage = Stage.WAIT
    t_stage_s: float = 0.0
    ref: Trajectory | None = None
    origin_nwu_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw0_rad: float = 0.0  # the heading on the ground, held for the whole flight
    queue: list[_MissionPiece] = field(default_factory=list)  # remaining mission trajectories (step/circle)
    failure: str | None = None


@dataclass
class _Cycle:
    """What one step decides, gathered as the stages run; frozen into CoreOutputs at the end."""

    requests: list[Request] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    position: PositionTarget | None = None  # on the ground before take-off
    attitude: AttitudeTarget | None = None  # in flight (takes precedence over `position`)
    reference: FlatOutput | None = None  # what the controller tracked for `attitude`
    impacts: tuple[ImpactEvent, ...] = ()


class CompanionCore:
    """step(t_s, inputs: CoreInputs) -> CoreOutputs. See the module docstring."""

    def __init__(self, config: CompanionConfig, mission: str = "hover",
                 hall_pipeline: Any = None, imu_detector: Any = None,
                 hall_pipeline_factory: Callable | None = None, imu_detector_factory: Callable | None = None):
        if mission not in MISSIONS:
            raise UserError(f"--mission must be one of {', '.join(MISSIONS)}, got {mission!r}")
        self.cfg = config
        self.mission_name = mission
        self.detector_kind = config.detector
        if self.detector_kind == "hall":
            self.hall = hall_pipeline if hall_pipeline is not None else (hall_pipeline_factory or default_hall_pipeline)(config)
        else:
            self.hall = hall_pipeline
        self.imu = imu_detector if imu_detector is not None else (imu_detector_factory or default_imu_detector)(config)
        self.ctrl = SE3Controller(config.vehicle.mass_kg, gains_from_config(config.control, config.vehicle))
        self.sup = RecoverySupervisor(RecoveryParams.from_config(config.recovery))
        self.m = _Mission()
        self.vehicle: VehicleState | None = None
        self.status: AutopilotStatus | None = None
        self.arm_state: ArmState | None = None
        self.last_hall_t_s: float | None = None
        rc = config.recovery
        self.hall_health = HallHealthMonitor()
        self.arbiter = ImpactArbiter(ArbiterConfig(hall_timeout_s=rc.hall_timeout_s))
        # a step of the companion itself can use up at most a quarter of the Hall timeout (arbiter.py)
        self.hall_silence = HallSilence(max_step_s=rc.hall_timeout_s / 4)
        self.impacts_rejected = 0  # Hall events the arbiter rejected (contradicted or unconfirmed)
        self._t_last_step: float | None = None
        self._t_request: dict[Request, float] = {}
        self._recovered_ok = False
        self.last_signals: CoreSignals | None = None  # of the last step (also in its CoreOutputs)
        self.impact_count = 0
        self.last_adc: tuple[int, int, int, int] | None = None
        self._last_thrust_N = 0.0
        # each detector's own first detection of the current cycle (signals only: never acted on here)
        self._cycle_detections: tuple[ImpactEvent | None, ImpactEvent | None] = (None, None)
        self.pose_stale = False  # the run ended because the pose stopped arriving in flight
        self.took_off = False  # this core armed the vehicle and flew it (so a run ending in the air is ours to land)
        self.wall_approaches = 0  # wall approaches begun (the wall mission; > 1 with [mission].wall_repeats)
        self.approaches_recovered = 0  # of those, ended by a recovery that did not time out
        self._impacts_at_approach = 0  # len(sup.impacts) when the current approach began
        # one handler per stage: advance it (maybe into another) and return the nominal reference
        # (None: no attitude setpoint this cycle)
        self._stage_handlers: dict[Stage, Callable[[float, _Cycle], FlatOutput | None]] = {
            Stage.WAIT: self._on_wait,
            Stage.PRESTREAM: self._on_prestream,
            Stage.TAKEOFF: self._on_takeoff,
            Stage.HOVER_PRE: self._on_hover_pre,
            Stage.MISSION: self._on_mission,
            Stage.HOVER_POST: self._on_hover_post,
            Stage.LAND: self._on_land,
            Stage.LANDING: self._on_landing,
            Stage.DONE: self._on_done,
        }

    # ---- inputs ---------------------------------------------------------------------------------
    def _detect(self, t_s: float, inputs: CoreInputs, warnings: list[str]) -> ImpactEvent | None:
        v = self.vehicle
        q = v.q_wxyz if v is not None else (1.0, 0.0, 0.0, 0.0)
        vel = v.vel_nwu_m_s if v is not None else None
        pos = v.pos_nwu_m if v is not None else None
        hall_event = imu_event = None
        if self.hall is not None:
            for fr in inputs.hall:
                self.arm_state, ev = self.hall.update(fr, q, vel, pos)
                self.last_hall_t_s = fr.t_s
                self.last_adc = fr.frame.adc
                hall_event = hall_event or ev
        # the IMU sees thrust/mass along body z in free flight: the detector removes it
        thrust_per_mass = self._last_thrust_N / self.cfg.vehicle.mass_kg
        for s in inputs.imu:
            ev = self.imu.update(s, q, thrust_per_mass, vel) if self.imu is not None else None
            imu_event = imu_event or ev
        self._cycle_detections = (hall_event, imu_event)
        if self.detector_kind != "hall":
            return imu_event
        silent_s = self.hall_silence.update(t_s, inputs.hall[-1].t_s if inputs.hall else None)
        health = self.hall_health.update(t_s, self._hall_counters(inputs))
        res = self.arbiter.update(
            t_s, flying=self.m.stage not in ON_GROUND, hall_silent_s=silent_s, health=health,
            hall_event=hall_event, imu_event=imu_event, vel_nwu_m_s=vel,
            imu_residual_flu_m_s2=getattr(self.imu, "last_residual_m_s2", None))
        warnings.extend(res.warnings)
        if res.rejected:
            if self.impacts_rejected == 0:  # the first one in full; signals.csv counts them all
                warnings.append(res.rejected[0])
            self.impacts_rejected += len(res.rejected)
        return res.event

    def _hall_counters(self, inputs: CoreInputs) -> HallCounters:
        """The decoder's counters (from the shell's Hall port) and the pipeline's, for the health monitor."""
        st = getattr(self.hall, "stats", None)
        missed = getattr(st, "missed_frames", 0)
        implausible = getattr(st, "implausible_frames", 0)
        link = inputs.hall_link
        if link is None:  # no port counters (unit tests): the frames the pipeline saw
            return HallCounters(getattr(st, "frames", 0), 0, 0, missed, implausible)
        return HallCounters(link.frames_ok, link.bad_frames, link.bytes_skipped, missed, implausible)

    @property
    def detector_mode(self) -> DetectorMode | None:
        """The arbiter's mode (None: no Hall detector, IMU detection by configuration)."""
        return self.arbiter.mode if self.detector_kind == "hall" else None

    @property
    def hall_fallback(self) -> bool:
        """Impact detection from the IMU alone because the Hall stream is silent or bad."""
        return self.detector_mode is DetectorMode.IMU

    def _contact_active(self) -> bool | None:
        # only a good stream's deflections tell when the contact is over; otherwise the supervisor's timer does
        if self.detector_mode is not DetectorMode.HALL or self.arm_state is None:
            return None
        return max(self.arm_state.deflection_m) > self.cfg.recovery.release_deflection_m

    # ---- requests -------------------------------------------------------------------------------
    def _request(self, t_s: float, req: Request, out: list[Request]) -> None:
        last = self._t_request.get(req)
        if last is None or t_s - last >= REQUEST_RETRY_S:
            self._t_request[req] = t_s
            out.append(req)

    def _enter(self, stage: Stage, t_s: float, ref: Trajectory | None = None) -> None:
        self.m.stage = stage
        self.m.t_stage_s = t_s
        self.m.ref = ref

    # ---- mission --------------------------------------------------------------------------------
    def _build_mission(self, t_s: float, here: np.ndarray) -> None:
        mc = self.cfg.mission
        o = self.m.origin_nwu_m
        hover_pt = o + np.array([0.0, 0.0, mc.takeoff_alt_m])
        if self.mission_name == "hover":
            self.m.queue = [_HoldFactory(mc.hover_s)]
        elif self.mission_name == "wall":
            self.m.queue = [_WallFactory(mc, tuple(here))]
            for _ in range(mc.wall_repeats - 1):
                # back to where the first approach started, settle, and again (each recovery hover: hover_s)
                self.m.queue += [_ReturnFactory(tuple(hover_pt), mc.wall_return_speed_m_s), _HoldFactory(mc.settle_s),
                                 _WallFactory(mc, tuple(hover_pt))]
        elif self.mission_name == "step":
            # Section V-C: from [0,0,1]: [0,0,2], [1,0,2], [1,1,2] at 5 s intervals (relative to the start).
            pts = tuple(tuple(o + np.array(p)) for p in ((0, 0, 1 + mc.takeoff_alt_m), (1, 0, 1 + mc.takeoff_alt_m),
                                                          (1, 1, 1 + mc.takeoff_alt_m)))
            self.m.queue = [_StepFactory(pts, mc.step_interval_s)]
        elif self.mission_name == "circle":
            # Section V-C: radius 1 m about the hover point, start at hover + (r, 0, 0): fly there first.
            self.m.queue = []
            r = mc.circle_radius_m
            centre = hover_pt - np.array([r, 0.0, 0.0])
            for period in mc.circle_periods_s:
                self.m.queue.append(_CircleFactory(tuple(centre), r, period, mc.circle_laps))
                self.m.queue.append(_HoldFactory(mc.hover_s))

    def _check_plan(self, here: np.ndarray) -> str | None:
        """Refuse, before take-off, a wall plan that does not fit between the start and the plan point."""
        if self.mission_name != "wall":
            return None
        mc = self.cfg.mission
        try:
            WallApproach(0.0, tuple(here), mc.wall_plan_x_m, mc.wall_speed_m_s, mc.wall_pitch_deg,
                         accel_m_s2=mc.wall_accel_m_s2, lead_s=mc.wall_lead_s)
        except UserError as exc:
            return str(exc)
        return None

    def _next_mission_ref(self, t_s: float, here_ref: FlatOutput) -> Trajectory | None:
        if not self.m.queue:
            return None
        try:
            ref = self.m.queue.pop(0).build(t_s, here_ref)
        except UserError as exc:  # never raise in flight: skip the rest of the mission, hover and land
            self.m.failure = str(exc)
            self.m.queue = []
            return None
        if isinstance(ref, WallApproach):
            self.wall_approaches += 1
            self._impacts_at_approach = len(self.sup.impacts)
        return ref

    @property
    def repeating(self) -> bool:
        """The wall mission flies more than one approach in this flight ([mission].wall_repeats > 1)."""
        return self.mission_name == "wall" and self.cfg.mission.wall_repeats > 1

    def _mission_reference(self, t_s: float, cyc: _Cycle) -> FlatOutput | None:
        """Advance the mission stages and return the nominal reference (None: no setpoint this cycle)."""
        return self._stage_handlers[self.m.stage](t_s, cyc)

    def _here(self) -> np.ndarray:
        return np.asarray(self.vehicle.pos_nwu_m)

    def _hover_then(self, t_s: float, pos_nwu_m, duration_s: float) -> _Timed:
        return _Timed(Hover(pos_nwu_m, self.m.yaw0_rad), t_s, duration_s)

    def _track(self, t_s: float) -> FlatOutput:
        """The current stage's reference at t_s, its acceleration taken early by the look-ahead."""
        m = self.m
        ref = m.ref.update(t_s)
        la = self.cfg.control.acc_lookahead_s
        if la > 0:
            # feed the acceleration forward early by the attitude loop's lag: the thrust direction
            # (i.e. the acceleration) reaches the commanded one only ~1/MC_PITCH_P s after it is asked for
            ref = FlatOutput(ref.pos_nwu_m, ref.vel_nwu_m_s, m.ref.update(t_s + la).acc_nwu_m_s2, ref.yaw_rad,
                             ref.yaw_rate_rad_s)
        return ref

    def _on_wait(self, t_s: float, cyc: _Cycle) -> None:
        m, st = self.m, self.status
        if st is None:
            return None  # the heartbeat tells whether the vehicle is already flying
        if st.armed:
            # never take over a vehicle that is armed (flying, or a restarted companion mid-flight)
            m.failure = "vehicle is already armed: refusing to start a mission (disarm it first)"
            self._enter(Stage.DONE, t_s)
            return None
        here = self._here()
        m.origin_nwu_m = here.copy()
        m.yaw0_rad = yaw_of(self.vehicle.q_wxyz)
        problem = self._check_plan(here)
        if problem:
            m.failure = problem  # before arming: nothing has flown
            self._enter(Stage.DONE, t_s)
            return None
        self._enter(Stage.PRESTREAM, t_s, Hover(tuple(here), m.yaw0_rad))
        return None

    def _on_prestream(self, t_s: float, cyc: _Cycle) -> None:
        m, st, mc, cc = self.m, self.status, self.cfg.mission, self.cfg.control
        m.origin_nwu_m = self._here().copy() if not (st and st.armed) else m.origin_nwu_m
        elapsed = t_s - m.t_stage_s
        if elapsed >= self.cfg.link.offboard_prestream_s:
            if st is None or st.mode != "OFFBOARD":
                self._request(t_s, Request.OFFBOARD, cyc.requests)
            elif not st.armed:
                self._request(t_s, Request.ARM, cyc.requests)
            else:
                o = m.origin_nwu_m
                top = o + np.array([0.0, 0.0, mc.takeoff_alt_m])
                self.ctrl.reset_integral()
                self.took_off = True
                self._enter(Stage.TAKEOFF, t_s,
                            MinJerk.at_speed(t_s, tuple(o), tuple(top), mc.takeoff_speed_m_s, m.yaw0_rad))
        if elapsed > cc.arming_timeout_s + self.cfg.link.offboard_prestream_s and m.stage is Stage.PRESTREAM:
            m.failure = f"autopilot did not confirm OFFBOARD and armed within {cc.arming_timeout_s:g} s"
            self._enter(Stage.DONE, t_s)
        cyc.position = PositionTarget(t_s, pos_nwu_m=tuple(m.origin_nwu_m), yaw_rad=m.yaw0_rad)
        return None

    def _on_takeoff(self, t_s: float, cyc: _Cycle) -> FlatOutput:
        m = self.m
        if t_s >= m.ref.end_time():
            self._enter(Stage.HOVER_PRE, t_s, self._hover_then(t_s, m.ref.update(t_s).pos_nwu_m, self.cfg.mission.settle_s))
        return self._track(t_s)

    def _on_hover_pre(self, t_s: float, cyc: _Cycle) -> FlatOutput:
        m = self.m
        if t_s >= m.ref.end_time():
            self._build_mission(t_s, self._here())
            nxt = self._next_mission_ref(t_s, m.ref.update(t_s))
            if nxt is None:
                cyc.warnings.append(f"mission not flown: {m.failure}; landing")
                self._enter(Stage.HOVER_POST, t_s, self._hover_then(t_s, m.ref.update(t_s).pos_nwu_m, 0.0))
            else:
                self._enter(Stage.MISSION, t_s, nxt)
        return self._track(t_s)

    def _on_mission(self, t_s: float, cyc: _Cycle) -> FlatOutput:
        m, mc = self.m, self.cfg.mission
        end = m.ref.end_time()
        approach = isinstance(m.ref, WallApproach)
        if approach:
            end = m.ref.t_plan_s + mc.wall_timeout_s
        # A recovery in progress owns the vehicle: the mission ends when the supervisor has it hovering
        # (step() then hovers at the recovery setpoint and lands there, or flies the next approach of a
        # repeated wall mission). Ending it here would hover and land at the mission's own end point,
        # which for a wall approach lies beyond the wall.
        over = t_s >= end and self.sup.phase is Phase.NOMINAL
        if over and approach and self.repeating and len(self.sup.impacts) == self._impacts_at_approach:
            # an approach of a repeated wall mission met nothing: do not fly on into the unknown
            cyc.warnings.append(f"wall mission: no impact detected on approach {self.wall_approaches} of "
                                f"{mc.wall_repeats}; hovering and landing")
            m.queue = []
            self._enter(Stage.HOVER_POST, t_s, self._hover_then(t_s, m.ref.update(t_s).pos_nwu_m, mc.hover_s))
        elif over:
            nxt = self._next_mission_ref(t_s, m.ref.update(t_s))
            if nxt is None:
                if self.mission_name == "wall" and not self.sup.impacts:
                    cyc.warnings.append("wall mission: no impact detected; hovering and landing")
                self._enter(Stage.HOVER_POST, t_s, self._hover_then(t_s, m.ref.update(t_s).pos_nwu_m, mc.hover_s))
            else:
                m.ref = nxt  # the next piece of the mission: same stage, its own start time
        return self._track(t_s)

    def _on_hover_post(self, t_s: float, cyc: _Cycle) -> FlatOutput:
        m = self.m
        if t_s >= m.ref.end_time():
            p = np.asarray(m.ref.update(t_s).pos_nwu_m)
            ground = np.array([p[0], p[1], m.origin_nwu_m[2]])
            self._enter(Stage.LAND, t_s,
                        MinJerk.at_speed(t_s, tuple(p), tuple(ground), self.cfg.mission.land_speed_m_s, m.yaw0_rad))
        return self._track(t_s)

    def _on_land(self, t_s: float, cyc: _Cycle) -> FlatOutput | None:
        # Descend under our control to just above the ground, then let PX4's LAND finish and disarm.
        m = self.m
        if t_s >= m.ref.end_time() - 0.3 or (self._here()[2] - m.origin_nwu_m[2]) < 0.15:
            self._enter(Stage.LANDING, t_s)
            return self._on_landing(t_s, cyc)  # LAND is asked for in this same cycle
        return self._track(t_s)

    def _on_landing(self, t_s: float, cyc: _Cycle) -> None:
        m, st, cc = self.m, self.status, self.cfg.control
        landed = st is not None and (st.landed or not st.armed)
        if landed:
            self._enter(Stage.DONE, t_s)
            return None
        if st is None or st.mode != "LAND":
            self._request(t_s, Request.LAND, cyc.requests)
        if t_s - m.t_stage_s > cc.land_timeout_s:
            m.failure = f"autopilot did not report landed within {cc.land_timeout_s:g} s after LAND"
            self._enter(Stage.DONE, t_s)
        return None

    def _on_done(self, t_s: float, cyc: _Cycle) -> None:
        return None

    # ---- the step -------------------------------------------------------------------------------
    def step(self, t_s: float, inputs: CoreInputs) -> CoreOutputs:
        dt = 0.0 if self._t_last_step is None else max(t_s - self._t_last_step, 0.0)
        self._t_last_step = t_s
        if inputs.vehicle is not None:
            self.vehicle = inputs.vehicle
        if inputs.status is not None:
            self.status = inputs.status
        cyc = _Cycle()
        event = self._detect(t_s, inputs, cyc.warnings)
        if self.vehicle is None or self.m.stage is Stage.DONE:
            return self._finish(t_s, cyc)

        stale = t_s - self.vehicle.t_s > self.cfg.control.telemetry_timeout_s
        if stale and self.m.stage in IN_AIR:
            # Without a pose we cannot fly this controller: hand the vehicle to PX4's LAND (on its own
            # estimate; without one PX4 descends blind) and stop. The shell then sees it down (safe_landing.py).
            self.pose_stale = True
            self.m.failure = f"vehicle pose older than {self.cfg.control.telemetry_timeout_s:g} s in flight: LAND requested"
            cyc.warnings.append(self.m.failure)
            cyc.requests.append(Request.LAND)
            self._enter(Stage.DONE, t_s)
            return self._finish(t_s, cyc)

        nominal = self._mission_reference(t_s, cyc)
        if nominal is None:
            return self._finish(t_s, cyc)

        height = self.vehicle.pos_nwu_m[2] - self.m.origin_nwu_m[2]
        supervised = self.m.stage in SUPERVISED
        if supervised and event is not None and height > AIRBORNE_M:
            n_before = len(self.sup.impacts)
            ref = self.sup.update(t_s, self.vehicle, nominal, event, self._contact_active())
            if len(self.sup.impacts) > n_before:
                cyc.impacts = (event,)
                self.impact_count += 1
        elif supervised:
            ref = self.sup.update(t_s, self.vehicle, nominal, None, self._contact_active())
        else:
            ref = nominal
        cyc.warnings.extend(self.sup.take_warnings())
        if self.sup.phase is Phase.HOVER and self.m.stage in (Stage.HOVER_PRE, Stage.MISSION):
            self._recovered_ok = not self.sup.timed_out
            on_approach = self.m.stage is Stage.MISSION and isinstance(self.m.ref, WallApproach)
            if on_approach and self._recovered_ok:
                self.approaches_recovered += 1
            p_r = tuple(self.sup.setpoint_nwu_m)
            self.sup.reset()
            hold = _Timed(Hover(p_r, ref.yaw_rad), t_s, self.cfg.mission.hover_s)
            if on_approach and self._recovered_ok and self.m.queue:
                # Recovered from one approach of a repeated wall mission: hold the recovery setpoint, then the
                # queue flies back to the start, settles and approaches again (the detectors and the
                # supervisor keep running: each re-arms by its own rules).
                self.m.ref = hold
            else:
                # Recovered: the mission is over; hover at the recovery setpoint, then land.
                if self.m.queue and self.repeating:
                    cyc.warnings.append("wall mission: " + ("recovery timed out" if not self._recovered_ok else
                                                            "impact away from a wall approach")
                                        + f" after approach {self.wall_approaches} of "
                                          f"{self.cfg.mission.wall_repeats}; hovering and landing")
                self.m.queue = []
                self._enter(Stage.HOVER_POST, t_s, hold)
            ref = self.m.ref.update(t_s)

        integrate = height > AIRBORNE_M and self.sup.phase is Phase.NOMINAL
        cmd = self.ctrl.update(self.vehicle, ref, dt, integrate=integrate)
        cyc.attitude = AttitudeTarget(t_s, cmd.q_wxyz, cmd.thrust_N)
        cyc.reference = ref
        self._last_thrust_N = cmd.thrust_N
        return self._finish(t_s, cyc)

    def _finish(self, t_s: float, cyc: _Cycle) -> CoreOutputs:
        phase = self.m.stage.value
        if self.sup.phase is not Phase.NOMINAL and self.m.stage in SUPERVISED:
            phase = self.sup.phase.value
        self.last_signals = self._signals(t_s, phase, cyc)
        return CoreOutputs(
            attitude=cyc.attitude,
            position=cyc.position if cyc.attitude is None else None,
            requests=tuple(cyc.requests),
            impacts=cyc.impacts,
            phase=phase,
            done=self.m.stage is Stage.DONE,
            warnings=tuple(cyc.warnings),
            signals=self.last_signals,
        )

    def _signals(self, t_s: float, phase: str, cyc: _Cycle) -> CoreSignals:
        v, ref, att, a = self.vehicle, cyc.reference, cyc.attitude, self.arm_state
        mode = self.detector_mode
        hall_ev, imu_ev = self._cycle_detections
        return CoreSignals(
            t_s=t_s,
            phase=phase,
            t_autopilot_s=v.t_autopilot_s if v is not None else None,
            pos_nwu_m=_vec(v.pos_nwu_m) if v is not None else None,
            vel_nwu_m_s=_vec(v.vel_nwu_m_s) if v is not None else None,
            pitch_deg=math.degrees(pitch_of(v.q_wxyz)) if v is not None else None,
            tilt_deg=math.degrees(tilt_of(v.q_wxyz)) if v is not None else None,
            ref_pos_nwu_m=_vec(ref.pos_nwu_m) if ref is not None else None,
            ref_vel_nwu_m_s=_vec(ref.vel_nwu_m_s) if ref is not None else None,
            thrust_N=float(att.thrust_N) if att is not None else None,
            q_des_wxyz=tuple(map(float, att.q_wxyz)) if att is not None else None,  # type: ignore[arg-type]
            adc_counts=self.last_adc,
            arm_length_m=tuple(map(float, a.length_m)) if a is not None else None,  # type: ignore[arg-type]
            deflection_m=tuple(map(float, a.deflection_m)) if a is not None else None,  # type: ignore[arg-type]
            hall_fallback=self.hall_fallback,
            detector_mode=mode.value if mode is not None else None,
            hall_health=self.hall_health.level.name.lower() if mode is not None else None,
            impacts_rejected=self.impacts_rejected,
            impact_count=self.impact_count,
            hall_impact_t_s=hall_ev.t_s if hall_ev is not None else None,
            hall_impact_dir_nwu=_vec(hall_ev.direction_nwu) if hall_ev is not None else None,
            imu_impact_t_s=imu_ev.t_s if imu_ev is not None else None,
            imu_impact_dir_nwu=_vec(imu_ev.direction_nwu) if imu_ev is not None else None,
        )

    # ---- results --------------------------------------------------------------------------------
    @property
    def done(self) -> bool:
        return self.m.stage is Stage.DONE

    @property
    def failure(self) -> str | None:
        return self.m.failure

    @property
    def completed(self) -> bool:
        """Landed as planned; for the wall mission also: an impact was detected and recovered in time."""
        if self.m.stage is not Stage.DONE or self.m.failure:
            return False
        if self.mission_name == "wall":
            if self.repeating and self.approaches_recovered < self.cfg.mission.wall_repeats:
                return False  # every approach must end in a recovery
            return bool(self.sup.impacts) and self._recovered_ok
        return not self.sup.timed_out

    def summary(self) -> dict:
        """The docs/architecture.md s.6 fields the core knows (the shell adds log_dir)."""
        pos = list(self.vehicle.pos_nwu_m) if self.vehicle is not None else [float("nan")] * 3
        return {
            "mission": self.mission_name,
            "completed": self.completed,
            "impacts": [{"t_s": e.t_s, "direction_nwu": list(e.direction_nwu), "speed_m_s": e.speed_m_s}
                        for e in self.sup.impacts],
            "final_pos_nwu_m": [float(p) for p in pos],
        }


def _vec(v) -> Vec3:
    return (float(v[0]), float(v[1]), float(v[2]))


# ---- mission pieces built when their stage starts (so each starts where the last one ended) -------
@dataclass
class _Timed:
    """A trajectory that ends `duration_s` after t0 (Hover has no end of its own)."""

    traj: Hover
    t0_s: float
    duration_s: float

    def update(self, t_s: float) -> FlatOutput:
        return self.traj.update(t_s)

    def end_time(self) -> float:
        return self.t0_s + self.duration_s


@dataclass
class _WallFactory:
    mc: Any
    start: tuple

    def build(self, t_s, here_ref: FlatOutput):
        mc = self.mc
        return WallApproach(t_s, here_ref.pos_nwu_m, mc.wall_plan_x_m, mc.wall_speed_m_s, mc.wall_pitch_deg,
                            accel_m_s2=mc.wall_accel_m_s2, lead_s=mc.wall_lead_s, yaw_rad=here_ref.yaw_rad)


@dataclass
class _ReturnFactory:
    """Back to `to_nwu_m` (the start of the wall approaches), rest to rest, peaking at `speed_m_s`."""

    to_nwu_m: tuple
    speed_m_s: float

    def build(self, t_s, here_ref: FlatOutput):
        return MinJerk.at_speed(t_s, here_ref.pos_nwu_m, self.to_nwu_m, self.speed_m_s, here_ref.yaw_rad)


@dataclass
class _StepFactory:
    pts: tuple
    interval_s: float

    def build(self, t_s, here_ref: FlatOutput):
        return StepSetpoints(t_s, self.pts, self.interval_s, here_ref.yaw_rad)


@dataclass
class _CircleFactory:
    centre: tuple
    radius_m: float
    period_s: float
    laps: float

    def build(self, t_s, here_ref: FlatOutput):
        return Circle(t_s, self.centre, self.radius_m, self.period_s, self.laps, here_ref.yaw_rad)


@dataclass
class _HoldFactory:
    duration_s: float

    def build(self, t_s, here_ref: FlatOutput):
        return _Timed(Hover(here_ref.pos_nwu_m, here_ref.yaw_rad), t_s, self.duration_s)
