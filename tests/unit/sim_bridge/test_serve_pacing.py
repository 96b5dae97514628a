"""serve's pacing under overload, deterministic: the clock policy (Pacer), the input allowance
(RxBudget), the offboard freshness rule, and the real Server loop driven by an injected clock with
scheduling gaps injected through it (tests/e2e/test_serve_flood.py floods real sockets)."""
from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as M

from sim_bridge.autopilot.commander import Commander, offboard_fresh
from sim_bridge.serve import MAX_CATCH_UP_S, Pacer, PartnerLatch, RxBudget, Server
from sim_bridge.world import World, WorldConfig

CLIENT = ("127.0.0.1", 40001)
COM_OF_LOSS_T_S = 1.0


# --- the freshness rule, injected times -----------------------------------------------------------
def test_offboard_fresh_is_judged_against_the_arrival_stamp():
    assert offboard_fresh(1.0, 0.0, 1.0)  # PX4: exactly COM_OF_LOSS_T is still fresh here
    assert not offboard_fresh(1.0 + 1e-9, 0.0, 1.0)
    assert offboard_fresh(2.0, 2.5, 1.0)  # stamped ahead of a late simulation: fresh
    assert not offboard_fresh(3.6, 2.5, 1.0)


def test_an_older_arrival_never_moves_the_stamp_back():
    c = Commander()
    c.offboard_setpoint_received(2.0)
    c.offboard_setpoint_received(1.5)  # handled later, arrived earlier
    assert c.offboard_signal_ok(3.0) and not c.offboard_signal_ok(3.01)


# --- the clock policy ----------------------------------------------------------------------------
def test_pacer_maps_wall_to_sim_and_slips_beyond_the_catch_up_limit():
    p = Pacer(origin_s=100.0, max_catch_up_s=1.0)
    assert p.due_s(100.25) == pytest.approx(0.25)
    assert p.lag_s(100.25, 0.2) == pytest.approx(0.05)
    assert p.slip(100.9, 0.0) == 0.0 and p.slips == 0  # 0.9 s behind: caught up later
    assert p.slip(103.5, 0.0) == pytest.approx(2.5)  # 3.5 s behind: keep 1 s of it
    assert p.lag_s(103.5, 0.0) == pytest.approx(1.0) and p.slipped_s == pytest.approx(2.5) and p.slips == 1


def test_arrival_is_the_sim_time_due_at_the_read_bounded_by_the_catch_up_limit():
    p = Pacer(origin_s=0.0, max_catch_up_s=1.0)
    assert p.arrival_s(5.0, 5.0) == 5.0  # in step: arrival = now
    assert p.arrival_s(5.4, 5.0) == pytest.approx(5.4)  # 0.4 s behind: the sim time due at the read
    assert p.arrival_s(9.0, 5.0) == pytest.approx(6.0)  # never more than the catch-up limit ahead
    assert p.arrival_s(4.0, 5.0) == 5.0  # never in the simulation's past


def test_a_catch_up_burst_keeps_the_wall_spacing_of_arrivals():
    """The issue's failure in numbers: 2.5 s behind, the simulation runs 25x real time to catch up,
    setpoints are read every 50 ms. Stamped when handled they are 1.25 s of sim time apart (lost signal);
    stamped on arrival, 50 ms."""
    p = Pacer(origin_s=0.0, max_catch_up_s=math.inf)
    handled, arrived = [], []
    wall, sim = 10.0, 7.5
    for _ in range(8):  # through the burst and back in step
        handled.append(sim)
        arrived.append(p.arrival_s(wall, sim))
        wall += 0.05
        sim = min(sim + 25 * 0.05, wall)
    assert sim == pytest.approx(wall)
    assert max(b - a for a, b in zip(handled, handled[1:])) > COM_OF_LOSS_T_S  # the invented gap
    assert max(b - a for a, b in zip(arrived, arrived[1:])) == pytest.approx(0.05)


# --- the input allowance -------------------------------------------------------------------------
def test_budget_bounds_datagrams_and_bytes_per_step_and_carries_a_long_datagrams_debt():
    b = RxBudget(datagrams_per_step=3, bytes_per_step=100, datagrams_left=3, bytes_left=100)
    for _ in range(3):
        assert b.allows()
        b.spend(10)
    assert not b.allows() and b.used_up == 1
    b.refill()
    assert b.allows() and b.bytes_left == 100
    b.spend(350)  # one long datagram: read whole, 250 bytes of debt
    assert not b.allows()
    b.refill()
    b.refill()
    assert not b.allows() and b.bytes_left == -50
    b.refill()
    assert b.allows() and b.bytes_left == 50


# --- the Server loop with an injected clock ----------------------------------------------------------
class FakeClock:
    def __init__(self) -> None:
        self.t = 1000.0

    def __call__(self) -> float:
        return self.t


class ScheduledLink:
    """A UdpLink stand-in: datagrams that 'arrive' at given wall times, read within the budget."""

    def __init__(self, link_id: str, clock: FakeClock, schedule: list[tuple[float, bytes]]):
        self.id = link_id
        self.clock = clock
        self.schedule = sorted(schedule, key=lambda e: e[0])
        self.latch = PartnerLatch(("127.0.0.1", 14540))
        self.sock = None
        self.sent = bytearray()

    def recv_batch(self, budget: RxBudget):
        out = []
        while self.schedule and self.schedule[0][0] <= self.clock() and budget.allows():
            _, data = self.schedule.pop(0)
            budget.spend(len(data))
            out.append((data, CLIENT))
        return out

    def send(self, data: bytes) -> None:
        self.sent += data

    def close(self) -> None:
        pass


class FakeWaitServer(Server):
    """Waiting advances the injected clock instead of sleeping in select()."""

    def _wait(self, timeout_s: float) -> None:
        self.clock.t += max(timeout_s, 1e-6)
        self._pump_in()


def _fly(slow_wall_s: tuple[float, float], slow_step_s: float, fast_step_s: float = 1e-5,
         stream_until_s: float = math.inf, sim_end_s: float = 9.0, max_catch_up_s: float = MAX_CATCH_UP_S,
         stamp_on_arrival: bool = True, on_world=None) -> tuple[World, Server]:
    """A quad armed in OFFBOARD on a 20 Hz hover stream; each physics step costs `slow_step_s` of wall
    time in the wall window `slow_wall_s` (a flood, a stall) and `fast_step_s` elsewhere."""
    clock = FakeClock()
    t0 = clock.t
    world = World(WorldConfig(robot="quad", links={"companion": "onboard"}))
    if on_world is not None:
        on_world(world)
    cli = M.MAVLink(None, 255, 190)
    sp = lambda: cli.set_position_target_local_ned_encode(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x09F8, 0, 0, -1.0,
                                                         0, 0, 0, 0, 0, 0, 0, 0).pack(cli)
    schedule = [(t0 + 0.05 * k, sp()) for k in range(400) if 0.05 * k < stream_until_s]
    schedule.append((t0 + 0.3, cli.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0).pack(cli)))
    schedule.append((t0 + 0.4, cli.command_long_encode(1, 1, M.MAV_CMD_DO_SET_MODE, 0, 1, 6, 0, 0, 0, 0, 0).pack(cli)))
    link = ScheduledLink("companion", clock, schedule)
    server = FakeWaitServer(world, {"companion": link}, clock=clock)
    server.pacer.max_catch_up_s = max_catch_up_s
    if not stamp_on_arrival:  # the behaviour before: stamped with the sim time that handled it
        server.pacer.arrival_s = lambda wall_s, sim_s: sim_s
    real_step = world.step

    def costly_step() -> None:
        real_step()
        lo, hi = slow_wall_s
        clock.t += slow_step_s if lo <= clock.t - t0 < hi else fast_step_s

    world.step = costly_step
    server.run(sim_end_s)
    return world, server


def _lost(world: World) -> list[str]:
    return [e.text for e in world.autopilot.commander.events if "offboard signal lost" in e.text]


def test_the_injected_overload_gives_the_false_failsafe_when_stamped_on_handling():
    """The scenario is the issue's: 0.15x real time for 3 s, then a catch-up burst. Stamped with the
    sim time that handles them (the old rule), the unbroken stream looks lost."""
    world, server = _fly((2.0, 5.0), 7e-3, max_catch_up_s=math.inf, stamp_on_arrival=False)
    assert server.stats.min_rtf < 0.2 and server.stats.slips == 0
    assert _lost(world)


@pytest.mark.parametrize("max_catch_up_s", [MAX_CATCH_UP_S, math.inf])
def test_an_overload_and_its_catch_up_burst_cause_no_failsafe(max_catch_up_s):
    world, server = _fly((2.0, 5.0), 7e-3, max_catch_up_s=max_catch_up_s)
    c = world.autopilot.commander
    assert not _lost(world), _lost(world)
    assert c.armed and c.mode == "OFFBOARD" and not c.failsafe
    assert world.truth().pos_nwu_m[2] > 0.8  # hovering at 1 m, as the stream asks
    if math.isfinite(max_catch_up_s):
        assert server.stats.slips >= 1 and server.stats.slipped_s > 1.0  # 2.55 s behind: the rest slipped
        assert server.stats.max_lag_s <= max_catch_up_s + 0.01
    assert server.stats.behind_warnings >= 1


def test_a_real_stop_during_an_overload_is_still_detected_in_sim_time():
    """The client dies at wall 3 s while the simulation runs at 0.15x: the failsafe fires within
    COM_OF_LOSS_T of the last arrival stamp, which is at most MAX_CATCH_UP_S ahead of the sim time
    that handled it."""
    handled: list[tuple[float, float]] = []  # (sim time handled at, arrival stamp) of each datagram
    world, server = _fly((2.0, 6.0), 7e-3, stream_until_s=3.0, on_world=lambda w: _record_handling(w, handled))
    lost = [e for e in world.autopilot.commander.events if "offboard signal lost" in e.text]
    assert len(lost) == 1
    last_sp = world.autopilot.offboard
    handled_at, stamp = handled[-1]
    assert stamp == last_sp.t_s and stamp > handled_at + 0.3  # read while the simulation was behind
    assert lost[0].t_s == pytest.approx(stamp + COM_OF_LOSS_T_S, abs=0.011)  # the commander runs at 100 Hz
    assert lost[0].t_s - handled_at <= MAX_CATCH_UP_S + COM_OF_LOSS_T_S + 0.011
    assert world.autopilot.commander.failsafe


def _record_handling(world: World, out: list) -> None:
    real = world.mavlink_in

    def mavlink_in(data, link_id="companion", arrival_t_s=None):
        out.append((world.t_s, arrival_t_s))
        return real(data, link_id, arrival_t_s)

    world.mavlink_in = mavlink_in


def test_input_per_step_is_bounded_and_the_rest_waits():
    """600 datagrams arrive at once: a step reads at most RX_DATAGRAMS_PER_STEP of them."""
    clock = FakeClock()
    world = World(WorldConfig(robot="quad", links={"companion": "onboard"}))
    cli = M.MAVLink(None, 255, 190)
    hb = cli.heartbeat_encode(6, 8, 0, 0, 4).pack(cli)
    link = ScheduledLink("companion", clock, [(clock.t + 0.0005, hb)] * 600)
    server = FakeWaitServer(world, {"companion": link}, clock=clock)
    real_step = world.step

    def step() -> None:
        real_step()
        clock.t += 1e-5

    world.step = step
    per_step = server.budgets["companion"].datagrams_per_step
    server.run(0.010)
    assert world.endpoint.links["companion"].stats.rx_messages == 10 * per_step
    assert len(link.schedule) == 600 - 10 * per_step
    assert server.stats.rx_throttled_steps == 10


def test_the_endpoint_stamps_setpoints_and_link_activity_on_arrival():
    world = World(WorldConfig(robot="quad", links={"companion": "onboard"}))
    cli = M.MAVLink(None, 255, 190)
    sp = cli.set_position_target_local_ned_encode(0, 1, 1, M.MAV_FRAME_LOCAL_NED, 0x09F8, 0, 0, -1.0,
                                                  0, 0, 0, 0, 0, 0, 0, 0).pack(cli)
    world.advance(0.1)
    assert world.mavlink_in(sp, "companion", arrival_t_s=0.6) == 1
    assert world.autopilot.offboard.t_s == pytest.approx(0.6)
    assert world.endpoint.links["companion"].last_rx_s == pytest.approx(0.6)
    assert world.autopilot.commander.offboard_signal_ok(1.6) and not world.autopilot.commander.offboard_signal_ok(1.61)
    world.mavlink_in(sp, "companion")  # no arrival given: the sim time that handles it (lockstep)
    assert world.autopilot.offboard.t_s == pytest.approx(0.1)
    assert world.autopilot.commander.offboard_signal_ok(1.6)  # the newer stamp stands


# --- UdpLink on loopback sockets (delivery on loopback is synchronous: deterministic) -------------------
@pytest.fixture
def udp_link():
    import socket

    from sim_bridge.serve import UdpLink

    link = UdpLink("companion", ("127.0.0.1", 0), ("127.0.0.1", 9), "--mavlink-bind")
    peers = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(2)]
    for p in peers:
        p.bind(("127.0.0.1", 0))
    yield link, peers[0], peers[1]
    link.close()
    for p in peers:
        p.close()


def test_past_the_allowance_the_partners_datagrams_are_kept_and_a_strangers_dropped(udp_link):
    from sim_bridge.serve import RX_DATAGRAMS_PER_STEP

    link, partner, stranger = udp_link
    link.latch.handled(partner.getsockname(), 1, 0.0)
    for i in range(10):
        stranger.sendto(b"s%d" % i, link.local)
    for i in range(3):
        partner.sendto(b"p%d" % i, link.local)
    for i in range(10):
        stranger.sendto(b"t%d" % i, link.local)
    budget = RxBudget()
    first = link.recv_batch(budget)
    assert [d for d, _ in first] == [b"s%d" % i for i in range(RX_DATAGRAMS_PER_STEP)]  # FIFO, as PX4
    assert [d for d, _ in link.backlog] == [b"p0", b"p1", b"p2"]
    assert link.overload_dropped == 20 - RX_DATAGRAMS_PER_STEP
    assert link.recv_batch(budget) == []  # this step's allowance is used up
    budget.refill()
    assert [d for d, _ in link.recv_batch(budget)] == [b"p0", b"p1", b"p2"]  # the next step: the partner's
    assert not link.backlog


def test_before_a_partner_latched_nothing_is_read_past_the_allowance(udp_link):
    link, a, _ = udp_link
    for i in range(10):
        a.sendto(b"x%d" % i, link.local)
    budget = RxBudget()
    assert len(link.recv_batch(budget)) == RxBudget().datagrams_per_step
    assert link.overload_dropped == 0 and not link.backlog
    budget.refill()
    assert len(link.recv_batch(budget)) == RxBudget().datagrams_per_step  # the rest waited in the socket


def test_kernel_drops_and_truncation_are_counted(udp_link):
    import sys

    from sim_bridge.serve import RX_DATAGRAM_MAX_BYTES

    link, a, _ = udp_link
    a.sendto(b"\xfd" * 9000, link.local)
    (data, _), = link.recv_batch(RxBudget(bytes_per_step=100_000, bytes_left=100_000))
    assert len(data) == RX_DATAGRAM_MAX_BYTES and link.truncated == 1  # cut where PX4's buffer ends
    for _ in range(3000):  # far more than the default socket buffer holds
        a.sendto(b"y" * 20, link.local)
    budget = RxBudget(datagrams_per_step=5000, datagrams_left=5000, bytes_per_step=10**6, bytes_left=10**6)
    got = link.recv_batch(budget)
    a.sendto(b"z", link.local)  # the count rides on the next datagram queued after the drops
    assert link.recv_batch(budget) == [(b"z", a.getsockname())]
    if sys.platform.startswith("linux"):
        assert link.kernel_dropped == 3000 - len(got) > 0
