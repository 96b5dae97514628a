"""Our world <-> PX4's simulator_mavlink messages, as pure functions (no sockets, no clock).

PX4 reads (src/modules/simulation/simulator_mavlink/SimulatorMavlink.cpp):
- HIL_SENSOR: body FRD; m/s^2, rad/s, gauss, hPa, degC, m. `fields_updated` counts a group only when
  all its bits are set: accel 0x7, gyro 0x38, mag 0x1C0, baro 0x1A00 (abs_pressure bit 9,
  pressure_alt bit 11, temperature bit 12). `id` 0 is the primary IMU; its `time_usec` sets PX4's clock.
  PX4 scales IMU 0 into a FIFO of +-16 g / +-2000 deg/s (our IMU model clips at the same ranges).
- ODOMETRY: pose in `frame_id` (LOCAL_NED here), velocity in `child_frame_id` (LOCAL_NED here),
  q body FRD -> NED; `estimator_type` VISION or VIO reaches EKF2 (MOCAP goes to a topic EKF2 ignores).
  The variances are diagonal entries 0, 6, 11 (x, y, z) and 15, 18, 20 (roll, pitch, yaw).
  PX4 stamps it with its clock at arrival (not `time_usec`): latency is when we send it.
- HIL_GPS (optional): lat/lon 1e7 deg, alt mm, eph/epv cm, velocities cm/s, cog cdeg.
- HIL_STATE_QUATERNION: only PX4's ground-truth topics (never an estimator input).
- HIL_ACTUATOR_CONTROLS (PX4 -> us): controls[0..3] the motors in 0..1 (zeros while disarmed),
  `mode` bit 128 armed, `flags` bit 0 lockstep.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass
from typing import Sequence

from pymavlink.dialects.v20 import common as mavlink2

from arq_contracts.quat import qrotate_inv
from arq_contracts.types import GRAVITY_M_S2

from ..ned import frd_from_flu, ned_from_nwu, q_ned_frd_from_nwu_flu

M = mavlink2
NAN = float("nan")

# HIL_SENSOR fields_updated groups (HIL_SENSOR_UPDATED_FLAGS bits)
ACCEL_BITS = M.HIL_SENSOR_UPDATED_XACC | M.HIL_SENSOR_UPDATED_YACC | M.HIL_SENSOR_UPDATED_ZACC  # 0x7
GYRO_BITS = M.HIL_SENSOR_UPDATED_XGYRO | M.HIL_SENSOR_UPDATED_YGYRO | M.HIL_SENSOR_UPDATED_ZGYRO  # 0x38
MAG_BITS = M.HIL_SENSOR_UPDATED_XMAG | M.HIL_SENSOR_UPDATED_YMAG | M.HIL_SENSOR_UPDATED_ZMAG  # 0x1C0
BARO_BITS = (M.HIL_SENSOR_UPDATED_ABS_PRESSURE | M.HIL_SENSOR_UPDATED_PRESSURE_ALT
             | M.HIL_SENSOR_UPDATED_TEMPERATURE)  # 0x1A00
ARMED_FLAG = M.MAV_MODE_FLAG_SAFETY_ARMED  # 128 in HIL_ACTUATOR_CONTROLS.mode
LOCKSTEP_FLAG = 1  # HIL_ACTUATOR_CONTROLS.flags bit 0

# PX4 converts IMU 0 to int16 FIFO counts (accel g/2048 per count, gyro 2000/32768 deg/s per count):
# a value past +-32767 counts wraps around in its float -> int16 conversion (an impact then reads as
# the opposite acceleration), so the HIL boundary clips to what a real 16 g / 2000 deg/s IMU can say.
PX4_G = 9.80665
ACCEL_LIMIT_M_S2 = 32767.0 * PX4_G / 2048.0 * (1.0 - 1e-6)
GYRO_LIMIT_RAD_S = 32767.0 * math.radians(2000.0 / 32768.0) * (1.0 - 1e-6)

EARTH_RADIUS_M = 6_371_000.0
# PX4's standard atmosphere (lib/atmosphere: getAltitudeFromPressure), so its baro altitude is ours
_T1_K = 15.0 + 273.15
_LAPSE_K_M = -6.5 / 1000.0
_R_J_KG_K = 287.05
_G0 = 9.80665
_P1_HPA = 1013.25


@dataclass(frozen=True)
class Site:
    """Where the simulated lab is: PX4 SITL's default home, and an Earth field with declination 0
    (mocap north is magnetic north, so a magnetometer never contradicts the mocap yaw)."""

    lat_deg: float = 47.397742
    lon_deg: float = 8.545594
    alt_amsl_m: float = 488.0
    mag_strength_gauss: float = 0.48
    mag_inclination_deg: float = 63.0

    @property
    def mag_ned_gauss(self) -> tuple[float, float, float]:
        inc = math.radians(self.mag_inclination_deg)
        return (self.mag_strength_gauss * math.cos(inc), 0.0, self.mag_strength_gauss * math.sin(inc))


@dataclass(frozen=True)
class Baro:
    abs_pressure_hPa: float
    pressure_alt_m: float
    temperature_degC: float


def mag_body_frd_gauss(q_nwu_flu: Sequence[float], site: Site = Site()) -> tuple[float, float, float]:
    """The Earth field as a body-fixed magnetometer sees it, FRD [gauss]."""
    return qrotate_inv(q_ned_frd_from_nwu_flu(q_nwu_flu), site.mag_ned_gauss)


def baro_at(height_m: float, site: Site = Site()) -> Baro:
    """Static pressure and temperature at `height_m` above the lab floor (PX4's standard atmosphere)."""
    alt = site.alt_amsl_m + float(height_m)
    p = _P1_HPA * ((alt * _LAPSE_K_M + _T1_K) / _T1_K) ** (-_G0 / (_LAPSE_K_M * _R_J_KG_K))
    return Baro(p, alt, _T1_K + _LAPSE_K_M * alt - 273.15)


def _hil_sensor_fields(time_us: int, accel_flu_m_s2: Sequence[float], gyro_flu_rad_s: Sequence[float],
                       mag_frd_gauss: Sequence[float] | None, baro: Baro | None, imu_id: int) -> tuple:
    """HIL_SENSOR's fields in pymavlink's constructor order (the same as its wire order)."""
    al, gl = ACCEL_LIMIT_M_S2, GYRO_LIMIT_RAD_S
    a = tuple(min(al, max(-al, c)) for c in frd_from_flu(accel_flu_m_s2))
    g = tuple(min(gl, max(-gl, c)) for c in frd_from_flu(gyro_flu_rad_s))
    bits = ACCEL_BITS | GYRO_BITS
    mx = my = mz = 0.0
    if mag_frd_gauss is not None:
        mx, my, mz = (float(c) for c in mag_frd_gauss)
        bits |= MAG_BITS
    p = alt = temp = 0.0
    if baro is not None:
        p, alt, temp = baro.abs_pressure_hPa, baro.pressure_alt_m, baro.temperature_degC
        bits |= BARO_BITS
    return (int(time_us), a[0], a[1], a[2], g[0], g[1], g[2], mx, my, mz, p, 0.0, alt, temp, bits, imu_id)


def hil_sensor(time_us: int, accel_flu_m_s2: Sequence[float], gyro_flu_rad_s: Sequence[float],
               mag_frd_gauss: Sequence[float] | None = None, baro: Baro | None = None,
               imu_id: int = 0) -> mavlink2.MAVLink_hil_sensor_message:
    """HIL_SENSOR with the IMU always and the magnetometer / barometer when given (their bits set).
    The IMU is clipped to PX4's +-16 g / +-2000 deg/s FIFO (ACCEL_LIMIT_M_S2, GYRO_LIMIT_RAD_S)."""
    return M.MAVLink_hil_sensor_message(*_hil_sensor_fields(time_us, accel_flu_m_s2, gyro_flu_rad_s,
                                                            mag_frd_gauss, baro, imu_id))


@dataclass(frozen=True)
class Payload:
    """A message as its packed payload, framed by the link (`frame_v2`): the per-step fast path
    that skips pymavlink's message objects (tests check the bytes against pymavlink's)."""

    msg_id: int
    crc_extra: int
    payload: bytes


_HIL_SENSOR = M.MAVLink_hil_sensor_message
assert _HIL_SENSOR.ordered_fieldnames == _HIL_SENSOR.fieldnames  # packed in constructor order below


def hil_sensor_payload(time_us: int, accel_flu_m_s2: Sequence[float], gyro_flu_rad_s: Sequence[float],
                       mag_frd_gauss: Sequence[float] | None = None, baro: Baro | None = None,
                       imu_id: int = 0) -> Payload:
    """`hil_sensor`'s message as a Payload (the same fields, packed with pymavlink's own struct)."""
    return Payload(M.MAVLINK_MSG_ID_HIL_SENSOR, _HIL_SENSOR.crc_extra, _HIL_SENSOR.unpacker.pack(
        *_hil_sensor_fields(time_us, accel_flu_m_s2, gyro_flu_rad_s, mag_frd_gauss, baro, imu_id)))


_V2_HEADER = struct.Struct("<BBBBBBBHB")
_CRC = struct.Struct("<H")


def frame_v2(p: Payload, seq: int, src_system: int, src_component: int) -> bytes:
    """An unsigned MAVLink 2 frame as pymavlink's MAVLink_message._pack builds it (trailing zero
    bytes of the payload cut, X.25 CRC over header, payload and the message's crc_extra)."""
    payload = p.payload
    n = len(payload)
    while n > 1 and payload[n - 1] == 0:
        n -= 1
    buf = _V2_HEADER.pack(0xFD, n, 0, 0, seq, src_system, src_component, p.msg_id & 0xFFFF, p.msg_id >> 16) + payload[:n]
    crc = M.x25crc(buf[1:])
    crc.accumulate(bytes((p.crc_extra,)))
    return buf + _CRC.pack(crc.crc)


_ACT = M.MAVLink_hil_actuator_controls_message
_ACT_ID = M.MAVLINK_MSG_ID_HIL_ACTUATOR_CONTROLS
_ACT_LEN = _ACT.unpacker.size
assert _ACT.ordered_fieldnames == ["time_usec", "flags", "controls", "mode"]


def take_frames(buf: bytearray) -> list[tuple[int, bytes]]:
    """(msg_id, frame) of each complete MAVLink 1/2 frame at the front of `buf`, removed from it;
    bytes that start no frame are dropped, an incomplete last frame stays for the next call.
    CRCs are not checked here (`actuator_command_from_frame` checks its own)."""
    out = []
    i, n = 0, len(buf)
    while i < n:
        stx = buf[i]
        if stx == 0xFD:
            if i + 10 > n:
                break
            end = i + 12 + buf[i + 1] + (13 if buf[i + 2] & 0x01 else 0)
            msg_id = buf[i + 7] | buf[i + 8] << 8 | buf[i + 9] << 16
        elif stx == 0xFE:
            if i + 6 > n:
                break
            end = i + 8 + buf[i + 1]
            msg_id = buf[i + 5]
        else:
            i += 1
            continue
        if end > n:
            break
        out.append((msg_id, bytes(buf[i:end])))
        i = end
    del buf[:i]
    return out


def actuator_command_from_frame(frame: bytes, n_motors: int = 4) -> ActuatorCommand | None:
    """`actuator_command` of a MAVLink 2 HIL_ACTUATOR_CONTROLS frame without pymavlink's parser;
    None if it is not one or its CRC is wrong (pymavlink would drop it as BAD_DATA)."""
    if len(frame) < 12 or frame[0] != 0xFD or frame[2] & ~0x01:
        return None
    ln = frame[1]
    if (frame[7] | frame[8] << 8 | frame[9] << 16) != _ACT_ID or ln > _ACT_LEN:
        return None
    crc = M.x25crc(frame[1:10 + ln])
    crc.accumulate(bytes((_ACT.crc_extra,)))
    if _CRC.unpack_from(frame, 10 + ln)[0] != crc.crc:
        return None
    v = _ACT.unpacker.unpack(frame[10:10 + ln].ljust(_ACT_LEN, b"\0"))  # trailing zeros were cut on the wire
    return _command(v[0], v[2:2 + n_motors], v[18], v[1])


def odometry(time_us: int, pos_nwu_m: Sequence[float], q_nwu_flu: Sequence[float],
             vel_nwu_m_s: Sequence[float] | None, pos_std_m: float, att_std_rad: float,
             vel_std_m_s: float, reset_counter: int = 0) -> mavlink2.MAVLink_odometry_message:
    """Motion capture as ODOMETRY (VISION): pose in LOCAL_NED, velocity in LOCAL_NED (or unset)."""
    p = ned_from_nwu(pos_nwu_m)
    q = q_ned_frd_from_nwu_flu(q_nwu_flu)
    v = ned_from_nwu(vel_nwu_m_s) if vel_nwu_m_s is not None else (NAN, NAN, NAN)
    pose_cov = [0.0] * 21
    for i in (0, 6, 11):
        pose_cov[i] = pos_std_m * pos_std_m
    for i in (15, 18, 20):
        pose_cov[i] = att_std_rad * att_std_rad
    vel_cov = [0.0] * 21
    for i in (0, 6, 11):
        vel_cov[i] = vel_std_m_s * vel_std_m_s if vel_nwu_m_s is not None else NAN
    return M.MAVLink_odometry_message(int(time_us), M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_NED,
                                      p[0], p[1], p[2], list(q), v[0], v[1], v[2], NAN, NAN, NAN,
                                      pose_cov, vel_cov, reset_counter, M.MAV_ESTIMATOR_TYPE_VISION, 100)


def lat_lon_of(pos_nwu_m: Sequence[float], site: Site = Site()) -> tuple[float, float, float]:
    """(lat deg, lon deg, alt AMSL m) of a lab position (flat Earth around the site: < 1 mm over 100 m)."""
    n, e, d = ned_from_nwu(pos_nwu_m)
    lat = site.lat_deg + math.degrees(n / EARTH_RADIUS_M)
    lon = site.lon_deg + math.degrees(e / (EARTH_RADIUS_M * math.cos(math.radians(site.lat_deg))))
    return lat, lon, site.alt_amsl_m - d


def hil_gps(time_us: int, pos_nwu_m: Sequence[float], vel_nwu_m_s: Sequence[float], site: Site = Site(),
            eph_m: float = 0.3, epv_m: float = 0.4, satellites: int = 16) -> mavlink2.MAVLink_hil_gps_message:
    """A 3D fix at the true position and velocity (noise is the caller's)."""
    lat, lon, alt = lat_lon_of(pos_nwu_m, site)
    vn, ve, vd = ned_from_nwu(vel_nwu_m_s)
    speed = math.hypot(vn, ve)
    cog = round(math.degrees(math.atan2(ve, vn)) % 360.0 * 100.0) % 36000 if speed > 0.1 else 65535
    return M.MAVLink_hil_gps_message(int(time_us), 3, round(lat * 1e7), round(lon * 1e7), round(alt * 1000.0),
                                     round(eph_m * 100), round(epv_m * 100), min(65534, round(speed * 100)),
                                     round(vn * 100), round(ve * 100), round(vd * 100), cog, satellites)


def hil_state_quaternion(time_us: int, pos_nwu_m: Sequence[float], vel_nwu_m_s: Sequence[float],
                         q_nwu_flu: Sequence[float], omega_flu_rad_s: Sequence[float], accel_nwu_m_s2: Sequence[float],
                         site: Site = Site()) -> mavlink2.MAVLink_hil_state_quaternion_message:
    """Ground truth for PX4's log (vehicle_*_groundtruth topics)."""
    lat, lon, alt = lat_lon_of(pos_nwu_m, site)
    q = q_ned_frd_from_nwu_flu(q_nwu_flu)
    w = frd_from_flu(omega_flu_rad_s)
    v = ned_from_nwu(vel_nwu_m_s)
    f_world = (float(accel_nwu_m_s2[0]), float(accel_nwu_m_s2[1]), float(accel_nwu_m_s2[2]) + GRAVITY_M_S2)
    f_body = frd_from_flu(qrotate_inv(q_nwu_flu, f_world))
    mg = [max(-32768, min(32767, round(c / GRAVITY_M_S2 * 1000.0))) for c in f_body]
    clip16 = lambda x: max(-32768, min(32767, round(x)))  # noqa: E731 - the int16 fields
    return M.MAVLink_hil_state_quaternion_message(
        int(time_us), list(q), w[0], w[1], w[2], round(lat * 1e7), round(lon * 1e7), round(alt * 1000.0),
        clip16(v[0] * 100), clip16(v[1] * 100), clip16(v[2] * 100), 0, 0, mg[0], mg[1], mg[2])


@dataclass(frozen=True)
class ActuatorCommand:
    """What PX4 asked of the motors in one HIL_ACTUATOR_CONTROLS."""

    time_us: int
    motors_norm: tuple[float, ...]  # controls[0..n-1], NaN -> 0, clipped to 0..1
    armed: bool
    lockstep: bool


def actuator_command(msg: mavlink2.MAVLink_hil_actuator_controls_message, n_motors: int = 4) -> ActuatorCommand:
    """Decode a HIL_ACTUATOR_CONTROLS message (pymavlink object)."""
    return _command(msg.time_usec, list(msg.controls)[:n_motors], msg.mode, msg.flags)


def _command(time_usec, controls, mode, flags) -> ActuatorCommand:
    u = []
    for c in controls:
        c = float(c)
        u.append(0.0 if not math.isfinite(c) else min(1.0, max(0.0, c)))
    return ActuatorCommand(int(time_usec), tuple(u), bool(int(mode) & ARMED_FLAG), bool(int(flags) & LOCKSTEP_FLAG))


def motor_thrusts_N(cmd: ActuatorCommand, max_thrust_per_motor_N: float) -> list[float]:
    """Normalized motor commands -> thrust [N] per rotor: linear, as THR_MDL_FAC = 0 tells PX4
    (sim_bridge.autopilot.airframe's thrust model). PX4 motor i is our arm i+1 (px4_params)."""
    return [u * float(max_thrust_per_motor_N) for u in cmd.motors_norm]
