"""The real-time shell around CompanionCore: `arq-companion run`.

Owns the clock (DESIGN.md s.5): every input is stamped with time.monotonic() on arrival; the core
is stepped at the configured rate (250 Hz) on an absolute schedule (no drift), its setpoints and
requests go out through the OffboardSession, and everything is logged:
  LOG_DIR/<stamp>-<mission>/flight.tlog   both directions of the MAVLink link (mavlogdump.py reads it)
  LOG_DIR/<stamp>-<mission>/signals.csv   the companion's own signals, flushed at least every second
Faults: a refused or unacknowledged command -> stop, one line naming it, exit 3; the autopilot
silent for link_loss_s -> stop streaming (PX4's COM_OF_LOSS_T failsafe takes over), report, exit 4;
SIGINT/SIGTERM -> ask PX4 for HOLD (leave OFFBOARD for its own position hold), close the logs, print
the summary, exit 130/143. Hall data stopping is handled inside the core (IMU fallback + warning).
"""
from __future__ import annotations

import math
import signal
import sys
import time
from pathlib import Path

from arq_contracts.errors import UserError

# 1 is left to Python's own crash exit, so a supervisor (systemd) can tell a crash from an outcome
EXIT_OK, EXIT_INCOMPLETE, EXIT_REFUSED, EXIT_LINK_LOST = 0, 5, 3, 4


class _Stop(Exception):
    def __init__(self, signum: int):
        self.signum = signum


def _warn(msg: str) -> None:
    print(f"arq-companion: warning: {msg}", file=sys.stderr, flush=True)


def run_mission(mavlink_url: str, hall_url: str, config, mission: str, log_dir: str | Path,
                max_duration_s: float = 600.0, verbose: bool = True) -> tuple[int, dict]:
    """Fly `mission` in real time. Returns (exit code, summary dict per DESIGN.md s.6)."""
    from companion.core import CompanionCore
    from companion.logs import SignalCsv, TlogWriter, make_log_dir
    from companion.mavlink.link import MavlinkTransport, parse_url
    from companion.mavlink.session import OffboardSession
    from arq_contracts.types import StampedHallFrame

    parse_url(mavlink_url)  # URL errors before anything is opened
    cfg = config
    base = make_log_dir(log_dir)
    run_dir = base / time.strftime(f"%Y%m%d-%H%M%S-{mission}")
    k = 1
    while run_dir.exists():
        run_dir = base / time.strftime(f"%Y%m%d-%H%M%S-{mission}-{k}")
        k += 1
    run_dir.mkdir(parents=True)
    tlog = TlogWriter(run_dir / "flight.tlog", cfg.log.flush_s)
    csv = SignalCsv(run_dir / "signals.csv", cfg.log.flush_s)
    hall = None
    transport = None
    code = EXIT_OK
    reason = ""
    core = CompanionCore(cfg, mission)
    old_handlers = {}
    t0 = time.monotonic()

    def clock() -> float:
        """Mission time [s]: the monotonic clock from the start of this run (impact times are reported in it)."""
        return time.monotonic() - t0

    def on_signal(signum, frame):
        raise _Stop(signum)

    try:
        for s in (signal.SIGINT, signal.SIGTERM):
            old_handlers[s] = signal.signal(s, on_signal)
        if core.detector_kind == "hall":
            from companion.hall.link import HallLink

            hall = HallLink(hall_url).start(require_connection=True)
        key = bytes.fromhex(cfg.link.signing_key_hex) if cfg.link.signing_key_hex else None
        transport = MavlinkTransport(mavlink_url, cfg.link.system_id, cfg.link.component_id, tlog, key)
        hb = transport.wait_autopilot(cfg.link.connect_timeout_s, cfg.link.target_system)
        sess = OffboardSession(transport.mav, cfg)
        sess.tc = hb.get_srcComponent() if cfg.link.target_component == 0 else sess.tc
        sess.receive(clock(), hb)
        for m in sess.stream_requests():
            transport.send(m)
        if verbose:
            print(f"arq-companion: autopilot {hb.get_srcSystem()}/{hb.get_srcComponent()} on {mavlink_url}; "
                  f"mission {mission}; logs in {run_dir}", file=sys.stderr, flush=True)
        period = 1.0 / cfg.control.rate_hz
        t_start = clock()
        t_next = t_start
        while True:
            now = clock()
            for msg in transport.recv():
                sess.receive(now, msg)
            frames = tuple(StampedHallFrame(f.t_s - t0, f.frame) for f in hall.poll()) if hall is not None else ()
            if sess.link_lost(now):
                # Stop streaming: PX4 notices the missing setpoints (COM_OF_LOSS_T) and runs its failsafe.
                code, reason = EXIT_LINK_LOST, _link_lost_reason(now - sess.tel.t_last_s)
                break
            t_cycle0 = time.perf_counter()
            out = core.step(now, sess.inputs(frames))
            cycle_us = (time.perf_counter() - t_cycle0) * 1e6
            for w in out.warnings:
                _warn(w)
            for ev in out.impacts:
                if verbose:
                    print(f"arq-companion: impact at t={ev.t_s:.3f} s, direction_nwu="
                          f"({ev.direction_nwu[0]:+.2f}, {ev.direction_nwu[1]:+.2f}, {ev.direction_nwu[2]:+.2f}), "
                          f"{ev.speed_m_s:.2f} m/s ({ev.source.value})", file=sys.stderr, flush=True)
            for m in sess.apply(now, out) + sess.due(now):
                transport.send(m)
            sig = dict(core.signals)
            sig["cycle_us"] = cycle_us
            csv.write(now, sig)
            if sess.failures:
                code, reason = EXIT_REFUSED, sess.failures[0]
                break
            if out.done:
                if core.failure and core.pose_stale and not _link_alive(transport, sess, clock, cfg.link.link_loss_s):
                    # the pose went stale because nothing at all arrives: that is the link, not the estimator
                    code, reason = EXIT_LINK_LOST, _link_lost_reason(clock() - (sess.tel.t_last_s or 0.0))
                elif core.failure:
                    code, reason = EXIT_INCOMPLETE, core.failure
                elif not core.completed:
                    code, reason = EXIT_INCOMPLETE, f"mission {mission} ended without completing"
                break
            if now - t_start > max_duration_s:
                code, reason = EXIT_INCOMPLETE, f"mission exceeded {max_duration_s:g} s"
                for m in sess.apply(now, _hold_outputs(), stream=False):
                    transport.send(m)
                break
            t_next += period
            delay = t_next - clock()
            if delay > 0:
                time.sleep(delay)
            else:
                t_next = clock()  # overran: do not try to catch up with a burst
    except _Stop as stop:
        code = 130 if stop.signum == signal.SIGINT else 143
        reason = f"stopped by {signal.Signals(stop.signum).name}"
        if transport is not None and 'sess' in locals():
            _leave_offboard(transport, sess, clock)
    finally:
        for s, h in old_handlers.items():
            signal.signal(s, h)
        if hall is not None:
            hall.stop()
        if transport is not None:
            transport.close()
        tlog.close()
        csv.close()
    summary = core.summary()
    summary["log_dir"] = str(run_dir)
    if reason:
        summary["reason"] = reason
    return code, summary


def _link_alive(transport, sess, clock, wait_s: float) -> bool:
    """After the pose went stale: does anything still arrive within wait_s (streams run at 10-100 Hz)?

    Nothing is streamed meanwhile (the core has stopped and asked for HOLD).
    """
    deadline = clock() + wait_s
    while clock() < deadline:
        msgs = transport.recv()
        for msg in msgs:
            sess.receive(clock(), msg)
        if msgs:
            return True
        time.sleep(0.01)
    return False


def _link_lost_reason(silent_s: float) -> str:
    return (f"MAVLink link lost: nothing from the autopilot for {silent_s:.1f} s; setpoint stream stopped, "
            "PX4's offboard-loss failsafe takes over")


def _hold_outputs():
    from arq_contracts.types import CoreOutputs, Request

    return CoreOutputs(requests=(Request.HOLD,))


def _leave_offboard(transport, sess, clock) -> None:
    """On SIGINT/SIGTERM in flight: ask for HOLD (PX4 position hold) and wait briefly for the ACK."""
    st = sess.tel.status()
    if st is None or not st.armed:
        return
    for m in sess.apply(clock(), _hold_outputs(), stream=False):
        transport.send(m)
    deadline = clock() + 1.0
    while clock() < deadline and sess.pending:
        for msg in transport.recv():
            sess.receive(clock(), msg)
        time.sleep(0.01)


def cli_run(args) -> int:
    from arq_contracts.cli import print_json
    from companion.config import load_config
    from companion.mavlink.link import parse_url

    parse_url(args.mavlink)
    if not args.hall:
        raise UserError("--hall: empty URL")
    cfg = load_config(args.config)
    code, summary = run_mission(args.mavlink, args.hall, cfg, args.mission, args.log, verbose=not args.json)
    reason = summary.pop("reason", "")
    if code in (EXIT_REFUSED, EXIT_LINK_LOST) or (code != 0 and reason):
        print(f"arq-companion: {reason}", file=sys.stderr, flush=True)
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
