"""MAVSDK-Python's own examples (mavsdk 3.x, unmodified, from ../shared/mavsdk-examples) against
`arq-sim serve --world empty`, as against PX4 SITL. `make examples` runs all the flight ones and prints
the table (tests/examples/mavsdk_examples.py); here a few run, in parallel, each in its own network
namespace (serialized on the machine's ports without root).
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

import pytest

from mavsdk_examples import EXAMPLES, REPO, Autopilot, Status, examples_available, judge, px4_available, run_example

pytestmark = [pytest.mark.e2e, pytest.mark.slow]

#: name -> (timeout here [s], xfail reason or None). Timeouts: the example's own run time against serve
#: plus margin (takeoff_and_land ~20 s, offboard_position_ned ~60 s, mission ~90 s: three waypoints at
#: 25 m, RTL at 30 m, landing), as its hang costs the suite that long.
IN_MAKE_TEST = {
    "all_params": (60.0, None),
    "takeoff_and_land": (75.0, None),
    "offboard_position_ned": (120.0, None),
    "mission": (200.0, None),
}


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    why = examples_available()
    if why:
        pytest.skip(why)
    out = tmp_path_factory.mktemp("mavsdk-examples")
    from extra_venvs import ensure_mavsdk3_venv, venv_python

    python = venv_python(ensure_mavsdk3_venv())
    with ThreadPoolExecutor(max_workers=2) as pool:  # two real-time sims at once on a 2-core machine
        futs = {n: pool.submit(run_example, n, Autopilot.SERVE, python, out, "arq", t) for n, (t, _) in IN_MAKE_TEST.items()}
        return {n: f.result() for n, f in futs.items()}


@pytest.mark.parametrize("name", [pytest.param(n, marks=pytest.mark.xfail(strict=True, reason=why) if why else ())
                                  for n, (_, why) in IN_MAKE_TEST.items()])
def test_example_runs_unmodified_against_serve(results, name):
    r = results[name]
    assert r.status is Status.PASS, f"{name}: {r.status.value} after {r.seconds} s, last line {r.last_line!r}; log {r.log}"


@pytest.mark.px4
def test_takeoff_and_land_runs_unmodified_against_real_px4_sitl():
    """The same unmodified example against the real PX4 SITL (SIH, ../shared/px4-sitl or ARQ_PX4_DIR), in its own
    network namespace and /tmp: what the table of docs/mavlink.md s.11 says of PX4 is checked in make test for
    this example (`make examples AUTOPILOT=px4` runs them all)."""
    why = examples_available() or px4_available()
    if why:
        pytest.skip(why)
    # not under /tmp: the PX4 run mounts a private /tmp (PX4's lock files), which would hide the work folder
    r = run_example("takeoff_and_land", Autopilot.PX4, out_dir=REPO / "out" / "test-examples-px4", timeout_s=120.0)
    assert r.status is Status.PASS, f"takeoff_and_land on PX4: {r.status.value} after {r.seconds} s, last line {r.last_line!r}; log {r.log}"


def test_the_verdict_needs_the_last_step_and_no_failure():
    ex = EXAMPLES["offboard_position_ned"]
    ok = "-- Arming\n-- Starting offboard\n-- Stopping offboard\n"
    assert judge(ex, 0, ok) is Status.PASS
    assert judge(ex, 0, "-- Arming\nStarting offboard mode failed with error code: NO_SETPOINT_SET\n") is Status.FAIL
    assert judge(ex, 0, ok + "Stopping offboard mode failed with error code: COMMAND_DENIED\n") is Status.FAIL
    assert judge(ex, 1, ok + "Traceback (most recent call last):\n") is Status.FAIL
    assert judge(ex, None, "Waiting for drone to have a global position estimate...\n") is Status.HANG
    assert judge(ex, None, "-- Arming\nTraceback (most recent call last):\n") is Status.FAIL  # then hung
    goto = EXAMPLES["goto"]  # never exits by design: judged at the timeout
    assert judge(goto, None, "-- Taking off\nStaying connected, press Ctrl-C to exit\n") is Status.RUNS
    assert judge(goto, None, "-- Taking off\n") is Status.HANG
