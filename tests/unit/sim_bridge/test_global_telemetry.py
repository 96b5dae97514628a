"""The emulated PX4's global messages and health bits with known vectors (lat/lon from pyproj's aeqd on
PX4's sphere, computed outside the project), its capabilities and its parameter encoding, as PX4 sends
them (mavlink streams/*.hpp, SYS_STATUS.hpp's fillOutComponent, mavlink_parameters.cpp)."""
import math
import struct

import pytest
from pymavlink.dialects.v20 import common as M

from arq_contracts.px4 import ParamError
from arq_contracts.types import ImuSample
from sim_bridge import geo
from sim_bridge.autopilot import Airframe, Autopilot, Estimate
from sim_bridge.gnss import GnssSample
from sim_bridge.mavlink_server import Px4Endpoint, parameters, telemetry

AF = Airframe(mass_kg=1.4, inertia_diag_kg_m2=(0.012, 0.013, 0.022), arm_length_m=0.19, c_tau_m=0.016,
              max_thrust_per_motor_N=6.0)
CLI = M.MAVLink(None, 255, 190)
YAW_WEST = (math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4))  # nose west: PX4 heading 270 deg


def vehicle(pos=(10.0, 5.0, 2.0), vel=(1.0, 2.0, -0.5), q=YAW_WEST, gnss=False, origin=geo.DEFAULT_ORIGIN):
    ap = Autopilot(AF)
    ap.update(0.0, Estimate(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0), (0.0, 0.0, 0.0), True))
    ap.update(0.01, Estimate(0.01, pos, vel, (0.0, 0.0, 0.0), q, (0.0, 0.0, 0.0), True))  # home stays at the first
    ep = Px4Endpoint(ap, links={"companion": "onboard"}, has_gnss=gnss, origin=origin)
    ep.update_sensors(ImuSample(0.01, (0.0, 0.0, 9.81), (0.0, 0.0, 0.0)))
    return ap, ep


def build(ep, builder):
    return builder(CLI, ep.vehicle, 0.01)


def test_global_position_int_from_the_estimate_and_the_origin():
    ap, ep = vehicle()  # 10 m north, 5 m west, 2 m up, moving 1 north, 2 west, 0.5 down
    m = build(ep, telemetry.global_position_int)
    assert (m.lat, m.lon) == (473978319, 85455276)  # pyproj: NED (10, -5) about PX4 SITL's home
    assert (m.alt, m.relative_alt) == (490000, 2000)  # 488 m + 2 m, 2 m above home (at the origin, on the floor)
    assert (m.vx, m.vy, m.vz) == (100, -200, 50)  # cm/s NED
    assert m.hdg == 27000  # facing west
    # another origin moves lat/lon and altitude only
    _, ep2 = vehicle(origin=geo.GlobalOrigin(0.0, 0.0, 0.0))
    m2 = build(ep2, telemetry.global_position_int)
    assert m2.lat == round(math.degrees(10.0 / geo.EARTH_RADIUS_M) * 1e7) and m2.lon == round(math.degrees(-5.0 / geo.EARTH_RADIUS_M) * 1e7)
    assert m2.alt == 2000


def test_global_position_int_saturates_a_diverged_velocity():
    # int16 cm/s holds +-327 m/s; a diverged estimate beyond that is sent saturated and packs (it raised
    # struct.error inside serve's step and killed the emulator mid-flight)
    _, ep = vehicle(vel=(400.0, 1000.0, 5.0))  # NWU: 1000 m/s west is -1000 east
    m = build(ep, telemetry.global_position_int)
    assert (m.vx, m.vy, m.vz) == (32767, -32768, -500)
    assert len(m.pack(M.MAVLink(None, 1, 1))) > 0


INT32_MAX, UINT16_MAX = 2**31 - 1, 2**16 - 1  # MAVLink's "unknown" (GLOBAL_POSITION_INT.hdg defines UINT16_MAX)
NAN, INF = math.nan, math.inf


def diverged(ap, pos=(10.0, 5.0, 2.0), q=YAW_WEST):
    ap.estimate = Estimate(0.01, pos, (1.0, 2.0, -0.5), (0.0, 0.0, 0.0), q, (0.0, 0.0, 0.0), True)


@pytest.mark.parametrize("bad", [NAN, INF, -INF])
def test_global_position_int_sends_unknown_for_a_non_finite_estimate(bad):
    # a NaN or inf estimate raised in int()/round() (ValueError, OverflowError) or in the projection
    # (math.sin(inf)) inside serve's step and killed the emulator mid-flight, as the velocity did
    ap, ep = vehicle()
    pack = M.MAVLink(None, 1, 1)
    diverged(ap, pos=(bad, 5.0, 2.0))  # position: lat/lon (and not the origin's for NaN), altitude kept
    m = build(ep, telemetry.global_position_int)
    assert (m.lat, m.lon, m.alt, m.relative_alt, m.hdg) == (INT32_MAX, INT32_MAX, 490000, 2000, 27000)
    assert len(m.pack(pack)) > 0
    diverged(ap, pos=(10.0, 5.0, bad))  # altitude: AMSL and above home
    m = build(ep, telemetry.global_position_int)
    assert (m.lat, m.lon, m.alt, m.relative_alt) == (473978319, 85455276, INT32_MAX, INT32_MAX)
    assert len(m.pack(pack)) > 0
    diverged(ap, q=(NAN, 0.0, 0.0, NAN))  # heading: MAVLink's unknown, the rest as before
    m = build(ep, telemetry.global_position_int)
    assert (m.lat, m.lon, m.alt, m.hdg) == (473978319, 85455276, 490000, UINT16_MAX)
    assert len(m.pack(pack)) > 0


def test_global_position_int_saturates_a_far_altitude():
    ap, ep = vehicle()
    diverged(ap, pos=(10.0, 5.0, 1e12))  # 1e15 mm: beyond int32, saturated below "unknown"
    m = build(ep, telemetry.global_position_int)
    assert (m.alt, m.relative_alt) == (INT32_MAX - 1, INT32_MAX - 1)
    assert len(m.pack(M.MAVLink(None, 1, 1))) > 0


@pytest.mark.parametrize("bad", [NAN, INF])
def test_gps_raw_int_sends_unknown_for_a_non_finite_fix(bad):
    _, ep = vehicle(gnss=True)
    ep.update_gnss(GnssSample(0.01, (bad, -2.0, bad), (bad, -4.0, 0.0), 3, 10, 0.42, 0.5, 0.05, 0.7, 1.1))
    g = build(ep, telemetry.gps_raw_int)
    assert (g.lat, g.lon, g.alt, g.alt_ellipsoid) == (INT32_MAX,) * 4
    assert g.vel == UINT16_MAX and g.cog == (UINT16_MAX if math.isnan(bad) else 0)  # inf north: still a course
    assert (g.eph, g.epv) == (70, 110)
    assert len(g.pack(M.MAVLink(None, 1, 1))) > 0
    ep.update_gnss(GnssSample(0.01, (0.0, 0.0, 0.0), (0.0, -1000.0, 0.0), 3, 10, 0.42, 0.5, 0.05, 0.7, 1.1))
    assert (build(ep, telemetry.gps_raw_int).vel, build(ep, telemetry.gps_raw_int).cog) == (UINT16_MAX - 1, 9000)


@pytest.mark.parametrize("bad", [NAN, INF, -INF, 1e5, -1e5])
def test_every_stream_survives_a_diverged_estimate(bad):
    # what serve sends each step, armed: no builder may raise on a diverged estimate or thrust (VFR_HUD's
    # heading and throttle raised in int(); HIGHRES_IMU's pressure went complex above 44.3 km)
    ap, ep = vehicle(gnss=True)
    ep.update_gnss(GnssSample(0.01, (bad, bad, bad), (bad, bad, bad), 3, 10, 0.42, 0.5, 0.05, 0.7, 1.1))
    diverged(ap, pos=(bad, bad, bad), q=(bad, 0.0, 0.0, bad))
    ap.commander.armed, ap.thrust_sp_norm, ap.commander.home_nwu_m = True, bad, (bad, bad, bad)
    pack = M.MAVLink(None, 1, 1)
    for mid, builder in telemetry.STREAMABLE.items():
        m = build(ep, builder)
        assert m is None or len(m.pack(pack)) > 0, mid


def test_home_position_and_origin_carry_lat_lon_alt():
    ap, ep = vehicle()
    h = build(ep, telemetry.home_position)
    assert (h.latitude, h.longitude, h.altitude) == (473977420, 85455940, 488000)
    assert (h.x, h.y, h.z) == (0.0, 0.0, 0.0)
    o = build(ep, telemetry.gps_global_origin)
    assert (o.latitude, o.longitude, o.altitude) == (473977420, 85455940, 488000)


def test_gps_raw_int_only_with_a_receiver():
    ap, ep = vehicle()
    assert build(ep, telemetry.gps_raw_int) is None  # PX4 without sensor_gps sends none
    ap, ep = vehicle(gnss=True)
    ep.update_gnss(GnssSample(0.01, (-3.0, -2.0, 1.0), (3.0, -4.0, 0.0), 3, 10, 0.42, 0.5, 0.05, 0.7, 1.1))
    g = build(ep, telemetry.gps_raw_int)
    assert (g.lat, g.lon, g.alt) == (473977150, 85456206, 489000)  # pyproj: NED (-3, 2)
    assert (g.fix_type, g.satellites_visible, g.eph, g.epv) == (3, 10, 70, 110)
    assert g.vel == 500 and g.cog == 5313  # 5 m/s towards 53.13 deg (north 3, east 4)
    assert (g.h_acc, g.v_acc) == (420, 500) and g.time_usec == 10000


def test_vfr_hud_battery_and_ping():
    ap, ep = vehicle()
    v = build(ep, telemetry.vfr_hud)
    assert math.isnan(v.airspeed) and v.groundspeed == pytest.approx(math.hypot(1, 2))
    assert (v.heading, v.throttle, v.alt, v.climb) == (270, 0, pytest.approx(490.0), pytest.approx(-0.5))
    b = build(ep, telemetry.battery_status)
    assert b.voltages[0] == 16000 and b.voltages[1] == 0xFFFF and b.battery_remaining == 90
    ep.receive(0.02, CLI.ping_encode(123456, 7, 0, 0).pack(CLI), "companion")
    replies = [m for _, d in ep.poll(0.02) for m in CLI.parse_buffer(d) or [] if m.get_type() == "PING"]
    mine = [m for m in replies if m.target_system == 255]
    assert [(m.time_usec, m.seq, m.target_component) for m in mine] == [(123456, 7, 190)]


def _bits(m, bit):
    return tuple(bool(getattr(m, f"onboard_control_sensors_{f}") & bit) for f in ("present", "enabled", "health"))


def test_sys_status_bits_as_px4_sets_them():
    ap, ep = vehicle()
    s = build(ep, telemetry.sys_status)
    gps, xy, rc = M.MAV_SYS_STATUS_SENSOR_GPS, M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL, M.MAV_SYS_STATUS_SENSOR_RC_RECEIVER
    assert _bits(s, gps) == (False, False, True)  # motion capture only: no GPS, so MAVSDK's global position is not ok
    assert _bits(s, xy) == (True, True, True)  # the local position estimate
    assert _bits(s, rc) == (False, True, False)  # no RC: a warning, as PX4 SITL reports it
    assert _bits(s, M.MAV_SYS_STATUS_SENSOR_VISION_POSITION) == (False, False, False)  # PX4 never sets it
    assert _bits(s, M.MAV_SYS_STATUS_AHRS) == (False, False, True)
    assert not s.onboard_control_sensors_health & M.MAV_SYS_STATUS_PREARM_CHECK  # disarmed in the air: cannot arm
    ap, ep = vehicle(gnss=True)
    assert _bits(build(ep, telemetry.sys_status), gps) == (False, True, False)  # a receiver without a fix yet
    ep.update_gnss(GnssSample(0.01, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 3, 10, 0.4, 0.5, 0.05, 0.7, 1.1))
    assert _bits(build(ep, telemetry.sys_status), gps) == (True, True, True)  # MAVSDK: is_global_position_ok


def test_capabilities_as_px4_sitl_less_what_is_not_emulated():
    ap, ep = vehicle()
    caps = build(ep, telemetry.autopilot_version).capabilities
    for c in (M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE, M.MAV_PROTOCOL_CAPABILITY_MISSION_INT,
              M.MAV_PROTOCOL_CAPABILITY_MISSION_FLOAT, M.MAV_PROTOCOL_CAPABILITY_MISSION_FENCE,
              M.MAV_PROTOCOL_CAPABILITY_MISSION_RALLY, M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
              M.MAV_PROTOCOL_CAPABILITY_MAVLINK2):
        assert caps & c, c
    assert not caps & M.MAV_PROTOCOL_CAPABILITY_FTP and not caps & M.MAV_PROTOCOL_CAPABILITY_FLIGHT_TERMINATION


def _send(ep, msg):
    ep.receive(0.02, msg.pack(CLI), "companion")
    return [m for _, d in ep.poll(0.02) for m in CLI.parse_buffer(d) or [] if m.get_type() in ("PARAM_VALUE", "PARAM_ERROR")]


def test_integer_parameters_travel_bytewise_both_ways():
    ap, ep = vehicle()
    as_float = struct.unpack("<f", struct.pack("<i", 30))[0]  # what MAVProxy / MAVSDK / QGC put on the wire for 30
    (pv,) = _send(ep, CLI.param_set_encode(1, 1, b"RTL_CONE_ANG", as_float, M.MAV_PARAM_TYPE_INT32))
    assert ap.navigator.cfg.rtl_cone_deg == 30.0
    assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 30 and pv.param_type == M.MAV_PARAM_TYPE_INT32
    (pv,) = _send(ep, CLI.param_request_read_encode(1, 1, b"SYS_AUTOSTART", -1))
    assert struct.unpack("<i", struct.pack("<f", pv.param_value))[0] == 4001
    (pv,) = _send(ep, CLI.param_set_encode(1, 1, b"MPC_XY_CRUISE", 3.0, M.MAV_PARAM_TYPE_REAL32))
    assert pv.param_value == 3.0 and ap.navigator.cruise_xy_m_s == 3.0


def test_parameter_errors_as_px4_main_answers_them():
    ap, ep = vehicle()
    (e,) = _send(ep, CLI.param_set_encode(1, 1, b"RTL_CONE_ANG", 30.0, M.MAV_PARAM_TYPE_REAL32))
    assert (e.get_type(), e.error, e.param_id) == ("PARAM_ERROR", ParamError.TYPE_MISMATCH, "RTL_CONE_ANG")
    (e,) = _send(ep, CLI.param_set_encode(1, 1, b"NO_SUCH_PRM", 0.0, M.MAV_PARAM_TYPE_INT32))
    assert (e.get_type(), e.error, e.param_id) == ("PARAM_ERROR", ParamError.DOES_NOT_EXIST, "NO_SUCH_PRM")
    (e,) = _send(ep, CLI.param_request_read_encode(1, 1, b"", 29999))
    assert (e.get_type(), e.error, e.param_index) == ("PARAM_ERROR", ParamError.DOES_NOT_EXIST, 29999)
    assert _send(ep, CLI.param_set_encode(0, 0, b"MIS_TAKEOFF_ALT", 3.0, M.MAV_PARAM_TYPE_REAL32)) == []  # broadcast
    assert ap.commander.cfg.takeoff_alt_m == 2.5
    assert len(parameters.PARAMS) == len({p.name for p in parameters.PARAMS})


def test_ftp_requests_get_px4s_naks():
    ap, ep = vehicle()
    req = bytes([5, 0, 0, 4, 16, 0, 0, 0, 0, 0, 0, 0]) + b"@PARAM/param.pck".ljust(239, b"\0")  # OpenFileRO
    ep.receive(0.02, CLI.file_transfer_protocol_encode(0, 1, 1, list(req)).pack(CLI), "companion")
    (r,) = [m for _, d in ep.poll(0.02) for m in CLI.parse_buffer(d) or [] if m.get_type() == "FILE_TRANSFER_PROTOCOL"]
    p = bytes(r.payload)
    assert (p[0] | p[1] << 8, p[3], p[4], p[5], p[12]) == (6, 129, 1, 4, 10)  # seq+1, NAK, size 1, OpenFileRO, FileNotFound
