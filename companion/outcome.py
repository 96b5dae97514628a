"""How a companion run ended, as a pure function: what was observed -> why it ended, exit code, reason.

The exit codes are the documented contract of `arq-companion run` (docs/companion.md):
  0 completed; 5 ended without completing (mission failure, e.g. a stale pose or an already armed
  vehicle; no impact in a wall mission; over the time limit); 1 a crash (Python's own, never
  returned here); 2 bad input (UserError, handled by arq_contracts.cli); 3 the autopilot refused or
  never acknowledged a command; 4 MAVLink link lost; 6 the run ended in the air and the vehicle did
  not come down within the safe landing's wait (companion/safe_landing.py): still ARMED in the air;
  130/143 SIGINT/SIGTERM (128 + the signal).
When several facts hold, the first of this order decides: the operator's signal, the link, still
armed in the air, a refused command, the time limit, the mission's own failure, not completed.
Code 6 keeps the cause in its reason ("<cause>; <what the landing did>").
"""
from __future__ import annotations

import signal
from dataclasses import dataclass
from enum import Enum, IntEnum

from companion.safe_landing import LandingReport, VehicleAtExit


class ExitCode(IntEnum):
    OK = 0
    CRASH = 1  # an uncaught exception: a supervisor (systemd) tells a crash from an outcome by it
    BAD_INPUT = 2
    REFUSED = 3
    LINK_LOST = 4
    INCOMPLETE = 5
    AIRBORNE = 6  # the run ended in the air and the safe landing did not bring the vehicle down
    SIGINT = 128 + signal.SIGINT
    SIGTERM = 128 + signal.SIGTERM


class EndKind(Enum):
    """Why a run ended (the input a terminal-failure policy acts on)."""

    COMPLETED = "completed"
    INTERRUPTED = "interrupted"  # SIGINT/SIGTERM from the operator
    LINK_LOST = "link lost"
    COMMAND_FAILED = "command failed"  # refused or never acknowledged
    TIMED_OUT = "timed out"  # the shell's max_duration_s
    MISSION_FAILED = "mission failed"  # the core's own failure (stale pose, armed vehicle, no landing, ...)
    INCOMPLETE = "incomplete"  # done without failure, but not completed (e.g. no impact in a wall mission)
    AIRBORNE = "left airborne"  # any of the above but a signal or the link, and the vehicle is still armed in the air


@dataclass(frozen=True)
class RunFacts:
    """What the shell observed at the end of a run."""

    mission: str
    completed: bool = False  # CompanionCore.completed
    mission_failure: str | None = None  # CompanionCore.failure
    command_failures: tuple[str, ...] = ()  # OffboardSession.failures
    link_silent_s: float | None = None  # the link was judged lost after this long without a message
    timed_out_after_s: float | None = None  # the run was stopped at this time limit
    stopped_by: signal.Signals | None = None  # SIGINT or SIGTERM
    at_exit: VehicleAtExit = VehicleAtExit()  # the autopilot's last report
    took_off: bool = False  # this companion armed and flew the vehicle (CompanionCore.took_off)
    landing: LandingReport | None = None  # the safe landing, if the run ended in the air


@dataclass(frozen=True)
class RunEnding:
    kind: EndKind
    code: ExitCode
    reason: str  # one line for the operator; "" when completed


def link_lost_reason(silent_s: float) -> str:
    """The one wording of a lost link: `[link].link_loss_s` of silence ends the run (docs/companion.md)."""
    return (f"MAVLink link lost: nothing from the autopilot for {silent_s:.1f} s; setpoint stream stopped, "
            "PX4's offboard-loss failsafe (COM_OF_LOSS_T, then COM_OBL_RC_ACT) takes over")


def landing_text(r: LandingReport) -> str:
    asked = ", ".join(dict.fromkeys(a.upper() for a in r.actions)) or "nothing"
    return f"safe landing: {r.outcome.value} after {r.duration_s:.1f} s (asked for {asked})"


def left_armed_in_air(f: RunFacts) -> bool:
    """The companion exits leaving a vehicle it flew armed in the air (the JSON's `armed_in_air`)."""
    return f.took_off and f.at_exit.armed_in_air


def vehicle_text(v: VehicleAtExit) -> str:
    """One line for the operator when the companion exits with the vehicle armed in the air ("" otherwise)."""
    if not v.armed_in_air:
        return ""
    where = f", z {v.height_m:.2f} m" if v.height_m is not None else ""
    return f"WARNING: the vehicle is still ARMED and in the air ({v.mode or 'mode unknown'}{where}): take over"


def run_ending(f: RunFacts) -> RunEnding:
    """The one exit-code policy (see module docstring for the order)."""
    end = _cause(f)
    if end.kind not in (EndKind.INTERRUPTED, EndKind.LINK_LOST) and f.took_off and f.at_exit.armed_in_air:
        done = f"; {landing_text(f.landing)}" if f.landing is not None else ""
        return RunEnding(EndKind.AIRBORNE, ExitCode.AIRBORNE, f"{end.reason or 'run ended'}{done}")
    return end


def _cause(f: RunFacts) -> RunEnding:
    if f.stopped_by is not None:
        sig = signal.Signals(f.stopped_by)
        if sig not in (signal.SIGINT, signal.SIGTERM):
            raise ValueError(f"only SIGINT and SIGTERM stop a run, got {sig.name}")
        return RunEnding(EndKind.INTERRUPTED, ExitCode(128 + sig), f"stopped by {sig.name}")
    if f.link_silent_s is not None:
        return RunEnding(EndKind.LINK_LOST, ExitCode.LINK_LOST, link_lost_reason(f.link_silent_s))
    if f.command_failures:
        return RunEnding(EndKind.COMMAND_FAILED, ExitCode.REFUSED, f.command_failures[0])
    if f.timed_out_after_s is not None:
        return RunEnding(EndKind.TIMED_OUT, ExitCode.INCOMPLETE, f"mission exceeded {f.timed_out_after_s:g} s")
    if f.mission_failure:
        return RunEnding(EndKind.MISSION_FAILED, ExitCode.INCOMPLETE, f.mission_failure)
    if not f.completed:
        return RunEnding(EndKind.INCOMPLETE, ExitCode.INCOMPLETE, f"mission {f.mission} ended without completing")
    return RunEnding(EndKind.COMPLETED, ExitCode.OK, "")
