"""Pure conversion between MAVLink messages (PX4's NED/FRD) and companion types (NWU/FLU, SI).

No sockets: decoding reads fields of pymavlink message objects; encoding asks a pymavlink
`MAVLink` protocol object to build (not send) a message, so the same code serves the UDP/serial
link in flight and the in-memory bytes of lockstep. Frames change only through
companion/mavlink/frames.py.

Thrust model (must match the autopilot, see docs/mavlink.md): PX4's normalized collective thrust
u in [0, 1] along body -z (FRD) is thrust_N = max_total_thrust_N * u. The companion's
AttitudeTarget.thrust_N is divided by max_total_thrust_N and clipped to [0, 1].
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pymavlink.dialects.v20 import common as mavlink2

from arq_contracts.px4 import (AttitudeTargetIgnore, CustomMode, MainMode, MavCmd, MavFrame, ModeFlag,
                               PositionTargetIgnore, Px4Mode, mode_of)
from companion.mavlink import frames
from arq_contracts.types import AttitudeTarget, AutopilotStatus, ImuSample, PositionTarget, VehicleState

# PX4's modes, type_mask bits and command ids: the shared contract (arq_contracts/px4.py).
MAV_MODE_FLAG_SAFETY_ARMED = int(ModeFlag.SAFETY_ARMED)
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = int(ModeFlag.CUSTOM_MODE_ENABLED)
# SET_ATTITUDE_TARGET type_mask bits
ATT_IGNORE_BODY_RATES = int(AttitudeTargetIgnore.BODY_RATES)
ATT_IGNORE_THRUST = int(AttitudeTargetIgnore.THROTTLE)
ATT_IGNORE_ATTITUDE = int(AttitudeTargetIgnore.ATTITUDE)
# SET_POSITION_TARGET_LOCAL_NED type_mask bits
POS_IGNORE_POS = int(PositionTargetIgnore.POSITION)
POS_IGNORE_VEL = int(PositionTargetIgnore.VELOCITY)
POS_IGNORE_ACC = int(PositionTargetIgnore.ACCELERATION)
POS_IGNORE_YAW = int(PositionTargetIgnore.YAW)
POS_IGNORE_YAW_RATE = int(PositionTargetIgnore.YAW_RATE)

# Message ids the companion asks for at the telemetry rate (SET_MESSAGE_INTERVAL).
STREAM_IDS = {
    "ATTITUDE_QUATERNION": mavlink2.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
    "LOCAL_POSITION_NED": mavlink2.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
    "HIGHRES_IMU": mavlink2.MAVLINK_MSG_ID_HIGHRES_IMU,
}
SLOW_STREAM_IDS = {"EXTENDED_SYS_STATE": mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE}


def mode_name(custom_mode: int) -> str:
    """PX4 mode name from HEARTBEAT.custom_mode ("UNKNOWN(main/sub)" if not a known PX4 mode)."""
    main, sub = CustomMode.unpack(custom_mode)
    mode = mode_of(main, sub)
    if mode is not None:
        return mode.value
    return f"UNKNOWN({main}/{sub if main == MainMode.AUTO else 0})"


def set_mode_params(mode: str) -> tuple[float, float, float]:
    """(param1, param2, param3) of MAV_CMD_DO_SET_MODE for a PX4 mode name."""
    c = Px4Mode(mode).custom
    return float(MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(c.main), float(c.sub)


def thrust_to_normalized(thrust_N: float, max_total_thrust_N: float) -> float:
    """Collective thrust [N] -> PX4 normalized thrust in [0, 1] (linear model)."""
    if not math.isfinite(thrust_N):
        return 0.0
    return float(min(max(thrust_N / max_total_thrust_N, 0.0), 1.0))


def normalized_to_thrust(u: float, max_total_thrust_N: float) -> float:
    return float(u) * max_total_thrust_N


def is_autopilot_heartbeat(msg: mavlink2.MAVLink_message) -> bool:
    return (msg.get_type() == "HEARTBEAT" and msg.autopilot != mavlink2.MAV_AUTOPILOT_INVALID
            and msg.type != mavlink2.MAV_TYPE_GCS)


@dataclass
class TelemetryState:
    """Latest decoded telemetry; `update(t_s, msg)` folds one message in (t_s: host arrival time)."""

    # plain float tuples (not arrays): frames' cheap path, and nothing here needs array maths
    pos_ned: tuple[float, float, float] | None = None
    vel_ned: tuple[float, float, float] | None = None
    q_ned_frd: tuple[float, float, float, float] | None = None
    omega_frd: tuple[float, float, float] | None = None
    t_pose_s: float | None = None
    t_att_s: float | None = None
    boot_pose_ms: int | None = None  # the autopilot's time_boot_ms of the latest pose / attitude
    boot_att_ms: int | None = None
    armed: bool = False
    mode: str = "UNKNOWN"
    landed: bool = True
    t_status_s: float | None = None
    t_last_s: float | None = None  # any message from the autopilot

    def update(self, t_s: float, msg: mavlink2.MAVLink_message) -> ImuSample | None:
        """Fold `msg` in; returns an ImuSample for HIGHRES_IMU (the detectors want every one)."""
        kind = msg.get_type()
        self.t_last_s = t_s
        if kind == "LOCAL_POSITION_NED":
            self.pos_ned = (float(msg.x), float(msg.y), float(msg.z))
            self.vel_ned = (float(msg.vx), float(msg.vy), float(msg.vz))
            self.t_pose_s = t_s
            self.boot_pose_ms = int(msg.time_boot_ms)
        elif kind == "ATTITUDE_QUATERNION":
            self.q_ned_frd = (float(msg.q1), float(msg.q2), float(msg.q3), float(msg.q4))
            self.omega_frd = (float(msg.rollspeed), float(msg.pitchspeed), float(msg.yawspeed))
            self.t_att_s = t_s
            self.boot_att_ms = int(msg.time_boot_ms)
        elif kind == "HEARTBEAT" and is_autopilot_heartbeat(msg):
            self.armed = bool(msg.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)
            self.mode = mode_name(msg.custom_mode)
            self.t_status_s = t_s
        elif kind == "EXTENDED_SYS_STATE":
            self.landed = msg.landed_state == mavlink2.MAV_LANDED_STATE_ON_GROUND
        elif kind == "HIGHRES_IMU":
            return imu_from_highres(t_s, msg)
        return None

    def vehicle(self) -> VehicleState | None:
        """VehicleState (NWU/FLU) stamped with the older of the pose and attitude arrival times (`t_s`)
        and of their time_boot_ms (`t_autopilot_s`: the autopilot's clock)."""
        if self.pos_ned is None or self.q_ned_frd is None:
            return None
        boot = (self.boot_pose_ms, self.boot_att_ms)
        return VehicleState(
            t_s=min(self.t_pose_s, self.t_att_s),
            pos_nwu_m=frames.ned_to_nwu_tuple(self.pos_ned),
            vel_nwu_m_s=frames.ned_to_nwu_tuple(self.vel_ned),
            q_wxyz=frames.q_ned_frd_to_nwu_flu_tuple(self.q_ned_frd),
            omega_flu_rad_s=frames.frd_to_flu_tuple(self.omega_frd),
            t_autopilot_s=min(boot) / 1000.0 if None not in boot else None,
        )

    def status(self) -> AutopilotStatus | None:
        if self.t_status_s is None:
            return None
        return AutopilotStatus(self.t_status_s, self.armed, self.mode, self.landed)


def imu_from_highres(t_s: float, msg: mavlink2.MAVLink_highres_imu_message) -> ImuSample:
    """HIGHRES_IMU (FRD, m/s^2, rad/s) -> ImuSample (FLU)."""
    acc = frames.frd_to_flu_tuple((msg.xacc, msg.yacc, msg.zacc))
    gyro = frames.frd_to_flu_tuple((msg.xgyro, msg.ygyro, msg.zgyro))
    return ImuSample(t_s, acc, gyro)


def _boot_ms(t_s: float) -> int:
    return int(t_s * 1000.0) & 0xFFFFFFFF


def encode_attitude_target(mav: mavlink2.MAVLink, att: AttitudeTarget, max_total_thrust_N: float, target_system: int,
                           target_component: int) -> mavlink2.MAVLink_set_attitude_target_message:
    """AttitudeTarget -> SET_ATTITUDE_TARGET (q body FRD -> local NED, normalized thrust)."""
    q = frames.q_nwu_flu_to_ned_frd(att.q_wxyz)
    q = q / math.sqrt(q.dot(q))  # np.linalg.norm(q) is sqrt(q.dot(q)): the same value, without its dispatch
    mask = ATT_IGNORE_BODY_RATES
    rates = (0.0, 0.0, 0.0)
    if att.body_rate_flu_rad_s is not None:
        mask = 0
        rates = tuple(frames.flu_to_frd(att.body_rate_flu_rad_s).tolist())
    return mav.set_attitude_target_encode(
        _boot_ms(att.t_s), target_system, target_component, mask,
        q.tolist(), rates[0], rates[1], rates[2],
        thrust_to_normalized(att.thrust_N, max_total_thrust_N))


def position_type_mask(pt: PositionTarget) -> int:
    mask = 0
    if pt.pos_nwu_m is None:
        mask |= POS_IGNORE_POS
    if pt.vel_nwu_m_s is None:
        mask |= POS_IGNORE_VEL
    if pt.acc_nwu_m_s2 is None:
        mask |= POS_IGNORE_ACC
    if pt.yaw_rad is None:
        mask |= POS_IGNORE_YAW
    return mask | POS_IGNORE_YAW_RATE


def encode_position_target(mav: mavlink2.MAVLink, pt: PositionTarget, target_system: int,
                           target_component: int) -> mavlink2.MAVLink_set_position_target_local_ned_message:
    """PositionTarget -> SET_POSITION_TARGET_LOCAL_NED (frame LOCAL_NED; unset fields masked out)."""
    p = frames.nwu_to_ned(pt.pos_nwu_m) if pt.pos_nwu_m is not None else np.zeros(3)
    v = frames.nwu_to_ned(pt.vel_nwu_m_s) if pt.vel_nwu_m_s is not None else np.zeros(3)
    a = frames.nwu_to_ned(pt.acc_nwu_m_s2) if pt.acc_nwu_m_s2 is not None else np.zeros(3)
    yaw = frames.yaw_nwu_to_ned(pt.yaw_rad) if pt.yaw_rad is not None else 0.0
    return mav.set_position_target_local_ned_encode(
        _boot_ms(pt.t_s), target_system, target_component, MavFrame.LOCAL_NED, position_type_mask(pt),
        *p.tolist(), *v.tolist(), *a.tolist(), float(yaw), 0.0)


def encode_set_mode(mav: mavlink2.MAVLink, mode: str, target_system: int, target_component: int,
                    confirmation: int = 0) -> mavlink2.MAVLink_command_long_message:
    p1, p2, p3 = set_mode_params(mode)
    return mav.command_long_encode(target_system, target_component, MavCmd.DO_SET_MODE, confirmation,
                                   p1, p2, p3, 0, 0, 0, 0)


def encode_arm(mav: mavlink2.MAVLink, arm: bool, target_system: int, target_component: int,
               confirmation: int = 0) -> mavlink2.MAVLink_command_long_message:
    return mav.command_long_encode(target_system, target_component, MavCmd.COMPONENT_ARM_DISARM, confirmation,
                                   1.0 if arm else 0.0, 0, 0, 0, 0, 0, 0)


def encode_message_interval(mav: mavlink2.MAVLink, msg_id: int, rate_hz: float, target_system: int,
                            target_component: int) -> mavlink2.MAVLink_command_long_message:
    interval_us = -1.0 if rate_hz <= 0 else 1e6 / rate_hz
    return mav.command_long_encode(target_system, target_component, MavCmd.SET_MESSAGE_INTERVAL, 0,
                                   float(msg_id), interval_us, 0, 0, 0, 0, 0)


def encode_heartbeat(mav: mavlink2.MAVLink) -> mavlink2.MAVLink_heartbeat_message:
    """The companion's own 1 Hz heartbeat: an onboard computer (MAV_TYPE_ONBOARD_CONTROLLER, no autopilot)."""
    return mav.heartbeat_encode(mavlink2.MAV_TYPE_ONBOARD_CONTROLLER, mavlink2.MAV_AUTOPILOT_INVALID, 0, 0,
                                mavlink2.MAV_STATE_ACTIVE)
