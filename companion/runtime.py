"""The real-time shell around CompanionCycle: `arq-companion run`.

Owns the clock (docs/companion.md): mission time is the monotonic clock from the start of the run
(companion/clock.py; injected, so tests can drive it by hand); every input is stamped with it on
arrival; the cycle (companion/cycle.py) is stepped at the configured rate (250 Hz) on an absolute
schedule (no drift), and everything is logged:
  LOG_DIR/<stamp>-<mission>/flight.tlog   both directions of the MAVLink link (mavlogdump.py reads it)
  LOG_DIR/<stamp>-<mission>/signals.csv   the companion's own signals, flushed at least every second
Faults: a refused or unacknowledged command -> stop, one line naming it, exit 3; the autopilot
silent for link_loss_s -> stop streaming (PX4's COM_OF_LOSS_T failsafe takes over), report, exit 4;
SIGINT/SIGTERM -> ask PX4 for HOLD (leave OFFBOARD for its own position hold), close the logs, print
the summary, exit 130/143. Hall faults are handled inside the core (health, arbiter, IMU fallback).
Whatever else ends a run with the vehicle in the air (a failure, the time limit, a refused command
while telemetry still arrives, an exception in the loop) is handed to the terminal-failure policy,
companion/safe_landing.py: LAND, wait for the disarm (bounded), escalate, never disarm in the air;
if the vehicle is still armed in the air at the end the last line says so, exit 6.
The exit code is decided from what was observed by companion/outcome.py.
"""
from __future__ import annotations

import argparse
import dataclasses
import math
import signal
import sys
import time
from contextlib import ExitStack, closing, contextmanager
from pathlib import Path
from typing import Callable, Iterator

from arq_contracts.errors import UserError
from arq_contracts.types import Request
from companion.clock import Clock, MonotonicClock
from companion.config import CompanionConfig
from companion.core import CompanionCore
from companion.cycle import CompanionCycle, CycleResult
from companion.logs import SignalCsv, TlogWriter, make_log_dir
from companion.outcome import RunFacts, landing_text, left_armed_in_air, run_ending, vehicle_text
from companion.safe_landing import SafeLandingConfig, VehicleAtExit, airborne

HOLD_ACK_WAIT_S = 1.0  # on SIGINT/SIGTERM: how long to wait for the autopilot to acknowledge HOLD
POLL_S = 0.01  # input polling period while waiting outside the control loop


class _Stop(BaseException):  # as KeyboardInterrupt: no `except Exception` on the way may swallow it
    def __init__(self, signum: int):
        self.signum = signum


@contextmanager
def _stop_on_signals() -> Iterator[None]:
    """SIGINT/SIGTERM raise _Stop inside the block (so the flight can leave OFFBOARD); handlers restored after."""
    def on_signal(signum, frame):
        raise _Stop(signum)

    old = {}
    try:
        for s in (signal.SIGINT, signal.SIGTERM):
            old[s] = signal.signal(s, on_signal)
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def _warn(msg: str) -> None:
    print(f"arq-companion: warning: {msg}", file=sys.stderr, flush=True)


def run_mission(mavlink_url: str, hall_url: str, config: CompanionConfig, mission: str, log_dir: str | Path,
                max_duration_s: float = 600.0, verbose: bool = True, mocap_url: str | None = None) -> tuple[int, dict]:
    """Fly `mission` in real time. Returns (exit code, summary dict per docs/companion.md).
    mocap_url: a motion-capture input whose poses are forwarded to PX4 (companion/mocap.py)."""
    from companion.mavlink.link import parse_url

    parse_url(mavlink_url)  # URL errors before anything is opened
    run_dir = _new_run_dir(log_dir, mission)
    core = CompanionCore(config, mission)
    with ExitStack() as stack:
        tlog = stack.enter_context(closing(TlogWriter(run_dir / "flight.tlog", config.log.flush_s)))
        csv = stack.enter_context(closing(SignalCsv(run_dir / "signals.csv", config.log.flush_s)))
        clock = MonotonicClock()  # mission time from here (impact times are reported in it)
        links = stack.enter_context(ExitStack())  # closed after the signal handlers are restored
        cycle: CompanionCycle | None = None
        with _stop_on_signals():
            try:
                cycle, hb = _connect(links, core, config, mavlink_url, hall_url, clock, tlog, mocap_url)
                if verbose:
                    print(f"arq-companion: autopilot {hb.get_srcSystem()}/{hb.get_srcComponent()} on {mavlink_url}; "
                          f"mission {mission}; logs in {run_dir}", file=sys.stderr, flush=True)
                facts = run_flight(cycle, clock, max_duration_s, _cycle_logger(csv, verbose))
            except _Stop as stop:
                if cycle is not None:
                    _leave_offboard(cycle, clock)
                facts = RunFacts(mission, core.completed, core.failure, stopped_by=signal.Signals(stop.signum),
                                 at_exit=_at_exit(cycle), took_off=core.took_off)
    ending = run_ending(facts)
    summary = core.summary()
    summary["log_dir"] = str(run_dir)
    summary["armed_in_air"] = left_armed_in_air(facts)
    summary["vehicle"] = facts.at_exit.to_json()
    summary["safe_landing"] = _landing_json(facts)
    if ending.reason:
        summary["reason"] = ending.reason
    return int(ending.code), summary


def _at_exit(cycle: CompanionCycle | None) -> VehicleAtExit:
    if cycle is None:
        return VehicleAtExit()
    tel = cycle.session.tel
    return VehicleAtExit.of(tel.status(), tel.vehicle())


def _landing_json(facts: RunFacts) -> dict | None:
    r = facts.landing
    if r is None:
        return None
    return {"outcome": r.outcome.value, "duration_s": round(r.duration_s, 3), "actions": list(r.actions)}


def _new_run_dir(log_dir: str | Path, mission: str) -> Path:
    """LOG_DIR/<date>-<time>-<mission>[-k]/, created (UserError if LOG_DIR cannot be)."""
    base = make_log_dir(log_dir)
    run_dir = base / time.strftime(f"%Y%m%d-%H%M%S-{mission}")
    k = 1
    while run_dir.exists():
        run_dir = base / time.strftime(f"%Y%m%d-%H%M%S-{mission}-{k}")
        k += 1
    run_dir.mkdir(parents=True)
    return run_dir


def _connect(links: ExitStack, core: CompanionCore, cfg: CompanionConfig, mavlink_url: str, hall_url: str,
             clock: Clock, tlog: TlogWriter, mocap_url: str | None = None) -> tuple[CompanionCycle, object]:
    """Open the Hall link (Hall detector only) and the MAVLink link into `links`, wait for the autopilot.

    Returns the opened CompanionCycle and the autopilot's first heartbeat.
    """
    from companion.hall.link import HallLink
    from companion.mavlink.link import MavlinkTransport
    from companion.mavlink.session import OffboardSession

    hall = None
    if core.detector_kind == "hall":
        hall = HallLink(hall_url, clock=clock.now_s).start(require_connection=True)
        links.callback(hall.stop)
    mocap = None
    if mocap_url:  # before the autopilot: a wrong URL or a busy port fails at once
        from companion.mocap import MocapRelay, open_source

        mocap = MocapRelay(open_source(mocap_url, clock.now_s))
        links.callback(mocap.close)
    key = bytes.fromhex(cfg.link.signing_key_hex) if cfg.link.signing_key_hex else None
    port = links.enter_context(MavlinkTransport(mavlink_url, cfg.link.system_id, cfg.link.component_id, tlog, key))
    hb = port.wait_autopilot(cfg.link.connect_timeout_s, cfg.link.target_system)
    session = OffboardSession(port.mav, cfg)
    if cfg.link.target_component == 0:
        session.tc = hb.get_srcComponent()
    cycle = CompanionCycle(core, session, port, hall, mocap)
    cycle.open(clock.now_s(), hb)
    return cycle, hb


def run_flight(cycle: CompanionCycle, clock: Clock, max_duration_s: float,
               on_cycle: Callable[[CycleResult], None] = lambda res: None) -> RunFacts:
    """`fly`, then the terminal-failure policy: `land_if_airborne`, also after an exception in the
    loop (landed first if we flew it, then re-raised: exit 1)."""
    try:
        facts = fly(cycle, clock, max_duration_s, on_cycle)
    except Exception:
        _land_after_crash(cycle, clock)
        raise
    return land_if_airborne(cycle, clock, facts)


def fly(cycle: CompanionCycle, clock: Clock, max_duration_s: float,
        on_cycle: Callable[[CycleResult], None] = lambda res: None) -> RunFacts:
    """Step `cycle` at the control rate on `clock` until the run ends; what ended it, as RunFacts.

    The schedule is absolute (t_start + k * period, no drift); an overrun restarts it from now
    instead of catching up with a burst. `on_cycle` sees every cycle that stepped the core. A run
    that ends in the air is not landed here: `land_if_airborne` does that.
    """
    core, session = cycle.core, cycle.session
    cfg = session.cfg
    period_s = 1.0 / cfg.control.rate_hz
    t_start = t_next = clock.now_s()
    link_silent_s = timed_out_after_s = None
    while True:
        res = cycle.step(clock.now_s())
        if res.link_lost:
            link_silent_s = res.link_silent_s
            break
        on_cycle(res)
        if session.failures:
            break
        if res.outputs.done:
            # wait only for the rest of link_loss_s: the pose timeout already ran (a full link_loss_s more
            # reported "1.5 s" where the docs say 1)
            silent_s = clock.now_s() - (session.tel.t_last_s or 0.0)
            if core.failure and core.pose_stale and not _link_alive(cycle, clock, cfg.link.link_loss_s - silent_s):
                # the pose went stale because nothing at all arrives: that is the link, not the estimator
                link_silent_s = clock.now_s() - (session.tel.t_last_s or 0.0)
            break
        if res.t_s - t_start > max_duration_s:
            timed_out_after_s = max_duration_s
            break
        t_next += period_s
        delay = t_next - clock.now_s()
        if delay > 0:
            clock.sleep_s(delay)
        else:
            t_next = clock.now_s()  # overran: do not try to catch up with a burst
    return RunFacts(core.mission_name, core.completed, core.failure, tuple(session.failures), link_silent_s,
                    timed_out_after_s, at_exit=_at_exit(cycle), took_off=core.took_off)


def land_if_airborne(cycle: CompanionCycle, clock: Clock, facts: RunFacts,
                     cfg: SafeLandingConfig | None = None) -> RunFacts:
    """The terminal-failure policy (companion/safe_landing.py) for a run that ended in the air.

    Runs only for a vehicle this companion flew, whose link still works (a lost link leaves it to
    PX4's failsafe) and that an operator did not stop; returns the facts with the landing's report
    and the vehicle's state after it.
    """
    st = cycle.session.tel.status()
    if facts.stopped_by is not None or facts.link_silent_s is not None or not cycle.core.took_off or not airborne(st):
        return facts
    if cycle.core.m.failure is None and facts.timed_out_after_s is None and not facts.command_failures:
        _warn("run ended in the air: landing")  # the reasons above are warned by their own messages
    report = cycle.safe_land(clock, cfg)
    _warn(landing_text(report))
    return dataclasses.replace(facts, at_exit=_at_exit(cycle), landing=report)


def _land_after_crash(cycle: CompanionCycle, clock: Clock) -> None:
    """After an exception in the loop: the safe landing if we flew it (a second error is not hidden by it)."""
    try:
        if cycle.core.took_off and airborne(cycle.session.tel.status()):
            _warn("exception in the control loop: landing")
            _warn(landing_text(cycle.safe_land(clock)))
        line = vehicle_text(_at_exit(cycle)) if cycle.core.took_off else ""
        if line:
            _warn(line)
    except Exception as exc:  # the original exception is the one to report
        _warn(f"safe landing after the crash failed too: {exc!r}")


def _cycle_logger(csv: SignalCsv, verbose: bool) -> Callable[[CycleResult], None]:
    """Per cycle: warnings (always) and impacts (verbose) on stderr, one row of signals.csv."""
    def log(res: CycleResult) -> None:
        out = res.outputs
        for w in out.warnings:
            _warn(w)
        if verbose:
            for ev in out.impacts:
                print(f"arq-companion: impact at t={ev.t_s:.3f} s, direction_nwu="
                      f"({ev.direction_nwu[0]:+.2f}, {ev.direction_nwu[1]:+.2f}, {ev.direction_nwu[2]:+.2f}), "
                      f"{ev.speed_m_s:.2f} m/s ({ev.source.value})", file=sys.stderr, flush=True)
        csv.write(res.t_s, out.signals, cycle_us=res.core_compute_s * 1e6)

    return log


def _link_alive(cycle: CompanionCycle, clock: Clock, wait_s: float) -> bool:
    """After the pose went stale: does anything still arrive within wait_s (streams run at 10-100 Hz)?

    Nothing is streamed meanwhile (the core has stopped and asked for LAND). wait_s <= 0: the link
    has been silent for link_loss_s already, so no.
    """
    deadline = clock.now_s() + wait_s
    while clock.now_s() < deadline:
        if cycle.receive(clock.now_s()):
            return True
        clock.sleep_s(POLL_S)
    return False


def _leave_offboard(cycle: CompanionCycle, clock: Clock) -> None:
    """On SIGINT/SIGTERM in flight: ask for HOLD (PX4 position hold) and wait briefly for the ACK."""
    st = cycle.session.tel.status()
    if st is None or not st.armed:
        return
    cycle.request(clock.now_s(), Request.HOLD)
    deadline = clock.now_s() + HOLD_ACK_WAIT_S
    while clock.now_s() < deadline and cycle.commands_pending:
        cycle.receive(clock.now_s())
        clock.sleep_s(POLL_S)


def cli_run(args: argparse.Namespace) -> int:
    from arq_contracts.cli import print_json
    from companion.config import load_config
    from companion.mavlink.link import parse_url

    parse_url(args.mavlink)
    if not args.hall:
        raise UserError("--hall: empty URL")
    cfg = load_config(args.config)
    code, summary = run_mission(args.mavlink, args.hall, cfg, args.mission, args.log, verbose=not args.json,
                                mocap_url=getattr(args, "mocap", None))
    reason = summary.pop("reason", "")
    if reason:  # only a run that did not complete has one
        print(f"arq-companion: {reason}", file=sys.stderr, flush=True)
    line = vehicle_text(VehicleAtExit(**summary["vehicle"])) if summary["armed_in_air"] else ""
    if line:  # never exit leaving the vehicle armed in the air without saying so, last
        print(f"arq-companion: {line}", file=sys.stderr, flush=True)
    if args.json:
        print_json(_finite(summary))
    else:
        print(f"mission {summary['mission']}: {'completed' if summary['completed'] else 'NOT completed'}")
        for imp in summary["impacts"]:
            d = imp["direction_nwu"]
            print(f"  impact t={imp['t_s']:.3f} s direction_nwu=({d[0]:+.2f}, {d[1]:+.2f}, {d[2]:+.2f}) "
                  f"speed {imp['speed_m_s']:.2f} m/s")
        p = summary["final_pos_nwu_m"]
        print(f"  final position NWU ({p[0]:.2f}, {p[1]:.2f}, {p[2]:.2f}) m; logs: {summary['log_dir']}")
    return code


def _finite(obj):
    """JSON has no NaN: unknown numbers become null."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: _finite(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_finite(v) for v in obj]
    return obj
