"""The emulated PX4's mission protocol (sim_bridge.mavlink_server.mission) against PX4 SITL's answers,
recorded on the wire from ../shared/px4-sitl (SIH) with a pymavlink client: every error case below
(the MISSION_ACK type, the STATUSTEXT) is what PX4 sent for the same message."""
import math

import pytest
from pymavlink.dialects.v20 import common as M

from sim_bridge import geo
from sim_bridge.autopilot import Airframe, Autopilot, Estimate
from sim_bridge.autopilot.navigator import ItemKind
from sim_bridge.mavlink_server import Px4Endpoint, mission

AF = Airframe(mass_kg=1.4, inertia_diag_kg_m2=(0.012, 0.013, 0.022), arm_length_m=0.19, c_tau_m=0.016,
              max_thrust_per_motor_N=6.0)
F, FR, FM = M.MAV_FRAME_GLOBAL_INT, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_FRAME_MISSION
LAT0, LON0 = 473977420, 85455940
NAN = float("nan")


class Gcs:
    def __init__(self, sysid=255, compid=190):
        self.ap = Autopilot(AF)
        self.ap.update(0.0, Estimate(0.0, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0),
                                     (0.0, 0.0, 0.0), True))
        self.ep = Px4Endpoint(self.ap, links={"companion": "onboard"})
        self.mav = M.MAVLink(None, sysid, compid)
        self.t = 0.0

    def send(self, msg, dt=0.0, mav=None) -> list:
        mav = mav or self.mav
        self.t += dt
        self.ep.receive(self.t, msg.pack(mav), "companion")
        return self.poll(0.0)

    def poll(self, dt=0.0) -> list:
        self.t += dt
        out = [m for _, d in self.ep.poll(self.t) for m in self.mav.parse_buffer(d) or []]
        return [m for m in out if m.get_type() not in ("HEARTBEAT",) and not m.get_type() in _STREAMS]

    def upload(self, items, mission_type=0, int_mode=True):
        """Upload `items` [(frame, cmd, p1..p4, x, y, z)]; the replies to each step."""
        log = [self.send(self.mav.mission_count_encode(1, 1, len(items), mission_type))]
        while True:
            reqs = [m for m in log[-1] if m.get_type() in ("MISSION_REQUEST_INT", "MISSION_REQUEST")]
            if not reqs:
                return log
            seq = reqs[-1].seq
            frame, cmd, p1, p2, p3, p4, x, y, z = items[seq]
            enc = self.mav.mission_item_int_encode if int_mode else self.mav.mission_item_encode
            if not int_mode and frame in (F, FR):
                frame, x, y = {F: M.MAV_FRAME_GLOBAL, FR: M.MAV_FRAME_GLOBAL_RELATIVE_ALT}[frame], x * 1e-7, y * 1e-7
            log.append(self.send(enc(1, 1, seq, frame, cmd, 0, 1, p1, p2, p3, p4, x, y, z, mission_type), dt=0.01))

    def acks(self, log) -> list[int]:
        return [m.type for step in log for m in step if m.get_type() == "MISSION_ACK"]


_STREAMS = {"ATTITUDE", "ATTITUDE_QUATERNION", "HIGHRES_IMU", "LOCAL_POSITION_NED", "ODOMETRY", "ATTITUDE_TARGET",
            "POSITION_TARGET_LOCAL_NED", "SYS_STATUS", "EXTENDED_SYS_STATE", "HOME_POSITION", "GLOBAL_POSITION_INT",
            "VFR_HUD", "BATTERY_STATUS", "PING", "MISSION_CURRENT"}

MISSION = [(FR, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, LAT0, LON0, 5.0),
           (FR, M.MAV_CMD_NAV_WAYPOINT, 0, 1.0, 0, NAN, LAT0 + 1800, LON0, 5.0),
           (FM, M.MAV_CMD_DO_CHANGE_SPEED, 1, 2, -1, 0, 0, 0, 0),
           (FR, M.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, NAN, LAT0, LON0, 5.0),
           (FR, M.MAV_CMD_NAV_LAND, 0, 0, 0, NAN, LAT0, LON0, 0.0)]


def test_upload_requests_each_item_in_order_acks_and_loads_the_navigator():
    g = Gcs()
    log = g.upload(MISSION)
    reqs = [m.seq for step in log for m in step if m.get_type() == "MISSION_REQUEST_INT"]
    assert reqs == [0, 1, 2, 3, 4] and g.acks(log) == [M.MAV_MISSION_ACCEPTED]
    nav = g.ap.navigator.items
    assert [i.kind for i in nav] == [ItemKind.TAKEOFF, ItemKind.WAYPOINT, ItemKind.CHANGE_SPEED, ItemKind.WAYPOINT,
                                     ItemKind.LAND]
    # 1800e-7 deg of latitude north of PX4's home: R * pi / 180 * 1.8e-4 = 20.02 m north (NWU x), 5 m above home
    n, e = geo.project(geo.DEFAULT_ORIGIN, (LAT0 + 1800) * 1e-7, LON0 * 1e-7)
    assert nav[1].xy_nwu_m == pytest.approx((n, -e)) and n == pytest.approx(20.015, abs=0.01)
    assert nav[1].z_m == 5.0 and nav[1].z_relative and nav[1].acceptance_radius_m == 1.0
    assert nav[2].speed_m_s == 2.0


def test_download_returns_the_items_and_the_count_first():
    g = Gcs()
    g.upload(MISSION)
    r = g.send(g.mav.mission_request_list_encode(1, 1, 0))
    (cnt,) = [m for m in r if m.get_type() == "MISSION_COUNT"]
    assert (cnt.count, cnt.mission_type, cnt.target_system, cnt.target_component) == (5, 0, 255, 190)
    got = []
    for seq in range(5):
        got += [m for m in g.send(g.mav.mission_request_int_encode(1, 1, seq, 0)) if m.get_type() == "MISSION_ITEM_INT"]
    assert [(m.seq, m.frame, m.command, m.x, m.y, m.z) for m in got] == [
        (k, it[0], it[1], it[6], it[7], it[8]) for k, it in enumerate(MISSION)]
    assert [m.current for m in got] == [1, 0, 0, 0, 0]
    assert g.send(g.mav.mission_ack_encode(1, 1, 0, 0)) == []
    assert g.ep.mission.tr.state == "idle"


def test_the_float_variant_works_both_ways():
    g = Gcs()
    log = g.upload(MISSION, int_mode=False)
    assert g.acks(log) == [M.MAV_MISSION_ACCEPTED]
    assert [m.get_type() for step in log[1:-1] for m in step] == ["MISSION_REQUEST"] * 4  # switched to float
    g.send(g.mav.mission_request_list_encode(1, 1, 0))
    g.send(g.mav.mission_request_encode(1, 1, 0, 0))
    (it,) = [m for m in g.send(g.mav.mission_request_encode(1, 1, 1, 0)) if m.get_type() == "MISSION_ITEM"]
    assert (it.frame, it.x) == (M.MAV_FRAME_GLOBAL_RELATIVE_ALT, pytest.approx((LAT0 + 1800) * 1e-7))


@pytest.mark.parametrize("items, mission_type, want", [
    ([(F, M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, 100, 0, 0, 0, LAT0, LON0, 0)], 0, M.MAV_MISSION_ERROR),  # fence in a mission
    ([(FR, 31000, 0, 0, 0, 0, LAT0, LON0, 10)], 0, M.MAV_MISSION_UNSUPPORTED),
    ([(M.MAV_FRAME_LOCAL_NED, M.MAV_CMD_NAV_WAYPOINT, 0, 0, 0, 0, 1, 1, 10)], 0, M.MAV_MISSION_UNSUPPORTED_FRAME),
    ([(F, M.MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, 2, 0, 0, 0, LAT0, LON0, 0)] * 2, 1, M.MAV_MISSION_ERROR),
    ([(F, M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, 100, 0, 0, 0, LAT0, LON0, 0)], 1, M.MAV_MISSION_ACCEPTED),
    ([(FR, M.MAV_CMD_NAV_RALLY_POINT, 0, 0, 0, 0, LAT0 + 100, LON0, 10)], 2, M.MAV_MISSION_ACCEPTED),
])
def test_items_are_checked_as_px4_does(items, mission_type, want):
    g = Gcs()
    assert g.acks(g.upload(items, mission_type)) == [want]
    assert g.ep.mission.tr.state == "idle"


def test_fence_and_rally_round_trip_and_mission_type_all_clears_them():
    g = Gcs()
    g.upload([(F, M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION, 100, 0, 0, 0, LAT0, LON0, 0)], 1)
    g.upload([(FR, M.MAV_CMD_NAV_RALLY_POINT, 0, 0, 0, 0, LAT0 + 100, LON0, 10)], 2)
    for mt, cmd in ((1, M.MAV_CMD_NAV_FENCE_CIRCLE_INCLUSION), (2, M.MAV_CMD_NAV_RALLY_POINT)):
        (c,) = [m for m in g.send(g.mav.mission_request_list_encode(1, 1, mt)) if m.get_type() == "MISSION_COUNT"]
        assert (c.count, c.mission_type) == (1, mt)
        (it,) = [m for m in g.send(g.mav.mission_request_int_encode(1, 1, 0, mt)) if m.get_type() == "MISSION_ITEM_INT"]
        assert (it.command, it.mission_type, it.autocontinue) == (cmd, mt, 0 if mt == 1 else 1)  # a fence keeps none
        g.send(g.mav.mission_ack_encode(1, 1, 0, mt))
    assert len(g.ap.navigator.items) == 0  # the mission is untouched
    (ack,) = [m for m in g.send(g.mav.mission_clear_all_encode(1, 1, 255)) if m.get_type() == "MISSION_ACK"]
    assert (ack.type, ack.mission_type) == (M.MAV_MISSION_ACCEPTED, 255)
    assert all(g.ep.mission.count(t) == 0 for t in (0, 1, 2))


def test_empty_lists_count_zero_and_count_zero_clears():
    g = Gcs()
    for mt in (0, 1, 2):
        (c,) = [m for m in g.send(g.mav.mission_request_list_encode(1, 1, mt)) if m.get_type() == "MISSION_COUNT"]
        assert (c.count, c.mission_type) == (0, mt)  # MAVProxy's wp/fence/rally list on an empty vehicle
    # PX4 stays in its download state after an empty list until a new list request or 5 s pass (the
    # client sends no ACK for a count of 0): an upload right away is refused, as PX4 SITL refuses it
    r = g.send(g.mav.mission_count_encode(1, 1, 1, 0))
    assert [m.type for m in r if m.get_type() == "MISSION_ACK"] == [M.MAV_MISSION_ERROR]
    assert [m.text for m in r if m.get_type() == "STATUSTEXT"] == ["WPM: IGN MISSION_COUNT: Busy"]
    for _ in range(55):
        g.poll(0.1)
    assert g.ep.mission.tr.state == "idle"
    g.upload(MISSION)
    log = g.upload([])
    assert g.acks(log) == [M.MAV_MISSION_ACCEPTED] and not g.ap.navigator.has_mission


def test_out_of_order_requests_abort_and_repeats_are_answered():
    g = Gcs()
    g.upload(MISSION)
    g.send(g.mav.mission_request_list_encode(1, 1, 0))
    g.send(g.mav.mission_request_int_encode(1, 1, 0, 0))
    again = g.send(g.mav.mission_request_int_encode(1, 1, 0, 0))  # the same one again: answered again
    assert [m.seq for m in again if m.get_type() == "MISSION_ITEM_INT"] == [0]
    r = g.send(g.mav.mission_request_int_encode(1, 1, 3, 0))  # skipping ahead: PX4 aborts the transfer
    assert [m.type for m in r if m.get_type() == "MISSION_ACK"] == [M.MAV_MISSION_ERROR]
    assert any("Req. WP was unexpected" in m.text for m in r if m.get_type() == "STATUSTEXT")
    assert g.send(g.mav.mission_request_int_encode(1, 1, 0, 0)) == []  # idle: ignored silently, as PX4


def test_an_upload_retries_its_request_then_times_out():
    g = Gcs()
    g.send(g.mav.mission_count_encode(1, 1, 2, 0))
    retries = []
    for _ in range(60):  # 6 s without an item
        retries += [m for m in g.poll(0.1) if m.get_type() in ("MISSION_REQUEST_INT", "STATUSTEXT")]
    reqs = [m for m in retries if m.get_type() == "MISSION_REQUEST_INT"]
    assert 15 <= len(reqs) <= 21 and all(m.seq == 0 for m in reqs)  # every 250 ms for 5 s
    assert any(m.get_type() == "STATUSTEXT" and "Operation timeout" in m.text for m in retries)
    assert g.ep.mission.tr.state == "idle"


def test_busy_and_partner_rules():
    g = Gcs()
    g.send(g.mav.mission_count_encode(1, 1, 2, 0))
    other = M.MAVLink(None, 250, 190)
    r = g.send(other.mission_count_encode(1, 1, 3, 0), mav=other)  # another GCS while we upload
    assert [m.type for m in r if m.get_type() == "MISSION_ACK"] == [M.MAV_MISSION_ERROR]
    r = g.send(g.mav.mission_clear_all_encode(1, 1, 0))
    assert [m.text for m in r if m.get_type() == "STATUSTEXT"] == ["WPM: IGN CLEAR CMD: Busy"]
    for _ in range(60):  # the upload times out
        g.poll(0.1)
    r = g.send(g.mav.mission_count_encode(1, 1, 20000, 0))  # too many items
    assert [m.type for m in r if m.get_type() == "MISSION_ACK"] == [M.MAV_MISSION_NO_SPACE]
    assert g.send(g.mav.mission_count_encode(2, 1, 2, 0)) == []  # another vehicle's


def test_mission_current_and_set_current():
    g = Gcs()
    g.upload(MISSION)
    g.send(g.mav.mission_set_current_encode(1, 1, 3))
    assert g.ap.navigator.progress.current == 3
    cur = []
    for _ in range(15):
        g.t += 0.1
        cur += [m for _, d in g.ep.poll(g.t) for m in g.mav.parse_buffer(d) or [] if m.get_type() == "MISSION_CURRENT"]
    assert cur and all(m.seq == 3 and m.total == 5 for m in cur)
    assert cur[-1].mission_state == mission.MISSION_STATE_NOT_STARTED and cur[-1].mission_mode == mission.MISSION_MODE_SUSPENDED
    r = g.send(g.mav.mission_set_current_encode(1, 1, 9))
    assert [m.text for m in r if m.get_type() == "STATUSTEXT"] == ["WPM: WP CURR CMD: Not in list"]


def test_mission_mode_needs_a_mission_start_is_denied_without():
    g = Gcs()
    ack = lambda r, c: [m.result for m in r if m.get_type() == "COMMAND_ACK" and m.command == c]  # noqa: E731
    r = g.send(g.mav.command_long_encode(1, 1, M.MAV_CMD_MISSION_START, 0, 0, 0, 0, 0, 0, 0, 0))
    assert ack(r, M.MAV_CMD_MISSION_START) == [M.MAV_RESULT_DENIED]  # PX4 SITL: DENIED with no mission
    g.upload(MISSION)
    r = g.send(g.mav.command_long_encode(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 4, 4, 0, 0, 0, 0))
    assert ack(r, M.MAV_CMD_DO_SET_MODE) == [M.MAV_RESULT_ACCEPTED] and g.ap.commander.mode == "MISSION"


def test_nav_items_convert_frames_altitudes_and_yaw():
    o = geo.DEFAULT_ORIGIN
    items = [mission.Item(M.MAV_FRAME_GLOBAL, M.MAV_CMD_NAV_WAYPOINT, 0, 1, (2.0, 0.5, 0, 90.0), o.lat_deg, o.lon_deg, 500.0),
             mission.Item(M.MAV_FRAME_GLOBAL_RELATIVE_ALT, M.MAV_CMD_NAV_LAND, 0, 1, (0, 0, 0, NAN), 0.0, 0.0, 0.0),
             mission.Item(FM, M.MAV_CMD_DO_JUMP, 0, 1, (0, 3, 0, 0), 0, 0, 0),
             mission.Item(FM, M.MAV_CMD_IMAGE_START_CAPTURE, 0, 1, (0, 0, 0, 0), 0, 0, 0)]
    wp, land, jump, cam = mission.nav_items(items, o)
    assert wp.xy_nwu_m == pytest.approx((0.0, 0.0)) and wp.z_m == pytest.approx(12.0) and not wp.z_relative  # AMSL 500
    assert (wp.hold_s, wp.acceptance_radius_m) == (2.0, 0.5)
    assert wp.yaw_rad == pytest.approx(-math.pi / 2)  # heading 90 deg (east) is yaw -90 deg about up
    assert land.xy_nwu_m is None and land.kind == ItemKind.LAND  # lat/lon 0: where it is
    assert (jump.kind, jump.jump_to, jump.repeat) == (ItemKind.JUMP, 0, 3)
    assert cam.kind == ItemKind.NOOP
