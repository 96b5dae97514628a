"""CompanionCore end to end against a small ideal plant: a point mass whose body z follows the
commanded attitude with a first-order lag, a PX4-like status model (OFFBOARD/ARM/LAND) and a wall
that a fake Hall detector reports. Pure and deterministic: time is passed in."""
from __future__ import annotations

import math

import numpy as np

from companion.config import default_config
from companion.rotation import quat_to_matrix
from companion.core import CompanionCore, Stage
from companion.logs import signal_values
from arq_contracts.types import (
    ArmState, AutopilotStatus, CoreInputs, ImpactEvent, ImpactSource, ImuSample, Request, StampedHallFrame,
    HallFrame, VehicleState,
)

DT = 1 / 250


class FakeHall:
    """Stands in for HallPipeline: reports one impact when `plant.x` crosses the wall."""

    def __init__(self, plant):
        self.plant = plant
        self.fired = False

    def update(self, fr: StampedHallFrame, q, *rest):
        d = max(0.0, self.plant.pos[0] + 0.244 - self.plant.wall_x)
        state = ArmState(fr.t_s, (0.19 - d,) * 4, (0.0,) * 4, (d, d, 0.0, 0.0))
        if d > 0.005 and not self.fired:
            self.fired = True
            return state, ImpactEvent(fr.t_s, ImpactSource.HALL, (1.0, 0, 0), (1.0, 0, 0), (1, 2), 50.0,
                                      float(self.plant.vel[0]))
        return state, None


class FakeImu:
    def update(self, s, q, *rest):
        return None


class Plant:
    """Point mass + lagged attitude + floor + a wall that stops it (inelastic, with recoil)."""

    def __init__(self, mass_kg, max_thrust_N, wall_x=None):
        self.m, self.tmax = mass_kg, max_thrust_N
        self.pos = np.zeros(3)
        self.vel = np.zeros(3)
        self.q = np.array([1.0, 0.0, 0.0, 0.0])
        self.thrust = 0.0
        self.wall_x = wall_x if wall_x is not None else 1e9
        self.armed, self.mode, self.landed = False, "POSCTL", True

    def apply(self, t, out):
        for r in out.requests:
            if r is Request.OFFBOARD:
                self.mode = "OFFBOARD"
            elif r is Request.ARM:
                self.armed = True
            elif r is Request.LAND:
                self.mode = "LAND"
        if out.attitude is not None and self.armed and self.mode == "OFFBOARD":
            qd = np.asarray(out.attitude.q_wxyz)
            qd = qd if qd @ self.q >= 0 else -qd
            self.q = self.q + (1 - math.exp(-DT / 0.04)) * (qd - self.q)  # lagged attitude (nlerp)
            self.q /= np.linalg.norm(self.q)
            self.thrust = min(out.attitude.thrust_N, self.tmax)
        if self.mode == "LAND":
            self.thrust = self.m * 9.81 * 0.9 if not self.landed else 0.0
        acc = quat_to_matrix(self.q)[:, 2] * self.thrust / self.m - np.array([0, 0, 9.81])
        self.vel += acc * DT
        self.pos += self.vel * DT
        if self.pos[2] <= 0:
            self.pos[2] = 0
            self.vel[2] = max(self.vel[2], 0)
            self.vel[:2] *= 0.0 if self.thrust < self.m * 9.81 else 1.0
        self.landed = self.pos[2] <= 0.001 and self.thrust <= self.m * 9.81
        if self.mode == "LAND" and self.landed:
            self.armed = False
        if self.pos[0] + 0.244 > self.wall_x and self.vel[0] > 0:
            self.vel[0] = -0.3 * self.vel[0]

    def inputs(self, t):
        v = VehicleState(t, tuple(self.pos), tuple(self.vel), tuple(self.q))
        st = AutopilotStatus(t, self.armed, self.mode, self.landed)
        hall = (StampedHallFrame(t, HallFrame(0, int(t * 1e6), (512,) * 4)),)
        imu = (ImuSample(t, (0.0, 0.0, 9.81), (0.0, 0.0, 0.0)),)
        return CoreInputs(hall=hall, imu=imu, vehicle=v, status=st)


def fly(mission_name, robot="arq", wall_x=None, t_max=60.0, **over):
    cfg = default_config(robot, **over)
    plant = Plant(cfg.vehicle.mass_kg, cfg.vehicle.max_total_thrust_N, wall_x)
    core = CompanionCore(cfg, mission_name, hall_pipeline=FakeHall(plant), imu_detector=FakeImu())
    t, log, phases = 0.0, [], []
    while t < t_max and not core.done:
        out = core.step(t, plant.inputs(t))
        plant.apply(t, out)
        if not phases or phases[-1] != out.phase:
            phases.append(out.phase)
        log.append((t, *plant.pos, *plant.vel))
        t += DT
    return core, plant, np.array(log), phases


def test_hover_mission_takes_off_hovers_and_lands():
    core, plant, log, phases = fly("hover")
    assert core.done and core.completed, core.failure
    assert phases[:4] == ["prestream", "takeoff", "hover_pre", "mission"]
    assert phases[-2:] == ["landing", "done"]
    hover = log[(log[:, 0] > 8) & (log[:, 0] < 10)]
    assert np.all(np.abs(hover[:, 3] - 1.0) < 0.05)
    assert plant.pos[2] < 0.01 and not plant.armed
    s = core.summary()
    assert s["mission"] == "hover" and s["completed"] and s["impacts"] == []


def test_wall_mission_recovers_to_eq17_setpoint_and_lands():
    core, plant, log, phases = fly("wall", wall_x=2.75)
    assert core.done and core.completed, (core.failure, phases)
    assert "impact" in phases and "recover" in phases and "hover_post" in phases
    assert len(core.summary()["impacts"]) == 1
    ev = core.sup.impacts[0]
    i = int(np.argmin(np.abs(log[:, 0] - ev.t_s)))
    x_detect = log[i, 1]
    # eq. (17): hover and land L_c = 0.1 m back from where the impact was detected (direction +x)
    assert abs(core.sup.setpoint_nwu_m[0] - (x_detect - 0.1)) < 0.01
    assert abs(plant.pos[0] - (x_detect - 0.1)) < 0.05
    assert ev.t_s > 0


def test_wall_timeout_during_a_recovery_lands_at_the_recovery_setpoint():
    # the wall approach's timeout (0.5 s after its plan point) falls inside the recovery: the mission must
    # wait for the supervisor's hover and land there, not hover and land at the approach's end point beyond
    # the wall (seen on real PX4: a Quad whose recovery took three hits descended into the wall and stayed
    # armed against it at 0.24 m)
    core, plant, log, phases = fly("wall", wall_x=2.75, mission={"wall_timeout_s": 0.5})
    assert core.done and core.completed, (core.failure, phases)
    assert phases[phases.index("recover") + 1] == "hover_post", phases
    assert abs(plant.pos[0] - core.sup.setpoint_nwu_m[0]) < 0.05 and plant.pos[0] < 2.75 - 0.244 - 0.05
    assert plant.pos[2] < 0.01 and not plant.armed


def test_refused_offboard_times_out_with_failure():
    cfg = default_config("arq", control={"arming_timeout_s": 2.0})
    plant = Plant(cfg.vehicle.mass_kg, cfg.vehicle.max_total_thrust_N)
    core = CompanionCore(cfg, "hover", hall_pipeline=FakeHall(plant), imu_detector=FakeImu())
    t, reqs = 0.0, []
    while t < 10 and not core.done:
        out = core.step(t, plant.inputs(t))  # the plant never changes mode: OFFBOARD ignored
        reqs += out.requests
        t += DT
    assert core.done and not core.completed
    assert "OFFBOARD" in core.failure
    # OFFBOARD was asked once a second, not every cycle
    assert 1 < reqs.count(Request.OFFBOARD) <= 3


def test_stale_pose_in_flight_requests_land_and_aborts():
    cfg = default_config("arq")
    plant = Plant(cfg.vehicle.mass_kg, cfg.vehicle.max_total_thrust_N)
    core = CompanionCore(cfg, "hover", hall_pipeline=FakeHall(plant), imu_detector=FakeImu())
    t, frozen, last = 0.0, None, None
    while t < 20 and not core.done:
        inp = plant.inputs(t)
        if core.m.stage is Stage.HOVER_PRE and frozen is None:
            frozen = inp.vehicle
        if frozen is not None:
            inp = CoreInputs(vehicle=frozen, status=inp.status)
        last = core.step(t, inp)
        plant.apply(t, last)
        t += DT
    assert core.done and not core.completed
    assert Request.LAND in last.requests and "pose" in core.failure and core.took_off


def test_hall_silence_falls_back_to_imu_and_warns():
    cfg = default_config("arq")
    plant = Plant(cfg.vehicle.mass_kg, cfg.vehicle.max_total_thrust_N)
    core = CompanionCore(cfg, "hover", hall_pipeline=FakeHall(plant), imu_detector=FakeImu())
    t, warnings = 0.0, []
    while t < 8:
        inp = plant.inputs(t)
        if 4.0 < t < 5.0:
            inp = CoreInputs(imu=inp.imu, vehicle=inp.vehicle, status=inp.status)  # Hall silent
        out = core.step(t, inp)
        warnings += out.warnings
        plant.apply(t, out)
        t += DT
    assert any("falling back to IMU" in w for w in warnings)
    assert any("resumed" in w for w in warnings)
    assert not core.hall_fallback


def test_wall_plan_that_does_not_fit_fails_before_arming():
    core, plant, log, phases = fly("wall", wall_x=2.75, mission={"wall_speed_m_s": 3.5, "wall_plan_x_m": 1.0})
    assert core.done and not core.completed and "too short" in core.failure
    assert not plant.armed and phases == ["done"]


def test_refuses_to_take_over_an_armed_vehicle():
    cfg = default_config("arq")
    plant = Plant(cfg.vehicle.mass_kg, cfg.vehicle.max_total_thrust_N)
    plant.armed, plant.mode, plant.pos[2] = True, "HOLD", 1.0
    core = CompanionCore(cfg, "hover", hall_pipeline=FakeHall(plant), imu_detector=FakeImu())
    out = core.step(0.0, plant.inputs(0.0))
    assert core.done and "already armed" in core.failure
    assert out.attitude is None and out.position is None and out.requests == ()


def test_every_stage_has_a_handler_and_every_phase_names_a_stage_or_the_supervisor():
    core = CompanionCore(default_config("arq"), "hover", hall_pipeline=object(), imu_detector=FakeImu())
    assert set(core._stage_handlers) == set(Stage)
    _, _, _, phases = fly("wall", wall_x=2.75)
    assert set(phases) <= {s.value for s in Stage} | {"impact", "recover", "hover"}


def test_signals_report_what_the_core_saw_and_sent():
    cfg = default_config("arq")
    plant = Plant(cfg.vehicle.mass_kg, cfg.vehicle.max_total_thrust_N, wall_x=2.75)
    core = CompanionCore(cfg, "wall", hall_pipeline=FakeHall(plant), imu_detector=FakeImu())
    seen = {"position": 0, "attitude": 0}
    t = 0.0
    while t < 30 and not core.done:
        inp = plant.inputs(t)
        out = core.step(t, inp)
        s = out.signals
        assert s is not None and s.t_s == t and s.phase == out.phase
        assert s.pos_nwu_m == inp.vehicle.pos_nwu_m and s.vel_nwu_m_s == inp.vehicle.vel_nwu_m_s
        assert s.adc_counts == (512,) * 4 and s.impact_count == len(core.sup.impacts)
        assert s.arm_length_m == core.arm_state.length_m and s.deflection_m == core.arm_state.deflection_m
        if out.attitude is not None:
            seen["attitude"] += 1
            assert s.q_des_wxyz == tuple(out.attitude.q_wxyz) and s.thrust_N == out.attitude.thrust_N
            assert s.ref_pos_nwu_m is not None and s.ref_vel_nwu_m_s is not None
        else:  # no setpoint tracked: no reference, no attitude in the signals
            seen["position"] += out.position is not None
            assert s.q_des_wxyz is None and s.thrust_N is None and s.ref_pos_nwu_m is None
        assert s.detector_mode == "hall" and s.hall_health == "good" and not s.hall_fallback
        plant.apply(t, out)
        t += DT
    assert core.done and core.completed and seen["attitude"] > 1000 and seen["position"] > 10
    assert out.signals.impact_count == 1


def test_signals_before_any_pose_are_unknown_not_zero():
    core = CompanionCore(default_config("arq"), "hover", hall_pipeline=FakeHall(None), imu_detector=FakeImu())
    s = core.step(0.0, CoreInputs()).signals
    assert s.phase == "wait" and s.pos_nwu_m is None and s.pitch_deg is None and s.adc_counts is None
    # no Hall frame yet: the IMU is the detector (said only in the signals: no warning on the ground)
    assert signal_values(s) == {"t_s": 0.0, "phase": "wait", "hall_fallback": 1, "detector_mode": "imu",
                                "hall_health": "good", "impacts_rejected": 0, "impact_count": 0}
    assert core.step(0.004, CoreInputs()).warnings == ()


# ---- the repeated wall mission ([mission].wall_repeats, Fig. 10) -------------------------------------
class RearmingHall(FakeHall):
    """FakeHall that re-arms once the arms have been free for `rearm_s` (as the Hall detector does)."""

    def __init__(self, plant, rearm_s=0.3):
        super().__init__(plant)
        self.rearm_s, self._free_since = rearm_s, None

    def update(self, fr, q, *rest):
        state, ev = super().update(fr, q, *rest)
        if self.fired and max(state.deflection_m) == 0.0:
            self._free_since = fr.t_s if self._free_since is None else self._free_since
            if fr.t_s - self._free_since >= self.rearm_s:
                self.fired, self._free_since = False, None
        else:
            self._free_since = None
        return state, ev


def fly_repeat(hall_cls, t_max=120.0, **over):
    """The wall mission with over's config; returns (core, plant, log, phases, approach starts, warnings)."""
    cfg = default_config("arq", **over)
    plant = Plant(cfg.vehicle.mass_kg, cfg.vehicle.max_total_thrust_N, 2.75)
    core = CompanionCore(cfg, "wall", hall_pipeline=hall_cls(plant), imu_detector=FakeImu())
    t, log, phases, starts, warnings = 0.0, [], [], [], []
    while t < t_max and not core.done:
        n = core.wall_approaches
        out = core.step(t, plant.inputs(t))
        if core.wall_approaches > n:  # an approach began this cycle: where is the robot?
            starts.append((t, plant.pos.copy(), plant.vel.copy()))
        warnings += out.warnings
        plant.apply(t, out)
        if not phases or phases[-1] != out.phase:
            phases.append(out.phase)
        log.append((t, *plant.pos, *plant.vel))
        t += DT
    return core, plant, np.array(log), phases, starts, warnings


def test_repeated_wall_mission_returns_to_start_and_hits_again():
    core, plant, log, phases, starts, warnings = fly_repeat(RearmingHall, mission={"wall_repeats": 3, "hover_s": 1.0})
    assert core.done and core.completed, (core.failure, warnings)
    assert core.wall_approaches == 3 and core.approaches_recovered == 3 and len(core.sup.impacts) == 3
    assert phases.count("impact") == 3 and phases.count("recover") == 3
    assert phases.count("hover_post") == 1 and phases[-2:] == ["landing", "done"]  # one landing, after the last hit
    # every approach starts at rest at the first one's start point (the hover point above the take-off spot)
    p0 = starts[0][1]
    assert abs(p0[2] - 1.0) < 0.05
    for _, p, v in starts[1:]:
        assert np.linalg.norm(p - p0) < 0.05 and np.linalg.norm(v) < 0.1
    # between hits the robot was back near the start: the log's x drops below start + 0.1 m after each impact
    t_imp = [e.t_s for e in core.sup.impacts]
    for k in range(2):
        between = log[(log[:, 0] > t_imp[k]) & (log[:, 0] < t_imp[k + 1])]
        assert between[:, 1].min() < p0[0] + 0.1 and between[:, 1].max() < 2.75
    # the same approach each time: hit k comes as long after approach k began for every k
    assert np.ptp([ti - ts for ti, (ts, _, _) in zip(t_imp, starts)]) < 0.02
    assert t_imp[0] < starts[1][0] < t_imp[1] < starts[2][0] < t_imp[2]
    assert core.summary()["completed"] and len(core.summary()["impacts"]) == 3


def test_one_approach_default_is_the_single_wall_mission():
    core, _, _, phases, starts, warnings = fly_repeat(RearmingHall)
    assert core.completed and core.wall_approaches == 1 and len(core.sup.impacts) == 1 and len(starts) == 1
    assert not core.repeating and warnings == []


def test_detector_that_never_rearms_ends_the_repeated_mission_after_the_silent_approach():
    # FakeHall fires once only: the second approach meets the wall undetected; the mission must not fly a third
    core, plant, _, phases, starts, warnings = fly_repeat(FakeHall, mission={"wall_repeats": 3, "hover_s": 1.0})
    assert core.done and not core.completed and core.failure is None
    assert core.wall_approaches == 2 and core.approaches_recovered == 1 and len(core.sup.impacts) == 1
    assert any("no impact detected on approach 2 of 3" in w for w in warnings)
    assert phases[-2:] == ["landing", "done"] and not plant.armed


def test_timed_out_recovery_stops_repeating():
    core, _, _, phases, starts, warnings = fly_repeat(
        RearmingHall, mission={"wall_repeats": 3, "hover_s": 1.0},
        recovery={"recover_timeout_s": 0.5, "settle_dwell_s": 10.0})
    assert core.done and not core.completed
    assert core.wall_approaches == 1 and core.approaches_recovered == 0
    assert any("recovery timed out after approach 1 of 3" in w for w in warnings)
