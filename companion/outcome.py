"""How a companion run ended, as a pure function: what was observed -> why it ended, exit code, reason.

The exit codes are the documented contract of `arq-companion run` (docs/companion.md):
  0 completed; 5 ended without completing (mission failure, e.g. a stale pose or an already armed
  vehicle; no impact in a wall mission; over the time limit); 1 a crash (Python's own, never
  returned here); 2 bad input (UserError, handled by arq_contracts.cli); 3 the autopilot refused or
  never acknowledged a command; 4 MAVLink link lost; 130/143 SIGINT/SIGTERM (128 + the signal).
When several facts hold, the first of this order decides: the operator's signal, the link, a
refused command, the time limit, the mission's own failure, not completed.
"""
from __future__ import annotations

import signal
from dataclasses import dataclass
from enum import Enum, IntEnum


class ExitCode(IntEnum):
    OK = 0
    CRASH = 1  # an uncaught exception: a supervisor (systemd) tells a crash from an outcome by it
    BAD_INPUT = 2
    REFUSED = 3
    LINK_LOST = 4
    INCOMPLETE = 5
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


@dataclass(frozen=True)
class RunEnding:
    kind: EndKind
    code: ExitCode
    reason: str  # one line for the operator; "" when completed


def link_lost_reason(silent_s: float) -> str:
    return (f"MAVLink link lost: nothing from the autopilot for {silent_s:.1f} s; setpoint stream stopped, "
            "PX4's offboard-loss failsafe takes over")


def run_ending(f: RunFacts) -> RunEnding:
    """The one exit-code policy (see module docstring for the order)."""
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
