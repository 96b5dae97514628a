"""The emulated PX4's auto modes, flown in lockstep through real MAVLink bytes and checked on the ground
truth: a mission uploaded with the mission protocol (AUTO.MISSION), return to launch (AUTO.RTL),
DO_REPOSITION (goto), DO_CHANGE_SPEED, MANUAL_CONTROL in POSCTL, SET_POSITION_TARGET_GLOBAL_INT."""
from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as M

from _vehicle import FR, NAN, O, Client, latlon_e7

#: (north, west, height above home) of the waypoints, metres
WAYPOINTS = [(6.0, 0.0, 3.0), (6.0, 5.0, 4.0), (0.0, 5.0, 3.0)]


def test_mission_is_flown_waypoint_by_waypoint_and_lands():
    c = Client()
    c.run(0.5)
    items = [(FR, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, *latlon_e7(0, 0), 3.0)]
    for k, (n, w, h) in enumerate(WAYPOINTS):
        # hold 0.5 s within 0.3 m; a speed change before the second
        items.append((FR, M.MAV_CMD_NAV_WAYPOINT, 0.5, 0.3, 0, NAN, *latlon_e7(n, w), h))
        if k == 0:
            items.append((M.MAV_FRAME_MISSION, M.MAV_CMD_DO_CHANGE_SPEED, 1, 2.0, -1, 0, 0, 0, 0))
    items.append((FR, M.MAV_CMD_NAV_LAND, 0, 0, 0, NAN, *latlon_e7(0, 0), 0.0))
    assert c.upload(items) == M.MAV_MISSION_ACCEPTED
    assert len(c.ap.navigator.items) == len(items)
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    t0 = c.ls.t_s
    assert c.command(M.MAV_CMD_MISSION_START, 0, 0) == M.MAV_RESULT_ACCEPTED
    assert c.ap.commander.mode == "MISSION"
    c.run(90.0, until=lambda: not c.ap.commander.armed)
    assert not c.ap.commander.armed and c.ap.commander.landed, "the mission ends landed and auto-disarmed"
    # the truth log passes every waypoint within 0.5 m, in order, and lands at home
    ts = []
    for n, w, h in WAYPOINTS:
        d = c.min_distance((n, w, h), t0)
        assert d <= 0.5, ((n, w, h), d)
        ts.append(min((t for t, q in c.truth if t >= t0 and math.dist((n, w, h), q) <= 0.5)))
    assert ts == sorted(ts)
    assert max(q[2] for t, q in c.truth) == pytest.approx(4.0, abs=0.5)
    final = c.truth[-1][1]
    assert math.hypot(final[0], final[1]) < 0.5 and final[2] < 0.05
    # MISSION_ITEM_REACHED for each position item, MISSION_CURRENT up to the last, landed states
    reached = {m.seq for m in c.of_type("MISSION_ITEM_REACHED")}
    assert {0, 1, 3, 4, 5} <= reached
    current = [m.seq for m in c.of_type("MISSION_CURRENT")]
    assert current == sorted(current) and current[-1] == len(items) - 1
    assert c.of_type("MISSION_CURRENT")[-1].mission_state == 5  # MISSION_STATE_COMPLETE
    states = [m.landed_state for m in c.of_type("EXTENDED_SYS_STATE")]
    seen = [s for k, s in enumerate(states) if k == 0 or s != states[k - 1]]
    assert seen[:5] == [M.MAV_LANDED_STATE_ON_GROUND, M.MAV_LANDED_STATE_TAKEOFF, M.MAV_LANDED_STATE_IN_AIR,
                        M.MAV_LANDED_STATE_LANDING, M.MAV_LANDED_STATE_ON_GROUND]
    # DO_CHANGE_SPEED took: the second leg (5 m) is flown at no more than 2 m/s
    assert c.ap.navigator.cruise_xy_m_s == 2.0


def test_mission_started_on_the_ground_climbs_first_and_rtl_item_returns():
    """MAVSDK's mission.py: waypoints only (no takeoff item), then NAV_RETURN_TO_LAUNCH."""
    c = Client()
    c.run(0.5)
    items = [(FR, M.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, NAN, *latlon_e7(4.0, 0.0), 3.0),
             (M.MAV_FRAME_MISSION, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, 0, 0, 0, 0)]
    assert c.upload(items) == M.MAV_MISSION_ACCEPTED
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 4, 4) == M.MAV_RESULT_ACCEPTED
    c.run(60.0, until=lambda: not c.ap.commander.armed)
    assert not c.ap.commander.armed
    # it climbed vertically to the waypoint's altitude before moving off
    climb = [q for t, q in c.truth if q[2] > 0.2 and q[2] < 2.5]
    assert max(math.hypot(q[0], q[1]) for q in climb) < 0.3
    assert c.min_distance((4.0, 0.0, 3.0)) < 2.0  # NAV_ACC_RAD 2 m: reached, then RTL
    final = c.truth[-1][1]
    assert math.hypot(final[0], final[1]) < 0.5 and final[2] < 0.05


def test_rtl_returns_at_the_cone_altitude_and_lands_at_home():
    c = Client()
    c.run(0.5)
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert c.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, O.alt_m + 2.0) == M.MAV_RESULT_ACCEPTED
    c.run(10.0, until=lambda: c.ap.commander.mode == "HOLD")
    # goto (DO_REPOSITION, COMMAND_INT like MAVSDK's goto_location): 8 m north, 3 m west, 488 + 2.5 m AMSL
    lat, lon = latlon_e7(8.0, 3.0)
    c.send(c.mav.command_int_encode(1, 1, M.MAV_FRAME_GLOBAL_INT, M.MAV_CMD_DO_REPOSITION, 0, 0, -1,
                                    M.MAV_DO_REPOSITION_FLAGS_CHANGE_MODE, 0, NAN, lat, lon, O.alt_m + 2.5))
    acks = [m for m in c.step() if m.get_type() == "COMMAND_ACK"]
    assert acks and acks[0].result == M.MAV_RESULT_ACCEPTED
    t0 = c.ls.t_s
    c.run(15.0)
    assert c.ap.commander.mode == "HOLD"
    assert c.min_distance((8.0, 3.0, 2.5), t0) < 0.3
    assert math.dist(c.truth[-1][1], (8.0, 3.0, 2.5)) < 0.3  # and it holds there
    # RTL: 8.5 m from home, inside RTL_MIN_DIST: the 45 deg cone gives home + 8.5 m
    t1 = c.ls.t_s
    assert c.command(M.MAV_CMD_NAV_RETURN_TO_LAUNCH) == M.MAV_RESULT_ACCEPTED
    assert c.ap.commander.mode == "RTL"
    c.run(60.0, until=lambda: not c.ap.commander.armed)
    assert not c.ap.commander.armed
    top = max(q[2] for t, q in c.truth if t >= t1)
    assert top == pytest.approx(math.hypot(8.0, 3.0), abs=0.4)
    final = c.truth[-1][1]
    assert math.hypot(final[0], final[1]) < 0.5 and final[2] < 0.05
    texts = [m.text for m in c.of_type("STATUSTEXT")]
    assert any("RTL" in t for t in texts)


def test_change_speed_sets_the_cruise_speed_of_a_reposition():
    c = Client()
    c.run(0.5)
    c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    c.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, O.alt_m + 2.0)
    c.run(10.0, until=lambda: c.ap.commander.mode == "HOLD")
    assert c.command(M.MAV_CMD_DO_CHANGE_SPEED, 1, 1.0, -1) == M.MAV_RESULT_ACCEPTED
    lat, lon = latlon_e7(6.0, 0.0)
    c.send(c.mav.command_int_encode(1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_DO_REPOSITION, 0, 0, -1,
                                    1, 0, NAN, lat, lon, 2.0))
    t0 = c.ls.t_s
    c.run(12.0)
    t_a = next(t for t, q in c.truth if t >= t0 and q[0] >= 1.5)
    t_b = next(t for t, q in c.truth if t >= t0 and q[0] >= 4.5)
    assert 3.0 / (t_b - t_a) == pytest.approx(1.0, abs=0.1)  # the middle 3 m at 1 m/s, not MPC_XY_CRUISE's 5
    assert math.dist(c.truth[-1][1], (6.0, 0.0, 2.0)) < 0.3


def test_manual_control_flies_posctl():
    c = Client()
    c.run(0.5)
    c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1)
    c.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, O.alt_m + 2.0)
    c.run(10.0, until=lambda: c.ap.commander.mode == "HOLD")
    assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 3, 0) == M.MAV_RESULT_ACCEPTED
    start = c.truth[-1][1]
    t_end = c.ls.t_s + 2.0  # 2 s of half pitch forward at 10 Hz (MAVSDK's manual_control rate): north at 5 m/s
    while c.ls.t_s < t_end:
        c.send(c.mav.manual_control_encode(1, 500, 0, 500, 0, 0))
        c.run(0.1)
    moved = c.truth[-1][1]
    assert moved[0] - start[0] > 5.0 and abs(moved[1] - start[1]) < 0.5 and abs(moved[2] - start[2]) < 0.3
    for _ in range(30):  # sticks centred: it stops and holds
        c.send(c.mav.manual_control_encode(1, 0, 0, 500, 0, 0))
        c.run(0.1)
    held = c.truth[-1][1]
    c.run(2.0)  # no more input (RC lost after 0.5 s): still holds
    assert math.dist(held, c.truth[-1][1]) < 0.2
    # throttle up climbs; SYS_STATUS reported the stick input as a present, healthy RC
    for _ in range(10):
        c.send(c.mav.manual_control_encode(1, 0, 0, 1000, 0, 0))
        c.run(0.1)
    assert c.truth[-1][1][2] > held[2] + 1.0
    rc = [m for m in c.of_type("SYS_STATUS") if m.onboard_control_sensors_present & M.MAV_SYS_STATUS_SENSOR_RC_RECEIVER]
    assert rc and rc[-1].onboard_control_sensors_health & M.MAV_SYS_STATUS_SENSOR_RC_RECEIVER


def test_global_int_position_setpoints_fly_offboard():
    c = Client()
    c.run(0.3)
    lat, lon = latlon_e7(3.0, -2.0)  # 3 m north, 2 m east

    def sp():
        c.send(c.mav.set_position_target_global_int_encode(0, 1, 1, M.MAV_FRAME_GLOBAL_INT, 0x0DF8, lat, lon,
                                                           O.alt_m + 1.5, 0, 0, 0, 0, 0, 0, 0, 0))

    sp()
    c.step()
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    sp()
    assert c.command(M.MAV_CMD_DO_SET_MODE, 1, 6, 0) == M.MAV_RESULT_ACCEPTED
    for _ in range(100):
        sp()
        c.run(0.05)
    assert math.dist(c.truth[-1][1], (3.0, -2.0, 1.5)) < 0.2
