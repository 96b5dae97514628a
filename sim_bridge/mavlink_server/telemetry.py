"""What the emulated PX4 reports: one builder per MAVLink message, from the autopilot's state.

Each builder is `(mav, vehicle, t_s) -> message | None` (None: nothing to report yet, e.g. no
estimate). The autopilot works in NWU/FLU; every value changes frame here, through sim_bridge.ned,
and nowhere else. Times (`time_boot_ms`, `time_usec`) are simulation time.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from collections.abc import Sequence
from typing import Callable

from pymavlink.dialects.v20 import common as mavlink2

from arq_contracts.px4 import MavFrame, ModeFlag, PositionTargetIgnore, Px4Mode
from arq_contracts.types import ImuSample

from .. import geo, ned
from ..autopilot import Autopilot
from ..autopilot import qmath as qm
from ..autopilot.navigator import Phase
from ..gnss import GnssSample

M = mavlink2
NAN = float("nan")

#: SYS_STATUS: the sensors PX4's health report always has present (its fillOutComponent).
SENSORS_ALWAYS_PRESENT = (
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO | M.MAV_SYS_STATUS_SENSOR_3D_ACCEL | M.MAV_SYS_STATUS_SENSOR_3D_MAG
    | M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE | M.MAV_SYS_STATUS_SENSOR_BATTERY
)
#: Components PX4 reports healthy without ever setting them present (no failure reported).
SENSORS_HEALTH_ONLY = (
    M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION | M.MAV_SYS_STATUS_AHRS | M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
    | M.MAV_SYS_STATUS_SENSOR_DIFFERENTIAL_PRESSURE | M.MAV_SYS_STATUS_RECOVERY_SYSTEM
)
#: What the emulated battery reports: 4S at 16.0 V, 12.00 A, 90 % (constant: no discharge model).
BATTERY_V, BATTERY_CA, BATTERY_PCT = 16.0, 1200, 90
#: HIGHRES_IMU.fields_updated: all 13 fields (acc, gyro, mag, abs/diff pressure, altitude, temperature).
HIGHRES_ALL_FIELDS = (1 << 13) - 1
#: Earth's field in the world frame [G], NWU (~0.21 G north, 0.43 G down).
EARTH_FIELD_NWU_G = (0.21, 0.0, -0.43)
#: What AUTOPILOT_VERSION reports: PX4 v1.14.0, release build (major << 24 | minor << 16 | patch << 8 | type).
PX4_VERSION = (1 << 24) | (14 << 16) | (0 << 8) | 255
PX4_VERSION_UID = 0x4152510000000001  # "ARQ" + 1
_MANUAL_MODES = (Px4Mode.POSCTL, Px4Mode.ALTCTL, Px4Mode.MANUAL, Px4Mode.STABILIZED)


@dataclass
class VehicleView:
    """What the builders read: the autopilot, the latest IMU sample and GNSS fix (the World sets them),
    the global origin of the local frame (EKF2's), whether the vehicle has a GNSS receiver."""

    ap: Autopilot
    imu: ImuSample | None = None
    origin: geo.GlobalOrigin = geo.DEFAULT_ORIGIN
    gnss: GnssSample | None = None
    has_gnss: bool = False
    ping_seq: int = 0

    def home_alt_m(self) -> float | None:
        h = self.ap.commander.home_nwu_m
        return None if h is None else self.origin.alt_m + h[2]


Builder = Callable[[M.MAVLink, VehicleView, float], "M.MAVLink_message | None"]


def _ms(t_s: float) -> int:
    return int(t_s * 1000.0) & 0xFFFFFFFF


def heartbeat(mav: M.MAVLink, v: VehicleView, t_s: float) -> M.MAVLink_message:
    """Quadrotor, PX4, custom mode as PX4 packs it, base_mode flags as PX4 sets them for the mode."""
    c = v.ap.commander
    base = ModeFlag.CUSTOM_MODE_ENABLED
    if c.mode in _MANUAL_MODES:
        base |= ModeFlag.MANUAL_INPUT_ENABLED | ModeFlag.STABILIZE_ENABLED
        if c.mode == Px4Mode.POSCTL:
            base |= ModeFlag.GUIDED_ENABLED
    else:
        base |= ModeFlag.AUTO_ENABLED | ModeFlag.STABILIZE_ENABLED | ModeFlag.GUIDED_ENABLED
    if c.armed:
        base |= ModeFlag.SAFETY_ARMED
    status = M.MAV_STATE_CRITICAL if c.failsafe else (M.MAV_STATE_ACTIVE if c.armed else M.MAV_STATE_STANDBY)
    return mav.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, int(base), c.custom_mode, status)


def attitude(mav: M.MAVLink, v: VehicleView, t_s: float) -> M.MAVLink_message | None:
    e = v.ap.estimate
    if e is None:
        return None
    r, p, y = qm.euler_of(ned.q_ned_frd_from_nwu_flu(e.q_wxyz))
    w = ned.frd_from_flu(e.omega_flu_rad_s)
    return mav.attitude_encode(_ms(t_s), r, p, y, w[0], w[1], w[2])


def attitude_quaternion(mav: M.MAVLink, v: VehicleView, t_s: float) -> M.MAVLink_message | None:
    e = v.ap.estimate
    if e is None:
        return None
    q = ned.q_ned_frd_from_nwu_flu(e.q_wxyz)
    w = ned.frd_from_flu(e.omega_flu_rad_s)
    return mav.attitude_quaternion_encode(_ms(t_s), q[0], q[1], q[2], q[3], w[0], w[1], w[2], [0.0] * 4)


def highres_imu(mav: M.MAVLink, v: VehicleView, t_s: float) -> M.MAVLink_message | None:
    """Specific force and rates FRD, the Earth's field seen in the body frame, baro from the altitude."""
    imu, e = v.imu, v.ap.estimate
    if imu is None or e is None:
        return None
    a = ned.frd_from_flu(imu.accel_flu_m_s2)
    g = ned.frd_from_flu(imu.gyro_flu_rad_s)
    mag = ned.frd_from_flu(qm.qrotate_inv(e.q_wxyz, EARTH_FIELD_NWU_G))
    alt = e.pos_nwu_m[2]
    base = 1.0 - 2.25577e-5 * alt  # ISA barometric formula; it reaches 0 hPa at 44.3 km (then complex)
    pressure_hpa = 1013.25 * (base ** 5.25588 if not base < 0.0 else 0.0)
    return mav.highres_imu_encode(
        int(t_s * 1e6), a[0], a[1], a[2], g[0], g[1], g[2], mag[0], mag[1], mag[2],
        pressure_hpa, 0.0, alt, 25.0, HIGHRES_ALL_FIELDS,
    )


def local_position_ned(mav: M.MAVLink, v: VehicleView, t_s: float) -> M.MAVLink_message | None:
    e = v.ap.estimate
    if e is None:
        return None
    p = ned.ned_from_nwu(e.pos_nwu_m)
    vel = ned.ned_from_nwu(e.vel_nwu_m_s)
    return mav.local_position_ned_encode(_ms(t_s), p[0], p[1], p[2], vel[0], vel[1], vel[2])


def odometry(mav: M.MAVLink, v: VehicleView, t_s: float) -> M.MAVLink_message | None:
    """Frame LOCAL_NED, child BODY_FRD: position, q, velocity in body FRD (as PX4 sends it), rates."""
    e = v.ap.estimate
    if e is None:
        return None
    p = ned.ned_from_nwu(e.pos_nwu_m)
    q = ned.q_ned_frd_from_nwu_flu(e.q_wxyz)
    v_body = ned.frd_from_flu(qm.qrotate_inv(e.q_wxyz, e.vel_nwu_m_s))
    w = ned.frd_from_flu(e.omega_flu_rad_s)
    cov = [NAN] * 21
    return mav.odometry_encode(
        int(t_s * 1e6), MavFrame.LOCAL_NED, MavFrame.BODY_FRD, p[0], p[1], p[2], q,
        v_body[0], v_body[1], v_body[2], w[0], w[1], w[2], cov, cov, 0, M.MAV_ESTIMATOR_TYPE_AUTOPILOT, 100,
    )


def attitude_target(mav: M.MAVLink, v: VehicleView, t_s: float) -> M.MAVLink_message:
    ap = v.ap
    q = ned.q_ned_frd_from_nwu_flu(ap.q_sp)
    r = ned.frd_from_flu(ap.rate_sp)
    return mav.attitude_target_encode(_ms(t_s), 0, q, r[0], r[1], r[2], float(ap.thrust_sp_norm))


def position_target_local_ned(mav: M.MAVLink, v: VehicleView, t_s: float) -> M.MAVLink_message:
    """The trajectory setpoint being flown; type_mask marks the unset (NaN) fields, as PX4 does."""
    sp = v.ap.traj_sp
    p = ned.ned_from_nwu(sp.pos_nwu_m)
    vel = ned.ned_from_nwu(sp.vel_nwu_m_s)
    a = ned.ned_from_nwu(sp.acc_nwu_m_s2)
    tm = 0
    for k, x in enumerate(p + vel + a):  # bit k ignores field k of (x, y, z, vx, ..., afz)
        if not math.isfinite(x):
            tm |= 1 << k
    yaw = ned.heading_ned_from_nwu(sp.yaw_rad) if math.isfinite(sp.yaw_rad) else NAN
    if not math.isfinite(yaw):
        tm |= PositionTargetIgnore.YAW
    yaw_rate = ned.heading_ned_from_nwu(sp.yaw_rate_rad_s) if math.isfinite(sp.yaw_rate_rad_s) else NAN
    if not math.isfinite(yaw_rate):
        tm |= PositionTargetIgnore.YAW_RATE
    return mav.position_target_local_ned_encode(
        _ms(t_s), MavFrame.LOCAL_NED, int(tm), p[0], p[1], p[2], vel[0], vel[1], vel[2], a[0], a[1], a[2],
        yaw, yaw_rate,
    )


def _gnss_ok(v: VehicleView) -> bool:
    g = v.gnss
    return g is not None and g.fix_type >= 3


def sys_status(mav: M.MAVLink, v: VehicleView, t_s: float) -> M.MAVLink_message:
    """The sensor bits as PX4's SYS_STATUS stream fills them from its health report: present when the
    component exists, healthy unless it reports a failure, enabled when present or failing. GPS is
    present only while a fix is fused (never with motion capture alone), RC only with MANUAL_CONTROL
    input (missing RC is a warning, as on PX4 SITL), the local position estimate is XY_POSITION_CONTROL."""
    c = v.ap.commander
    est = v.ap.estimate
    est_ok = est is not None and est.valid
    present = SENSORS_ALWAYS_PRESENT | M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    health = SENSORS_ALWAYS_PRESENT | SENSORS_HEALTH_ONLY
    if est_ok:
        health |= M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL
    if v.has_gnss:
        if _gnss_ok(v):
            present |= M.MAV_SYS_STATUS_SENSOR_GPS
            health |= M.MAV_SYS_STATUS_SENSOR_GPS
    else:
        health |= M.MAV_SYS_STATUS_SENSOR_GPS  # not required: no failure to report
    m = v.ap.manual
    if m is not None and t_s - m.t_s <= v.ap.cfg.manual.loss_timeout_s:
        present |= M.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
        health |= M.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
    components = present | SENSORS_HEALTH_ONLY | M.MAV_SYS_STATUS_SENSOR_GPS | M.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
    enabled = present | (components & ~health)
    if est_ok and (c.landed or c.armed):
        health |= M.MAV_SYS_STATUS_PREARM_CHECK
    return mav.sys_status_encode(present, enabled, health, 250, int(BATTERY_V * 1000), BATTERY_CA, BATTERY_PCT,
                                 0, 0, 0, 0, 0, 0)


def extended_sys_state(mav: M.MAVLink, v: VehicleView, t_s: float) -> M.MAVLink_message:
    c = v.ap.commander
    phase = v.ap.navigator.phase if c.mode in (Px4Mode.MISSION, Px4Mode.RTL) else None
    if c.landed and not (c.armed and phase == Phase.TAKEOFF):
        ls = M.MAV_LANDED_STATE_ON_GROUND
    elif c.mode == Px4Mode.TAKEOFF or phase == Phase.TAKEOFF:
        ls = M.MAV_LANDED_STATE_TAKEOFF
    elif c.mode == Px4Mode.LAND or phase == Phase.LAND:
        ls = M.MAV_LANDED_STATE_LANDING
    else:
        ls = M.MAV_LANDED_STATE_IN_AIR
    return mav.extended_sys_state_encode(M.MAV_VTOL_STATE_UNDEFINED, ls)


def home_position(mav: M.MAVLink, v: VehicleView, t_s: float) -> M.MAVLink_message | None:
    h = v.ap.commander.home_nwu_m
    if h is None:
        return None
    p = ned.ned_from_nwu(h)
    lat, lon, alt = _global(v.origin, p)
    return mav.home_position_encode(_e7(lat), _e7(lon), _i32(alt * 1000.0), p[0], p[1], p[2], [1.0, 0.0, 0.0, 0.0],
                                    0.0, 0.0, 0.0, int(t_s * 1e6))


def _cm_s_i16(v_m_s: float) -> int:
    """A velocity [m/s] as the int16 cm/s of GLOBAL_POSITION_INT, saturated (a diverged estimate of
    more than 327 m/s must not stop the emulator; PX4's C conversion would not raise either)."""
    return max(-32768, min(32767, int(v_m_s * 100.0))) if math.isfinite(v_m_s) else 0


#: MAVLink's "unknown" for int32 positions (degE7, mm) where a message defines one (CAMERA_FOV_STATUS,
#: GLOBAL_POSITION_SENSOR: invalid="INT32_MAX"). GLOBAL_POSITION_INT and GPS_RAW_INT define none; a NaN
#: or inf estimate is sent as this (int() of it raised inside serve's step), finite values saturate below it.
INT32_UNKNOWN = 0x7FFFFFFF
#: MAVLink's "unknown" for GLOBAL_POSITION_INT.hdg and GPS_RAW_INT's eph, epv, vel, cog (invalid="UINT16_MAX").
UINT16_UNKNOWN = 0xFFFF


def _i32(x: float, to_int: Callable[[float], int] = round) -> int:
    """An int32 field from a scaled value: saturated, INT32_UNKNOWN when not finite."""
    return max(-0x80000000, min(INT32_UNKNOWN - 1, to_int(x))) if math.isfinite(x) else INT32_UNKNOWN


def _u16(x: float) -> int:
    """A uint16 field that defines UINT16_MAX as unknown: saturated below it, unknown when not finite."""
    return max(0, min(UINT16_UNKNOWN - 1, int(x))) if math.isfinite(x) else UINT16_UNKNOWN


def _e7(deg: float) -> int:
    return _i32(deg * 1e7)


def _cdeg_heading(yaw_ned_rad: float) -> int:
    """A heading as PX4 sends it: degrees(wrap_2pi(h)) * 100 (0..35999); UINT16_UNKNOWN if not finite."""
    if not math.isfinite(yaw_ned_rad):
        return UINT16_UNKNOWN
    return int(math.degrees(yaw_ned_rad % (2.0 * math.pi)) * 100.0) % 36000


def _global(origin: geo.GlobalOrigin, p_ned_m: Sequence[float]) -> tuple[float, float, float]:
    """geo.global_from_ned, with NaN lat/lon for a position that is not finite (reproject would return
    the origin for a NaN north and raise for an inf one)."""
    if math.isfinite(p_ned_m[0]) and math.isfinite(p_ned_m[1]):
        return geo.global_from_ned(origin, p_ned_m)
    return NAN, NAN, origin.alt_m - float(p_ned_m[2])


def global_position_int(mav: M.MAVLink, v: VehicleView, t_s: float) -> M.MAVLink_message | None:
    """The estimate in WGS84 about the origin (EKF2 publishes it once it has an origin), velocities NED
    [cm/s], altitude above home."""
    e = v.ap.estimate
    if e is None:
        return None
    p = ned.ned_from_nwu(e.pos_nwu_m)
    vel = ned.ned_from_nwu(e.vel_nwu_m_s)
    lat, lon, alt = _global(v.origin, p)
    home_alt = v.home_alt_m()
    rel = alt - (home_alt if home_alt is not None else 0.0)
    hdg = _cdeg_heading(ned.heading_ned_from_nwu(qm.yaw_of(e.q_wxyz)))
    return mav.global_position_int_encode(_ms(t_s), _e7(lat), _e7(lon), _i32(alt * 1000.0, int),
                                          _i32(rel * 1000.0, int), _cm_s_i16(vel[0]), _cm_s_i16(vel[1]),
                                          _cm_s_i16(vel[2]), hdg)


def gps_global_origin(mav: M.MAVLink, v: VehicleView, t_s: float) -> M.MAVLink_message:
    o = v.origin
    return mav.gps_global_origin_encode(_e7(o.lat_deg), _e7(o.lon_deg), int(round(o.alt_m * 1000.0)), 0)


def gps_raw_int(mav: M.MAVLink, v: VehicleView, t_s: float) -> M.MAVLink_message | None:
    """The GNSS receiver's latest fix (None without a receiver, as PX4 without sensor_gps). time_usec is
    the time since boot (PX4 SITL sends 0 without UTC, which leaves pymavlink's mavsummarize no order)."""
    g = v.gnss
    if g is None:
        return None
    lat, lon, alt = _global(v.origin, ned.ned_from_nwu(g.pos_nwu_m))
    vn, ve, _ = ned.ned_from_nwu(g.vel_nwu_m_s)
    speed = math.hypot(vn, ve)
    cog = 0 if speed == 0.0 else _cdeg_heading(math.atan2(ve, vn))  # NaN velocity: unknown
    alt_mm = _i32(alt * 1000.0)
    return mav.gps_raw_int_encode(int(g.t_s * 1e6), g.fix_type, _e7(lat), _e7(lon), alt_mm, _u16(g.hdop * 100),
                                  _u16(g.vdop * 100), _u16(speed * 100.0), cog, g.satellites, alt_mm,
                                  int(g.eph_m * 1000), int(g.epv_m * 1000), int(g.speed_acc_m_s * 1000), 0, 0)


def vfr_hud(mav: M.MAVLink, v: VehicleView, t_s: float) -> M.MAVLink_message | None:
    """PX4's VFR_HUD for a multicopter: no airspeed sensor (NaN), ground speed, heading [deg], throttle
    = thrust setpoint magnitude [%] when armed, AMSL altitude of the estimate, climb rate."""
    e = v.ap.estimate
    if e is None:
        return None
    vel = ned.ned_from_nwu(e.vel_nwu_m_s)
    yaw = ned.heading_ned_from_nwu(qm.yaw_of(e.q_wxyz))
    thrust = float(v.ap.thrust_sp_norm)
    # VFR_HUD defines no "unknown": a NaN heading or thrust is sent as 0, as PX4's float-to-int cast on
    # a Pixhawk's ARM core gives (int() raised inside serve's step)
    heading = int(math.degrees(yaw % (2.0 * math.pi))) % 360 if math.isfinite(yaw) else 0
    throttle = min(0xFFFF, int(100.0 * abs(thrust))) if v.ap.commander.armed and math.isfinite(thrust) else 0
    alt = v.origin.alt_m + float(e.pos_nwu_m[2])
    return mav.vfr_hud_encode(NAN, math.hypot(vel[0], vel[1]), heading, throttle, alt, -vel[2])


def battery_status(mav: M.MAVLink, v: VehicleView, t_s: float) -> M.MAVLink_message:
    """PX4's BATTERY_STATUS without cell voltages: the pack voltage in the first cell, the rest unknown."""
    voltages = [int(BATTERY_V * 1000)] + [0xFFFF] * 9
    return mav.battery_status_encode(0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 0x7FFF, voltages,
                                     BATTERY_CA, -1, -1, BATTERY_PCT, 0, M.MAV_BATTERY_CHARGE_STATE_OK, [0] * 4, 0, 0)


def ping(mav: M.MAVLink, v: VehicleView, t_s: float) -> M.MAVLink_message:
    """PX4's PING stream: a request to every system (target 0/0), sequence counting up."""
    v.ping_seq = (v.ping_seq + 1) & 0xFFFFFFFF
    return mav.ping_encode(int(t_s * 1e6), v.ping_seq, 0, 0)


#: AUTOPILOT_VERSION.capabilities: PX4 SITL's, less MAVLink FTP and flight termination (not emulated).
CAPABILITIES = (
    M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT | M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
    | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE | M.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET
    | M.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED | M.MAV_PROTOCOL_CAPABILITY_MAVLINK2
    | M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE | M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY
)


def autopilot_version(mav: M.MAVLink, v: VehicleView, t_s: float) -> M.MAVLink_message:
    caps = CAPABILITIES
    return mav.autopilot_version_encode(caps, PX4_VERSION, PX4_VERSION, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0,
                                        PX4_VERSION_UID)


#: Messages a link can stream (SET_MESSAGE_INTERVAL) at the rates of streams.PROFILES.
STREAMABLE: dict[int, Builder] = {
    M.MAVLINK_MSG_ID_ATTITUDE: attitude,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: attitude_quaternion,
    M.MAVLINK_MSG_ID_HIGHRES_IMU: highres_imu,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: local_position_ned,
    M.MAVLINK_MSG_ID_ODOMETRY: odometry,
    M.MAVLINK_MSG_ID_ATTITUDE_TARGET: attitude_target,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: position_target_local_ned,
    M.MAVLINK_MSG_ID_SYS_STATUS: sys_status,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: extended_sys_state,
    M.MAVLINK_MSG_ID_HOME_POSITION: home_position,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: global_position_int,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: gps_raw_int,
    M.MAVLINK_MSG_ID_GPS_GLOBAL_ORIGIN: gps_global_origin,
    M.MAVLINK_MSG_ID_VFR_HUD: vfr_hud,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: battery_status,
    M.MAVLINK_MSG_ID_PING: ping,
}
#: Messages a client can ask for once (MAV_CMD_REQUEST_MESSAGE): the streams, the heartbeat, the version.
REQUESTABLE: dict[int, Builder] = {
    **STREAMABLE,
    M.MAVLINK_MSG_ID_HEARTBEAT: heartbeat,
    M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: autopilot_version,
}
