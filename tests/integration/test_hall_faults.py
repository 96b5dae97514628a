"""The fault suite (issue 12): wall missions in lockstep with the Nano's bytes through a corrupting line.

The real companion cycle flies the wall mission at 2 m/s, 0 deg (as test_hall_fallback.py) while
arq_experiments.faults.CorruptingRelay damages the emulated Nano's serial bytes -- bit flips,
inserted random bytes, stray A5 5A sync words -- from an onset in flight (different per seed, from
the hover before the run-up to just after the contact) to the end of the run. The companion runs
its terminal-failure policy when a run ends in the air (LockstepRun(land_if_airborne=True)).

Each mission must: detect the impact (Hall or IMU) within 50 ms of the first contact, towards the
wall; recover and land (the summary's `completed`); end with the vehicle not armed in the air; and
change its detector warnings at most twice for the fault. A clean control flies the same missions.

`make test` flies the clean control and each rate once, the worst twice; `make faults` (ARQ_FAULTS=1)
flies 10 missions per rate and prints the figures.
"""
from __future__ import annotations

import math
import os
from dataclasses import dataclass

import numpy as np
import pytest

from arq_experiments.collision import plan_for, trial_walls
from arq_experiments.faults import ByteCorruption, CorruptingRelay
from arq_experiments.runner import LockstepRun
from companion.config import default_config

RATES = {
    "clean": ByteCorruption(),
    "light": ByteCorruption(flip_prob=0.001, insert_prob=0.005, sync_prob=0.001),
    "medium": ByteCorruption(flip_prob=0.005, insert_prob=0.02, sync_prob=0.002),
    "issue": ByteCorruption(flip_prob=0.02, insert_prob=0.15, sync_prob=0.01),  # issue 12's run
    "worst": ByteCorruption(flip_prob=0.05, insert_prob=0.20, sync_prob=0.01),  # the target's limit
}
DETECT_WITHIN_S = 0.05  # S1 of the collision experiment
LONG = os.environ.get("ARQ_FAULTS") == "1"


#: fault onset [s] per seed: in the hover before the run-up, during it, and in the last 130 ms before
#: the first contact (at 6.18 s), where the stream fails before its trailing window says so
ONSETS_S = (3.05, 3.8, 4.55, 5.3, 5.95, 6.05, 6.1, 6.13, 6.17, 6.22)


def onset_s(seed: int) -> float:
    return ONSETS_S[seed % len(ONSETS_S)]


@dataclass(frozen=True)
class Outcome:
    rate: str
    seed: int
    detected: str | None  # "hall" | "imu" | None
    latency_ms: float | None  # the first event's time - the first contact
    reaction_ms: float | None  # when the recovery started (IMPACT or RECOVER phase) - the first contact
    towards_wall: bool
    completed: bool
    armed_in_air: bool
    fault_warnings: int  # detector warnings in flight after the onset
    rejected: int
    landing: str | None

    @property
    def ok(self) -> bool:
        return (self.detected is not None and self.reaction_ms is not None and self.reaction_ms <= DETECT_WITHIN_S * 1e3
                and self.towards_wall and self.completed and not self.armed_in_air
                and self.fault_warnings <= (0 if self.rate == "clean" else 2))


def fly(rate: str, seed: int) -> Outcome:
    plan_x, start_x = plan_for("arq", 2.0, 0.0)
    cfg = default_config("arq", mission={"settle_s": 1.5, "takeoff_speed_m_s": 1.0, "hover_s": 3.0,
                                         "wall_speed_m_s": 2.0, "wall_pitch_deg": 0.0, "wall_plan_x_m": plan_x})
    t_on = onset_s(seed)
    run = LockstepRun("arq", "wall", cfg, seed=seed, walls=trial_walls(), start_pos_nwu_m=(start_x, 0.0, 0.0),
                      hall_relay=CorruptingRelay(RATES[rate], seed=1000 + seed), hall_fault_s=(t_on, math.inf),
                      land_if_airborne=True)
    res = run.run(60.0)
    imps, fc = run.core.sup.impacts, res.first_contact_t_s
    first = imps[0] if imps else None
    cmdr = run.ls.autopilot.commander
    warnings = [w for t, w in run.warnings if t >= t_on and "Hall" in w and ("detection" in w or "IMU" in w)]
    tr = res.trace
    # the supervisor's phases replace the stage's from the cycle it reacted in (IMPACT may last no cycle
    # at all when the contact is already over: then RECOVER)
    impact = np.flatnonzero(np.isin(tr["phase"], ("impact", "recover")))
    return Outcome(
        rate=rate, seed=seed,
        detected=first.source.value if first is not None else None,
        latency_ms=(first.t_s - fc) * 1e3 if first is not None and fc is not None else None,
        reaction_ms=(tr["t_s"][impact[0]] - fc) * 1e3 if len(impact) and fc is not None else None,
        towards_wall=first is not None and first.direction_nwu[0] > 0.9,
        completed=bool(res.summary["completed"]),
        armed_in_air=bool(cmdr.armed and not cmdr.landed),
        fault_warnings=len(warnings), rejected=run.core.impacts_rejected,
        landing=res.landing.outcome.value if res.landing is not None else None,
    )


def _explain(o: Outcome) -> str:
    return repr(o)


# ---- make test: the clean control, each rate once, the worst twice --------------------------------
@pytest.mark.slow
@pytest.mark.parametrize("rate, seed", [("clean", 7), ("light", 1), ("medium", 4), ("issue", 6), ("worst", 2),
                                        ("worst", 8)])
def test_wall_mission_through_a_corrupted_hall_line(rate, seed):
    o = fly(rate, seed)
    assert o.ok, _explain(o)
    if rate == "clean":  # the control: Hall detection as designed, nothing to warn about
        assert o.detected == "hall" and o.fault_warnings == 0 and o.rejected == 0


# ---- make faults: 10 missions per rate, with the figures ---------------------------------------------
@pytest.mark.slow
@pytest.mark.skipif(not LONG, reason="the 10-mission fault runs: `make faults` (ARQ_FAULTS=1)")
def test_fault_suite_ten_missions_per_rate():
    table = {rate: [fly(rate, seed) for seed in range(10)] for rate in RATES}
    print("\nfault suite: wall missions at 2 m/s through a corrupting Hall line (onset 3.05-6.2 s)")
    print(f"{'rate':8s} {'flip/ins/sync %':>15s} {'ok':>6s} {'hall':>4s} {'imu':>4s} {'event ms med/max':>16s} "
          f"{'reaction ms med/max':>19s} {'completed':>9s} {'armed in air':>12s} {'warnings':>8s} {'rejected':>8s}")
    for rate, outs in table.items():
        c = RATES[rate]
        lat = [o.latency_ms for o in outs if o.latency_ms is not None] or [math.nan]
        rea = [o.reaction_ms for o in outs if o.reaction_ms is not None] or [math.nan]
        print(f"{rate:8s} {c.flip_prob * 100:4.1f}/{c.insert_prob * 100:4.1f}/{c.sync_prob * 100:3.1f}    "
              f"{sum(o.ok for o in outs):3d}/10 {sum(o.detected == 'hall' for o in outs):4d} "
              f"{sum(o.detected == 'imu' for o in outs):4d} {np.median(lat):8.1f}/{max(lat):<7.1f} "
              f"{np.median(rea):11.1f}/{max(rea):<7.1f} {sum(o.completed for o in outs):6d}/10 "
              f"{sum(o.armed_in_air for o in outs):12d} {max(o.fault_warnings for o in outs):8d} "
              f"{sum(o.rejected for o in outs):8d}")
    bad = [o for outs in table.values() for o in outs if not o.ok]
    assert not bad, "\n".join(map(_explain, bad))


@pytest.mark.slow
@pytest.mark.skipif(not LONG, reason="77 s of simulated time, ~40 s of wall time: `make faults` (ARQ_FAULTS=1)")
def test_a_vehicle_pressed_against_the_wall_is_never_disarmed_in_the_air_and_is_reported():
    """Issue 12's outcome, on purpose: a companion without impact detection (both detectors removed)
    flies into the wall, pitches to 90 deg and ends pressed against wall and floor with its centre
    0.24 m up, which PX4's LAND (here: the emulator's land detector, height-based) never calls landed.
    The terminal-failure policy climbs its ladder, never asks for DISARM, and gives up bounded."""
    plan_x, start_x = plan_for("arq", 2.0, 0.0)
    cfg = default_config("arq", mission={"settle_s": 1.5, "takeoff_speed_m_s": 1.0, "hover_s": 1.0,
                                         "wall_timeout_s": 1.0, "wall_speed_m_s": 2.0, "wall_pitch_deg": 0.0,
                                         "wall_plan_x_m": plan_x}, control={"land_timeout_s": 5.0})
    run = LockstepRun("arq", "wall", cfg, seed=2, walls=trial_walls(), start_pos_nwu_m=(start_x, 0.0, 0.0),
                      land_if_airborne=True)
    run.core.hall = run.core.imu = None  # the fault injected: no impact detection at all
    res = run.run(60.0)
    from companion.outcome import RunFacts, run_ending
    from companion.safe_landing import LandingOutcome, SafeLandingConfig, VehicleAtExit

    cmdr = run.ls.autopilot.commander
    assert not run.core.sup.impacts and "did not report landed" in run.core.failure
    assert cmdr.armed and not cmdr.landed  # what the emulated PX4 says: still armed, in the air
    r = res.landing
    assert r.outcome is LandingOutcome.AIRBORNE and r.duration_s == pytest.approx(SafeLandingConfig().max_wait_s, abs=0.01)
    assert {"land", "nav_land", "hold"} <= set(r.actions) and "disarm" not in r.actions
    assert 0.2 < r.height_m < 0.3
    tel = run.session.tel
    facts = RunFacts("wall", run.core.completed, run.core.failure, took_off=True, landing=r,
                     at_exit=VehicleAtExit.of(tel.status(), tel.vehicle()))
    assert run_ending(facts).code == 6  # what `arq-companion run` exits with, its last line saying so
