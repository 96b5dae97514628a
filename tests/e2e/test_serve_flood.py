"""`arq-sim serve` under a MAVLink flood, on real sockets (issue 12, item 3): a flooding process sends
valid MAVLink (from the client's address as fast as this machine can; from a stranger at 40k
messages/s, within what serve drains past its allowance: docs/mavlink.md section 9) while a normal 20 Hz offboard client hovers. The simulation
must keep running (the client keeps receiving heartbeats; serve's CPU per simulated second stays
below one) and the unbroken setpoint stream must not
turn into an offboard-loss failsafe: no failsafe, no mode change, still armed. Runs
benchmarks/serve_flood.py, which also prints the real-time factor (a speed figure, not asserted here:
tests/unit/sim_bridge/test_serve_pacing.py checks the pacing rules deterministically)."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from _serve_helpers import REPO, STARTUP_TIMEOUT_S

pytestmark = pytest.mark.e2e
FLOOD_S = 3.0


#: A stranger's flood is drained past the input allowance at up to RX_DRAIN_PER_STEP datagrams per 1 ms step
#: (64k/s); faster than that the kernel's buffer overflows and drops the partner's datagrams too (measured
#: here: 506k heartbeats/s from one core -> the client's setpoints lost for > 1 s, a real offboard loss), so
#: the stranger floods at a set rate ten times the allowance, within what serve drains, not "as fast as this
#: machine can" (which made the outcome depend on the machine's load).
STRANGER_RATE_MSG_S = 40_000


@pytest.mark.parametrize("source, message, rate", [
    ("client", "setpoint", 0),  # the flood: valid setpoints from the client's own address, flat out
    ("stranger", "heartbeat", STRANGER_RATE_MSG_S),  # only the client's 20 Hz setpoints keep offboard alive
])
def test_a_flood_causes_no_failsafe_and_heartbeats_keep_coming(source, message, rate):
    cmd = [sys.executable, str(REPO / "benchmarks" / "serve_flood.py"), "--seconds", str(FLOOD_S), "--rate", str(rate),
           "--from", source, "--message", message, "--after", "2", "--json"]
    run = subprocess.run(cmd, cwd=REPO, capture_output=True, text=True, timeout=STARTUP_TIMEOUT_S + 60)
    assert run.returncode == 0, run.stderr[-2000:]
    r = json.loads(run.stdout.strip().splitlines()[-1])
    assert r["flood"]["sent"] > 20_000 * FLOOD_S, r["flood"]  # a flood: far beyond serve's input allowance
    assert not r["failsafe"], r["statustext_lost"]
    assert r["offboard_throughout"] and r["armed_throughout"], r
    # the simulation kept running through the flood, and what the flood costs it is bounded: less than
    # one CPU second per simulated second, whatever else loads the machine (measured 0.26-0.28 here;
    # the serve before the input allowance spent 2.7 and fell to 0.05-0.3x real time)
    assert r["heartbeat_hz_flood"] > 0, r
    assert r["serve_cpu_per_sim_s_flood"] < 1.0, r
