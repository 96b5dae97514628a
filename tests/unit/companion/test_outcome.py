"""The exit-code policy: one test per documented code, and the order when several facts hold."""
from __future__ import annotations

import re
import signal
from pathlib import Path

import pytest

from arq_contracts.cli import run_cli
from arq_contracts.errors import UserError
from companion.outcome import EndKind, ExitCode, RunFacts, left_armed_in_air, run_ending, vehicle_text
from companion.safe_landing import LandingOutcome, LandingReport, VehicleAtExit

DOCS = Path(__file__).resolve().parents[3] / "docs" / "companion.md"


def test_completed_is_0_without_a_reason():
    e = run_ending(RunFacts("hover", completed=True))
    assert (e.kind, e.code, e.reason) == (EndKind.COMPLETED, 0, "")


def test_done_but_not_completed_is_5():
    e = run_ending(RunFacts("wall", completed=False))
    assert (e.kind, e.code, e.reason) == (EndKind.INCOMPLETE, 5, "mission wall ended without completing")


def test_mission_failure_is_5_with_the_core_s_reason():
    why = "vehicle is already armed: refusing to start a mission (disarm it first)"
    e = run_ending(RunFacts("hover", mission_failure=why))
    assert (e.kind, e.code, e.reason) == (EndKind.MISSION_FAILED, 5, why)


def test_time_limit_is_5():
    e = run_ending(RunFacts("circle", timed_out_after_s=600.0))
    assert (e.kind, e.code, e.reason) == (EndKind.TIMED_OUT, 5, "mission exceeded 600 s")


def test_refused_or_unacknowledged_command_is_3_with_the_first_failure():
    e = run_ending(RunFacts("hover", command_failures=("autopilot refused mode OFFBOARD (MAV_RESULT_DENIED)",
                                                       "autopilot did not acknowledge arm (3 attempts)")))
    assert (e.kind, e.code) == (EndKind.COMMAND_FAILED, 3)
    assert e.reason == "autopilot refused mode OFFBOARD (MAV_RESULT_DENIED)"


def test_link_lost_is_4_and_says_for_how_long():
    e = run_ending(RunFacts("hover", link_silent_s=1.04))
    assert (e.kind, e.code) == (EndKind.LINK_LOST, 4)
    assert e.reason.startswith("MAVLink link lost: nothing from the autopilot for 1.0 s;")


@pytest.mark.parametrize("sig,code", [(signal.SIGINT, 130), (signal.SIGTERM, 143)])
def test_signals_are_128_plus_the_signal(sig, code):
    e = run_ending(RunFacts("hover", stopped_by=sig))
    assert (e.kind, e.code, e.reason) == (EndKind.INTERRUPTED, code, f"stopped by {sig.name}")


def test_only_sigint_and_sigterm_stop_a_run():
    with pytest.raises(ValueError, match="SIGHUP"):
        run_ending(RunFacts("hover", stopped_by=signal.SIGHUP))


def test_order_signal_link_airborne_command_timeout_mission():
    everything = dict(mission_failure="pose stale", timed_out_after_s=10.0, command_failures=("refused",),
                      at_exit=IN_AIR, link_silent_s=2.0, stopped_by=signal.SIGTERM)
    order = ["stopped_by", "link_silent_s", "at_exit", "command_failures", "timed_out_after_s", "mission_failure"]
    codes = []
    for k in order:
        codes.append(run_ending(RunFacts("hover", took_off=True, **everything)).kind)
        everything.pop(k)
    assert codes == [EndKind.INTERRUPTED, EndKind.LINK_LOST, EndKind.AIRBORNE, EndKind.COMMAND_FAILED,
                     EndKind.TIMED_OUT, EndKind.MISSION_FAILED]


IN_AIR = VehicleAtExit(armed=True, in_air=True, mode="LAND", height_m=0.24)


def test_still_armed_in_the_air_is_6_and_keeps_the_cause_and_the_landing():
    r = LandingReport(LandingOutcome.AIRBORNE, 60.0, ("land", "nav_land", "hold", "land"), 0.24)
    e = run_ending(RunFacts("wall", mission_failure="autopilot did not report landed within 20 s after LAND",
                            at_exit=IN_AIR, landing=r, took_off=True))
    assert (e.kind, e.code) == (EndKind.AIRBORNE, 6)
    assert e.reason == ("autopilot did not report landed within 20 s after LAND; safe landing: airborne after "
                        "60.0 s (asked for LAND, NAV_LAND, HOLD)")
    assert vehicle_text(IN_AIR) == "WARNING: the vehicle is still ARMED and in the air (LAND, z 0.24 m): take over"
    # a vehicle this companion did not fly (it refused to take over an armed one) is not its landing
    f = RunFacts("hover", mission_failure="vehicle is already armed", at_exit=IN_AIR)
    assert run_ending(f).code == 5 and not left_armed_in_air(f)
    # an operator's stop and a lost link keep their codes; the final line still says where the vehicle is
    assert run_ending(RunFacts("hover", stopped_by=signal.SIGINT, at_exit=IN_AIR, took_off=True)).code == 130
    assert run_ending(RunFacts("hover", link_silent_s=1.0, at_exit=IN_AIR, took_off=True)).code == 4
    assert vehicle_text(VehicleAtExit(armed=False, in_air=False)) == ""


def test_bad_input_code_is_what_the_cli_shell_returns_for_a_user_error():
    import argparse

    p = argparse.ArgumentParser(prog="x")
    p.set_defaults(_handler=f"{__name__}:_raise_user_error")
    assert run_cli(p, []) == ExitCode.BAD_INPUT


def _raise_user_error(args):
    raise UserError("bad")


def test_every_code_is_documented():
    text = DOCS.read_text()
    status = text[text.index("Exit status:"):]
    status = status[:status.index("\n\n")]
    documented = {int(n) for n in re.findall(r"\b(\d{1,3})\b", status)}
    assert {int(c) for c in ExitCode} <= documented, status
