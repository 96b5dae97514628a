"""CompanionCycle and the real-time loop `fly` over in-memory ports and a ManualClock: no sockets, no sleeping.

The scripted autopilot (_fake_autopilot.py) answers through real MAVLink packets; the clock is driven
by the loop itself, so a scheduling gap is injected at an exact instant.
"""
from __future__ import annotations

import pytest
from pymavlink.dialects.v20 import common as M

from _fake_autopilot import FakeAutopilot
from arq_contracts.hall_wire import encode_frame
from arq_contracts.types import HallFrame, Request
from companion.clock import Clock, ManualClock, MonotonicClock
from companion.config import default_config
from companion.core import CompanionCore
from companion.cycle import CompanionCycle
from companion.hall.link import HallBytesPort, HallLink
from companion.mavlink.session import OffboardSession
from companion.outcome import EndKind, left_armed_in_air, run_ending, vehicle_text
from companion.runtime import fly, run_flight
from companion.safe_landing import LandingOutcome, SafeLandingConfig
from companion.transport import HallPort, MavlinkPort


def _cycle(clock, robot="quad", hall=None, **fake_kw):
    cfg = default_config(robot, mission={"settle_s": 0.5, "hover_s": 0.5})
    px4 = FakeAutopilot(clock, **fake_kw)
    cycle = CompanionCycle(CompanionCore(cfg, "hover"), OffboardSession(px4.mav, cfg), px4, hall)
    cycle.open(clock.now_s())
    return cycle, px4


# ---- one cycle ------------------------------------------------------------------------------------
def test_open_requests_the_streams():
    cycle, px4 = _cycle(ManualClock())
    asked = {int(m.param1) for _, m in px4.sent_of("COMMAND_LONG") if m.command == M.MAV_CMD_SET_MESSAGE_INTERVAL}
    assert asked == {M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION, M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                     M.MAVLINK_MSG_ID_HIGHRES_IMU, M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE}


def test_step_folds_inputs_in_steps_the_core_once_and_sends_its_setpoint_and_heartbeat():
    clock = ManualClock(3.0)
    cycle, px4 = _cycle(clock)
    calls = []
    step = cycle.core.step
    cycle.core.step = lambda t, inputs: calls.append((t, inputs)) or step(t, inputs)
    n_before = len(px4.sent)
    res = cycle.step(3.0)
    assert not res.link_lost and res.t_s == 3.0 and res.core_compute_s > 0.0
    (t, inputs), = calls
    assert t == 3.0 and inputs.vehicle is not None and inputs.vehicle.t_s == 3.0 and inputs.status.mode == "POSCTL"
    kinds = [m.get_type() for _, m in px4.sent[n_before:]]
    assert kinds == ["HEARTBEAT"]  # wait stage: status seen only now, no setpoint yet
    cycle.step(3.004)
    assert [m.get_type() for _, m in px4.sent[n_before + 1:]] == ["SET_POSITION_TARGET_LOCAL_NED"]  # prestream


def test_hall_frames_reach_the_core_with_their_arrival_stamp():
    clock = ManualClock(1.0)
    chunks = [encode_frame(HallFrame(7, 7000, (500, 510, 520, 530)))]
    hall = HallBytesPort(lambda: chunks.pop() if chunks else b"", clock.now_s)
    cycle, _ = _cycle(clock, robot="arq", hall=hall)
    clock.advance_s(0.25)
    cycle.step(clock.now_s())
    assert cycle.core.last_hall_t_s == 1.25 and cycle.core.last_adc == (500, 510, 520, 530)


def test_link_lost_stops_before_the_core_and_sends_nothing():
    clock = ManualClock()
    cycle, px4 = _cycle(clock, silent_from_s=0.5)
    cycle.step(0.0)
    cycle.core.step = lambda *a: pytest.fail("the core must not be stepped without a link")
    n_sent = len(px4.sent)
    clock.advance_s(1.6)
    res = cycle.step(clock.now_s())
    assert res.link_lost and res.outputs is None and res.link_silent_s == pytest.approx(1.6)
    assert len(px4.sent) == n_sent


def test_request_sends_a_tracked_command_without_a_setpoint():
    cycle, px4 = _cycle(ManualClock())
    cycle.request(0.0, Request.HOLD)
    (_, m), = [x for x in px4.sent_of("COMMAND_LONG") if x[1].command == M.MAV_CMD_DO_SET_MODE]
    assert (int(m.param2), int(m.param3)) == (4, 3)  # PX4 AUTO / LOITER (HOLD)
    assert cycle.commands_pending
    cycle.receive(0.01)  # the ACK
    assert not cycle.commands_pending


# ---- the real-time loop on a manual clock -----------------------------------------------------
def test_refused_offboard_ends_the_loop_with_exit_3():
    clock = ManualClock()
    cycle, _ = _cycle(clock, deny=frozenset({M.MAV_CMD_DO_SET_MODE}))
    end = run_ending(fly(cycle, clock, max_duration_s=60.0))
    assert (end.kind, end.code) == (EndKind.COMMAND_FAILED, 3)
    assert end.reason == "autopilot refused mode OFFBOARD (MAV_RESULT_DENIED)"
    # OFFBOARD is asked for after the 1 s prestream; the refusal arrives with the next cycle's input
    assert 1.0 <= clock.now_s() <= 1.0 + 3 / 250


def test_silent_autopilot_on_the_ground_is_link_lost_after_link_loss_s():
    clock = ManualClock()
    cycle, px4 = _cycle(clock, silent_from_s=0.5)  # prestream: not in the air yet
    end = run_ending(fly(cycle, clock, max_duration_s=60.0))
    cfg = cycle.session.cfg
    period = 1 / cfg.control.rate_hz
    assert (end.kind, end.code) == (EndKind.LINK_LOST, 4)
    last_heard = cycle.session.tel.t_last_s
    assert 0.5 - period <= last_heard < 0.5
    assert cfg.link.link_loss_s < clock.now_s() - last_heard <= cfg.link.link_loss_s + period
    t_last_setpoint = max(t for t, m in px4.sent if m.get_type().startswith("SET_"))
    assert t_last_setpoint < clock.now_s()  # the loss cycle streams nothing


def test_silent_autopilot_in_flight_lands_on_the_stale_pose_then_is_link_lost_after_link_loss_s():
    clock = ManualClock()
    cycle, px4 = _cycle(clock, silent_from_s=2.0)  # taking off by then
    end = run_ending(run_flight(cycle, clock, max_duration_s=60.0))
    cfg = cycle.session.cfg
    assert (end.kind, end.code) == (EndKind.LINK_LOST, 4) and cycle.core.pose_stale
    # the core saw the pose go stale after telemetry_timeout_s and asked for LAND (terminal-failure policy) ...
    lands = [t for t, m in px4.sent_of("COMMAND_LONG") if m.command == M.MAV_CMD_DO_SET_MODE and int(m.param3) == 6]
    assert len(lands) == 1 and lands[0] == pytest.approx(2.0 + cfg.control.telemetry_timeout_s, abs=0.01)
    # ... and the shell called it the link once the autopilot had been silent for link_loss_s, as on the
    # ground (not link_loss_s after the stale pose: the message and the docs say 1 s, and so it is)
    last_heard = cycle.session.tel.t_last_s
    assert cfg.link.link_loss_s < clock.now_s() - last_heard <= cfg.link.link_loss_s + 0.011
    assert end.reason.startswith("MAVLink link lost: nothing from the autopilot for 1.0 s")


def test_time_limit_in_the_air_lands_and_is_exit_5():
    clock = ManualClock()
    cycle, px4 = _cycle(clock, flies=True)
    facts = run_flight(cycle, clock, max_duration_s=2.5)
    end = run_ending(facts)
    assert (end.kind, end.code, end.reason) == (EndKind.TIMED_OUT, 5, "mission exceeded 2.5 s")
    assert not px4.armed and px4.landed and px4.mode == "LAND"  # landed by PX4's LAND, auto-disarmed
    t_land, = [t for t, m in px4.sent_of("COMMAND_LONG") if m.command == M.MAV_CMD_DO_SET_MODE and int(m.param3) == 6]
    assert 2.5 < t_land <= 2.5 + 2 / 250
    assert facts.landing.outcome is LandingOutcome.DISARMED and facts.landing.actions == ("land",)
    assert not facts.at_exit.armed_in_air and vehicle_text(facts.at_exit) == ""
    assert not [m for _, m in px4.sent_of("COMMAND_LONG") if m.command == M.MAV_CMD_COMPONENT_ARM_DISARM
                and m.param1 == 0]  # PX4 disarmed it: the companion never asked


def test_vehicle_that_does_not_come_down_is_escalated_never_disarmed_and_reported_exit_6():
    clock = ManualClock()
    cycle, px4 = _cycle(clock, flies=True, stuck_at_m=0.24)  # pressed against a wall at 0.24 m
    facts = run_flight(cycle, clock, max_duration_s=2.5)
    end = run_ending(facts)
    assert (end.kind, end.code) == (EndKind.AIRBORNE, 6) and px4.armed and not px4.landed
    assert end.reason.startswith("mission exceeded 2.5 s; safe landing: airborne after 60")
    r, cfg = facts.landing, SafeLandingConfig()
    assert r.duration_s == pytest.approx(cfg.max_wait_s, abs=0.02)
    # the ladder: LAND, then MAV_CMD_NAV_LAND when it did not come down, then HOLD, then LAND again
    cmds = [(t, m) for t, m in px4.sent_of("COMMAND_LONG") if t > 2.5]
    kinds = []
    for t, m in cmds:
        k = {M.MAV_CMD_NAV_LAND: "nav_land", M.MAV_CMD_COMPONENT_ARM_DISARM: "arm/disarm"}.get(
            m.command, {6: "LAND", 3: "HOLD"}.get(int(m.param3), "?") if m.command == M.MAV_CMD_DO_SET_MODE else "?")
        if not kinds or kinds[-1][1] != k:
            kinds.append((t, k))
    names = [k for _, k in kinds]
    assert names[:4] == ["LAND", "nav_land", "HOLD", "LAND"] and "arm/disarm" not in names and "?" not in names
    t_nav, t_hold, t_land2 = kinds[1][0], kinds[2][0], kinds[3][0]
    # stuck_s without descent from when LAND took it down to 0.24 m (1.1 s at 0.7 m/s)
    assert t_nav - 2.5 == pytest.approx((1.0 - 0.24) / 0.7 + cfg.stuck_s, abs=0.05)
    assert t_hold - t_nav == pytest.approx(cfg.stuck_s, abs=0.05)
    assert t_land2 - t_hold == pytest.approx(cfg.hold_s, abs=0.05)
    assert left_armed_in_air(facts) and facts.at_exit.height_m == pytest.approx(0.24)
    assert vehicle_text(facts.at_exit).startswith("WARNING: the vehicle is still ARMED and in the air (LAND, z 0.24 m)")


def test_exception_in_the_loop_lands_the_vehicle_then_raises():
    clock = ManualClock()
    cycle, px4 = _cycle(clock, flies=True)
    step = cycle.core.step

    def broken(t_s, inputs):
        if t_s > 2.0:
            raise RuntimeError("a bug in the core")
        return step(t_s, inputs)

    cycle.core.step = broken
    with pytest.raises(RuntimeError, match="a bug in the core"):
        run_flight(cycle, clock, max_duration_s=60.0)
    assert px4.mode == "LAND" and px4.landed and not px4.armed


def test_operator_or_link_endings_and_a_vehicle_we_did_not_fly_are_not_landed():
    clock = ManualClock()
    cycle, px4 = _cycle(clock, flies=True)
    px4.armed, px4.mode = True, "HOLD"  # someone else's flight: the core refuses to take over ...
    facts = run_flight(cycle, clock, max_duration_s=60.0)
    assert "already armed" in facts.mission_failure and facts.landing is None  # ... and does not land it
    assert facts.at_exit.armed_in_air and not left_armed_in_air(facts) and run_ending(facts).code == 5


def test_schedule_is_absolute_and_a_gap_is_not_caught_up_with_a_burst():
    gap_at_s, gap_s = 1.2, 0.3
    injected = []

    def on_sleep(t_s, dt_s):
        if t_s >= gap_at_s and not injected:
            injected.append(t_s)
            return gap_s
        return 0.0

    clock = ManualClock(on_sleep=on_sleep)
    cycle, _ = _cycle(clock)
    times = []
    fly(cycle, clock, max_duration_s=2.0, on_cycle=lambda res: times.append(res.t_s))
    period = 1 / cycle.session.cfg.control.rate_hz
    steps = [b - a for a, b in zip(times, times[1:])]
    i_gap = max(range(len(steps)), key=steps.__getitem__)
    assert steps[i_gap] == pytest.approx(period + gap_s)
    # the overdue cycle runs at once, then the schedule restarts from there: no burst of catch-up cycles
    assert steps[i_gap + 1] == 0.0
    others = steps[:i_gap] + steps[i_gap + 2:]
    assert min(others) == pytest.approx(period) and max(others) == pytest.approx(period)
    assert times[i_gap] < gap_at_s + period and times[0] == 0.0
    # before the gap the cycles sit on the absolute grid k * period (no drift)
    assert times[i_gap] == pytest.approx(i_gap * period, abs=1e-9)


# ---- ports --------------------------------------------------------------------------------------
def test_hall_bytes_port_decodes_across_reads_stamps_on_poll_and_counts():
    frames = [HallFrame(i, 1000 * i, (100 + i, 200, 300, 400)) for i in range(5)]
    data = b"\x00\x13" + b"".join(encode_frame(f) for f in frames)
    chunks = [data[:9], data[9:30], b"", data[30:]]
    clock = ManualClock(5.0)
    port = HallBytesPort(lambda: chunks.pop(0), clock.now_s)
    got = []
    for _ in range(4):
        got.extend(port.poll())
        clock.advance_s(0.001)
    assert [s.frame for s in got] == frames
    # stamped when polled: the frames completed by the 2nd read (t = 5.001 s) and by the 4th (5.003 s)
    assert sorted({s.t_s for s in got}) == [pytest.approx(5.001), pytest.approx(5.003)]
    assert port.stats.frames_ok == 5 and port.stats.bytes_skipped == 2 and port.stats.bytes_read == len(data)


def test_the_implementations_satisfy_the_interfaces():
    from companion.mavlink.link import MavlinkTransport

    tr = MavlinkTransport("udpout://127.0.0.1:9", 1, 191)  # nothing is sent
    try:
        assert isinstance(tr, MavlinkPort)
    finally:
        tr.close()
    assert isinstance(FakeAutopilot(ManualClock()), MavlinkPort)
    assert isinstance(HallLink("loop://"), HallPort)
    assert isinstance(HallBytesPort(lambda: b"", lambda: 0.0), HallPort)
    assert not isinstance(object(), HallPort)
    assert isinstance(MonotonicClock(), Clock) and isinstance(ManualClock(), Clock)


def test_manual_clock_never_goes_back():
    c = ManualClock(1.0)
    c.sleep_s(-1.0)
    assert c.now_s() == 1.0
    with pytest.raises(ValueError):
        c.advance_s(-0.1)
