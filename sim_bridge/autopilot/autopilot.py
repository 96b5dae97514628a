"""The emulated PX4 flight stack: commander + position/attitude/rate control + mixer.

`Autopilot.update(t_s, estimate, arm_lengths_m)` is called at the control rate and returns the four
rotor thrust commands [N] (the motor model lags and limits them). Setpoints and commands come in
through the `cmd_*` / `set_*` methods (the MAVLink endpoint calls them, already converted to NWU/FLU).
No I/O, no clock.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from collections.abc import Sequence

import numpy as np

from arq_contracts.px4 import Severity

from . import qmath as qm
from .airframe import Airframe
from .attitude import AttitudeControl, AttitudeGains, RateControl, RateGains, torque_scale_Nm
from .commander import CmdResult, Commander, CommanderConfig
from .mixer import Mixer
from .navigator import Navigator, NavigatorConfig
from .position import NAN, NAN3, PositionControl, PositionGains, TrajectorySetpoint, body_z_to_attitude
from .sensors import Estimate


#: POSCTL: below this speed [m/s] a released stick locks the position (above it the vehicle brakes).
BRAKED_M_S = 0.3


@dataclass(frozen=True)
class ManualConfig:
    """POSCTL with MANUAL_CONTROL sticks (PX4's manual position flight task, without its smoothing)."""

    vel_xy_m_s: float = 10.0  # MPC_VEL_MANUAL
    vel_up_m_s: float = 3.0  # MPC_Z_VEL_MAX_UP
    vel_down_m_s: float = 1.5  # MPC_Z_VEL_MAX_DN
    yaw_rate_rad_s: float = math.radians(150.0)  # MPC_MAN_Y_MAX
    deadzone: float = 0.1  # MPC_HOLD_DZ
    loss_timeout_s: float = 0.5  # COM_RC_LOSS_T: older sticks are centred


@dataclass(frozen=True)
class ManualInput:
    """MANUAL_CONTROL in PX4's internal ranges, each -1..1: pitch forward +, roll right +, throttle up +
    (centred 0), yaw clockwise +."""

    t_s: float
    pitch: float = 0.0
    roll: float = 0.0
    throttle: float = 0.0
    yaw: float = 0.0


@dataclass(frozen=True)
class AutopilotConfig:
    commander: CommanderConfig = field(default_factory=CommanderConfig)
    position: PositionGains = field(default_factory=PositionGains)
    attitude: AttitudeGains = field(default_factory=AttitudeGains)
    rate: RateGains = field(default_factory=RateGains)
    navigator: NavigatorConfig = field(default_factory=NavigatorConfig)
    manual: ManualConfig = field(default_factory=ManualConfig)
    attitude_mode: str = "mixed"  # "mixed" (PX4, yaw weight) | "reduced" | "full"
    #: eq. 10: allocate with the measured arm lengths (compliant robot); False = eq. 2 with L
    mixer_uses_arm_lengths: bool = True
    #: commander + position loop rate [Hz] (PX4: each local-position estimate, ~100 Hz from EKF2)
    position_hz: float = 100.0


@dataclass
class OffboardSetpoint:
    """The latest offboard setpoint, NWU/FLU. kind: 'trajectory' | 'attitude' | 'rates'."""

    kind: str
    t_s: float
    trajectory: TrajectorySetpoint | None = None
    q_wxyz: qm.Q | None = None
    thrust_norm: float = 0.0
    body_rates_flu_rad_s: qm.Vec | None = None  # finite components only are used


class Autopilot:
    def __init__(self, airframe: Airframe, config: AutopilotConfig = AutopilotConfig()):
        self.af = airframe
        self.cfg = config
        self.commander = Commander(config.commander)
        self.pos_ctl = PositionControl(airframe.hover_thrust_norm, config.position)
        self.att_ctl = AttitudeControl(config.attitude, config.attitude_mode)
        self.rate_ctl = RateControl(config.rate)
        self.mixer = Mixer(airframe.c_tau_m, airframe.max_thrust_per_motor_N, airframe.arm_length_m)
        self.torque_scale = torque_scale_Nm(airframe)
        self.offboard: OffboardSetpoint | None = None
        self.navigator = Navigator(config.navigator)
        self.manual: ManualInput | None = None
        self._manual_was_active = False
        self._hold_sp: TrajectorySetpoint | None = None
        self._last_t: float | None = None
        self._saturated = False
        self._vel_prev: qm.Vec | None = None
        self._vel_dot = (0.0, 0.0, 0.0)
        self._last_mode = self.commander.mode
        self._last_armed = False
        self._takeoff_z: float | None = None
        self._outer_t: float | None = None
        self._outer_period_s = 1.0 / config.position_hz
        self._outer_q_sp: qm.Q = (1.0, 0.0, 0.0, 0.0)
        self._outer_thrust = 0.0
        self._idle = False
        # last outputs, for telemetry (ATTITUDE_TARGET, POSITION_TARGET_LOCAL_NED)
        self.q_sp: qm.Q = (1.0, 0.0, 0.0, 0.0)
        self.thrust_sp_norm = 0.0
        self.rate_sp: qm.Vec = (0.0, 0.0, 0.0)
        self.traj_sp: TrajectorySetpoint = TrajectorySetpoint()
        self.estimate: Estimate | None = None

    # --- commands (return CmdResult, reason) -------------------------------------------------
    def cmd_arm(self, t_s: float, arm: bool, force: bool = False) -> tuple[CmdResult, str]:
        pos = self.estimate.pos_nwu_m if self.estimate else (0.0, 0.0, 0.0)
        return self.commander.request_arm(t_s, arm, force, pos)

    def cmd_set_mode(self, t_s: float, mode: str) -> tuple[CmdResult, str]:
        if mode == "MISSION" and not self.navigator.has_mission:
            return CmdResult.TEMPORARILY_REJECTED, "Mode not available: no valid mission"
        res = self.commander.request_mode(t_s, mode)
        if res[0] == CmdResult.ACCEPTED:
            self.navigator.reposition_target = None  # a plain HOLD holds where it is
        return res

    def cmd_reposition(self, t_s: float, target_nwu_m: Sequence[float], yaw_rad: float = NAN,
                       change_mode: bool = True) -> tuple[CmdResult, str]:
        """DO_REPOSITION: fly to target (NaN components: keep) and hold there, in HOLD. Ignored (but
        accepted, as PX4 does) while disarmed or without the change-mode flag outside HOLD."""
        cmdr = self.commander
        if not cmdr.armed:
            return CmdResult.ACCEPTED, ""
        if cmdr.mode != "HOLD":
            if not change_mode:
                return CmdResult.ACCEPTED, ""
            res = cmdr.request_mode(t_s, "HOLD")
            if res[0] != CmdResult.ACCEPTED:
                return res
        self.navigator.reposition(tuple(float(v) for v in target_nwu_m), yaw_rad)
        return CmdResult.ACCEPTED, ""

    def cmd_mission_start(self, t_s: float, first: int = 0) -> tuple[CmdResult, str]:
        """MAV_CMD_MISSION_START: AUTO.MISSION from item `first`."""
        if not self.navigator.has_mission:
            return CmdResult.DENIED, "Mission start denied: no valid mission"
        if first > 0 and not self.navigator.set_current(first):
            return CmdResult.DENIED, f"Mission start denied: no item {first}"
        return self.commander.request_mode(t_s, "MISSION")

    def set_manual(self, sticks: ManualInput) -> None:
        self.manual = sticks

    def cmd_takeoff(self, t_s: float, alt_above_home_m: float = NAN) -> tuple[CmdResult, str]:
        if not self.commander.armed:
            return CmdResult.TEMPORARILY_REJECTED, "Takeoff denied: disarmed"
        if math.isfinite(alt_above_home_m) and alt_above_home_m <= 0.0:
            return CmdResult.DENIED, f"Takeoff denied: altitude {alt_above_home_m} m is not above home"
        alt = alt_above_home_m if math.isfinite(alt_above_home_m) else self.commander.cfg.takeoff_alt_m
        home_z = self.commander.home_nwu_m[2] if self.commander.home_nwu_m else 0.0
        res = self.commander.request_mode(t_s, "TAKEOFF")
        if res[0] == CmdResult.ACCEPTED:
            self._takeoff_z = home_z + alt
        return res

    def cmd_land(self, t_s: float) -> tuple[CmdResult, str]:
        return self.commander.request_mode(t_s, "LAND")

    def set_offboard(self, sp: OffboardSetpoint) -> None:
        """A validated setpoint (the endpoint rejects NaN/garbage before calling this)."""
        self.offboard = sp
        self.commander.offboard_setpoint_received(sp.t_s)

    def warm_up(self) -> None:
        """Load/compile the inner loop's numba kernels (_kernels.py); no state changes."""
        q = (1.0, 0.0, 0.0, 0.0)
        self.att_ctl.update(q, q)  # stateless
        RateControl(self.cfg.rate).update((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, True, False)  # a throwaway one
        self.mixer.mix(0.0, (0.0, 0.0, 0.0))  # stateless

    # --- control cycle -----------------------------------------------------------------------
    def update(self, t_s: float, est: Estimate, arm_lengths_m: Sequence[float] | None = None) -> list[float]:
        """One control cycle; returns rotor thrust commands [N], arms 1..4.

        Multi-rate like PX4: the commander and the position loop run at `position_hz` (PX4 runs
        them on each local-position estimate), attitude and rate loops on every call.
        """
        dt = 0.0 if self._last_t is None else t_s - self._last_t
        self._last_t = t_s
        self.estimate = est
        cmdr = self.commander
        outer_due = self._outer_t is None or t_s - self._outer_t >= self._outer_period_s - 1e-9
        if outer_due:
            dt_outer = 0.0 if self._outer_t is None else t_s - self._outer_t
            self._outer_t = t_s
            self._outer(t_s, est, dt_outer)
        if not cmdr.armed or self._idle:
            return [0.0, 0.0, 0.0, 0.0]

        if self.cfg.mixer_uses_arm_lengths and arm_lengths_m is not None:
            self.mixer.set_arm_lengths(arm_lengths_m)
        ob = self.offboard
        if cmdr.mode == "OFFBOARD" and ob is not None and ob.kind != "trajectory":
            thrust = ob.thrust_norm
            if ob.kind == "attitude":
                q_sp = ob.q_wxyz
                yaw_ff = ob.body_rates_flu_rad_s[2] if ob.body_rates_flu_rad_s is not None else NAN
                rate_sp = self.att_ctl.update(est.q_wxyz, q_sp, yaw_ff if math.isfinite(yaw_ff) else NAN)
            else:  # body rates
                q_sp = est.q_wxyz
                r = ob.body_rates_flu_rad_s or (0.0, 0.0, 0.0)
                rate_sp = tuple(x if math.isfinite(x) else 0.0 for x in r)  # type: ignore[assignment]
        else:
            q_sp, thrust = self._outer_q_sp, self._outer_thrust
            rate_sp = self.att_ctl.update(est.q_wxyz, q_sp, self.traj_sp.yaw_rate_rad_s)
        self.q_sp, self.thrust_sp_norm, self.rate_sp = q_sp, thrust, rate_sp
        torque_n = self.rate_ctl.update(rate_sp, est.omega_flu_rad_s, dt, cmdr.landed, self._saturated)
        s = self.torque_scale
        torque = (torque_n[0] * s[0], torque_n[1] * s[1], torque_n[2] * s[2])
        f, self._saturated = self.mixer.mix(self.af.thrust_N_from_norm(thrust), torque)
        return f

    def _outer(self, t_s: float, est: Estimate, dt: float) -> None:
        """Commander, land detector, mode logic and position control (at position_hz)."""
        cmdr = self.commander
        if self._vel_prev is not None and dt > 0.0:
            a = 1.0 - math.exp(-2.0 * math.pi * 5.0 * dt)  # PX4 MPC_VELD_LP 5 Hz
            raw = qm.scale(qm.sub(est.vel_nwu_m_s, self._vel_prev), 1.0 / dt)
            self._vel_dot = qm.add(self._vel_dot, qm.scale(qm.sub(raw, self._vel_dot), a))
        self._vel_prev = est.vel_nwu_m_s
        cmdr.update(t_s, est.pos_nwu_m, est.vel_nwu_m_s, est.valid)
        if cmdr.mode != self._last_mode or (cmdr.armed and not self._last_armed):
            self._on_mode_entry(cmdr.mode, est)
        self._last_mode = cmdr.mode
        self._idle = False
        if not cmdr.armed:
            self._last_armed = False
            self._reset_controllers()
            return
        self._last_armed = True
        ob = self.offboard
        if cmdr.mode == "OFFBOARD" and ob is not None and ob.kind != "trajectory":
            self.pos_ctl.reset()
            return
        sp = self._trajectory_for_mode(cmdr.mode, est, dt)
        self.traj_sp = sp
        if cmdr.landed and not self._wants_climb(sp, est):
            # PX4 keeps the motors at idle on the ground until a setpoint asks to climb
            self._reset_controllers()
            self._idle = True
            self.q_sp, self.thrust_sp_norm = est.q_wxyz, 0.0
            return
        body_z, thrust = self.pos_ctl.update(sp, est.pos_nwu_m, est.vel_nwu_m_s, self._vel_dot, dt)
        yaw = sp.yaw_rad if math.isfinite(sp.yaw_rad) else qm.yaw_of(est.q_wxyz)
        self._outer_q_sp = body_z_to_attitude(body_z, yaw)
        self._outer_thrust = thrust
        if cmdr.mode == "TAKEOFF" and self._takeoff_z is not None and abs(est.pos_nwu_m[2] - self._takeoff_z) < 0.1:
            cmdr.takeoff_complete(t_s)

    # --- helpers -----------------------------------------------------------------------------
    def _reset_controllers(self) -> None:
        self.pos_ctl.reset()
        self.rate_ctl.reset()
        self._saturated = False

    def _on_mode_entry(self, mode: str, est: Estimate) -> None:
        """Capture the hold point when entering a position-holding mode."""
        p = est.pos_nwu_m
        yaw = qm.yaw_of(est.q_wxyz)
        self._hold_sp = TrajectorySetpoint(pos_nwu_m=p, yaw_rad=yaw)
        self._manual_was_active = False
        if mode in ("MISSION", "RTL", "HOLD"):
            cmdr = self.commander
            home = cmdr.home_nwu_m if cmdr.home_nwu_m is not None else tuple(p)
            self.navigator.enter(mode, self._last_t or 0.0, tuple(p), yaw, home, cmdr.landed)
        if mode == "LAND":
            self._hold_sp = TrajectorySetpoint(pos_nwu_m=(p[0], p[1], NAN), vel_nwu_m_s=(NAN, NAN, -self.commander.cfg.land_speed_m_s), yaw_rad=yaw)

    def _trajectory_for_mode(self, mode: str, est: Estimate, dt: float = 0.0) -> TrajectorySetpoint:
        if mode == "OFFBOARD" and self.offboard is not None and self.offboard.trajectory is not None:
            return self.offboard.trajectory
        nav = self.navigator
        if mode in ("MISSION", "RTL") or (mode == "HOLD" and nav.reposition_target is not None):
            return self._navigate(mode, est, dt)
        if mode == "POSCTL" and self.manual is not None and (self._last_t or 0.0) - self.manual.t_s <= self.cfg.manual.loss_timeout_s:
            return self._posctl(est, dt)
        if mode == "TAKEOFF" and self._takeoff_z is not None and self._hold_sp is not None:
            hp = self._hold_sp.pos_nwu_m
            return TrajectorySetpoint(pos_nwu_m=(hp[0], hp[1], self._takeoff_z), yaw_rad=self._hold_sp.yaw_rad)
        if self._hold_sp is None:
            self._on_mode_entry(mode, est)
        return self._hold_sp  # type: ignore[return-value]

    def _navigate(self, mode: str, est: Estimate, dt: float) -> TrajectorySetpoint:
        """AUTO.MISSION, AUTO.RTL, HOLD with a reposition: the navigator's setpoint; its mode requests
        (a mission's RTL item) and messages go through the commander."""
        cmdr, nav = self.commander, self.navigator
        home = cmdr.home_nwu_m if cmdr.home_nwu_m is not None else tuple(est.pos_nwu_m)
        last = self.traj_sp.pos_nwu_m
        sp_pos = tuple(last) if all(math.isfinite(v) for v in last) else None
        t = self._last_t or 0.0
        sp = nav.update(mode, t, dt, tuple(est.pos_nwu_m), sp_pos, home, cmdr.landed, cmdr.cfg.land_speed_m_s,
                        cmdr.cfg.takeoff_alt_m)
        for text in nav.events:
            cmdr.log(t, Severity.INFO, text)
        nav.events.clear()
        if nav.requested_mode is not None:
            want, nav.requested_mode = nav.requested_mode, None
            cmdr.switch_mode(t, want, "mission item")
        return sp

    def _posctl(self, est: Estimate, dt: float) -> TrajectorySetpoint:
        """POSCTL with live sticks: velocity from the deflected sticks (heading frame), position and
        heading held where the sticks are centred."""
        mc, m = self.cfg.manual, self.manual
        dz = mc.deadzone
        yaw = qm.yaw_of(est.q_wxyz)
        hold = self._hold_sp if self._hold_sp is not None else TrajectorySetpoint(pos_nwu_m=est.pos_nwu_m, yaw_rad=yaw)
        hp = list(hold.pos_nwu_m)
        pitch, roll = (v if abs(v) > dz else 0.0 for v in (m.pitch, m.roll))
        thr = m.throttle if abs(m.throttle) > dz else 0.0
        yaw_in = m.yaw if abs(m.yaw) > dz else 0.0
        pos = [hp[0], hp[1], hp[2]]
        vel = [0.0, 0.0, 0.0]
        v_est = est.vel_nwu_m_s
        if pitch or roll:
            c, s_ = math.cos(yaw), math.sin(yaw)
            fwd, right = pitch * mc.vel_xy_m_s, roll * mc.vel_xy_m_s
            vel[0], vel[1] = fwd * c + right * s_, fwd * s_ - right * c  # NWU: right is -left
        if pitch or roll or math.hypot(v_est[0], v_est[1]) > BRAKED_M_S:
            pos[0] = pos[1] = NAN  # fly the stick velocity, or brake to 0; the position locks once stopped
            hp[0], hp[1] = est.pos_nwu_m[0], est.pos_nwu_m[1]
        if thr:
            vel[2] = thr * (mc.vel_up_m_s if thr > 0 else mc.vel_down_m_s)
        if thr or abs(v_est[2]) > BRAKED_M_S:
            pos[2] = NAN
            hp[2] = est.pos_nwu_m[2]
        yaw_sp, yaw_rate = (hold.yaw_rad if math.isfinite(hold.yaw_rad) else yaw), NAN
        if yaw_in:
            yaw_rate = -yaw_in * mc.yaw_rate_rad_s  # clockwise (NED) is negative about NWU's up axis
            yaw_sp = NAN
        self._hold_sp = TrajectorySetpoint(pos_nwu_m=tuple(hp), yaw_rad=yaw if yaw_in else yaw_sp)  # type: ignore[arg-type]
        return TrajectorySetpoint(pos_nwu_m=tuple(pos), vel_nwu_m_s=tuple(vel), yaw_rad=yaw_sp, yaw_rate_rad_s=yaw_rate)  # type: ignore[arg-type]

    @staticmethod
    def _wants_climb(sp: TrajectorySetpoint, est: Estimate) -> bool:
        pz, vz, az = sp.pos_nwu_m[2], sp.vel_nwu_m_s[2], sp.acc_nwu_m_s2[2]
        return (math.isfinite(pz) and pz > est.pos_nwu_m[2] + 0.05) or (math.isfinite(vz) and vz > 0.1) or (
            math.isfinite(az) and az > 0.5
        )
