"""Consecutive collisions in one flight (`arq-sim experiment collision --consecutive N`, issue 10 item 5).

ARQ at 2 m/s, 0 deg, three hits in one flight of the real companion against the emulated PX4: each hit
is detected, recovered from and scored; the robot returns to its start point between hits; the first
hit is the single trial of the same seed to the last digit (the flight is the same until then, and the
same scorer judges it)."""
from __future__ import annotations

import json

import pytest

from arq_experiments.cli import main as sim_main
from arq_experiments.collision import collision_experiment, trial_detail

SINGLE_KEYS = {"robot", "speed_m_s", "angle_deg", "trials", "successes", "success_rate", "a_max_m_s2",
               "detection_latency_ms", "settle_time_s", "friction", "wall_mu", "successes_strict",
               "success_rate_strict", "trials_detail", "autopilot"}


@pytest.fixture(scope="module")
def flight():
    return collision_experiment("arq", 2.0, 0.0, trials=1, seed=0, consecutive=3)


def test_three_hits_in_one_flight_each_detected_and_recovered(flight):
    summary, (f,) = flight
    assert set(summary) >= SINGLE_KEYS and summary["consecutive"] == 3
    assert summary["hits_asked"] == 3 and summary["hits_flown"] == 3 and summary["hit_successes"] == 3
    assert summary["successes"] == 1 and f.ended_by == "all 3 hits flown"
    (fd,) = summary["trials_detail"]
    hits = fd["hits"]
    assert [h["hit"] for h in hits] == [1, 2, 3] and fd["hits_flown"] == 3
    for h in hits:
        # every hit re-armed the Hall detector: detected by the Hall chain within the strict 50 ms, recovered
        assert h["detector"] == "hall" and 0 <= h["detection_latency_ms"] <= 50
        assert h["success"] and h["success_strict"] and h["wall_contacts"] == 1
        assert abs(h["contact_speed_m_s"] - 2.0) < 0.1 and abs(h["contact_pitch_deg"]) < 3
        assert 0.5 < h["max_arm_compression_mm"] < 10
        # the Hall chain's zero before each hit: a hovering robot's arms are free, the filter reads them so
        assert all(abs(b) < 0.05 for b in h["arm_baseline_measured_mm"])
        assert all(abs(b) < 0.01 for b in h["arm_baseline_true_mm"])
    # hits come one after the other: each contact after its approach began, each approach after the
    # previous hit's window (contact + 6 s) and the hold
    t = [(h["approach_t_s"], h["contact_t_s"]) for h in hits]
    assert all(a < c for a, c in t)
    assert all(t[k + 1][0] > t[k][1] + 6.0 for k in range(2))
    # the flight's entry sums up its hits by the worst one
    assert fd["a_max_m_s2"] == max(h["a_max_m_s2"] for h in hits)
    assert fd["detection_latency_ms"] == max(h["detection_latency_ms"] for h in hits)
    assert summary["per_hit"][1]["detection_latency_ms"] == [hits[1]["detection_latency_ms"]]
    json.dumps(summary, allow_nan=False)  # plain JSON: no NaN, no numpy scalars


def test_every_approach_repeats_the_plan(flight):
    _, (f,) = flight
    # the approaches start at the same point, at rest (tests/unit/companion/test_core.py checks the return
    # itself): the contact speed and the place of detection repeat from hit to hit
    x_contact = [h.trial.setpoint_nwu_m[0] for h in f.hits]
    assert max(x_contact) - min(x_contact) < 0.02
    speeds = [h.trial.contact_speed_m_s for h in f.hits]
    assert max(speeds) - min(speeds) < 0.05


def test_first_hit_is_the_single_trial_of_the_same_seed(flight):
    _, (f,) = flight
    single, (trial,) = collision_experiment("arq", 2.0, 0.0, trials=1, seed=0)
    assert trial_detail(f.hits[0].trial) == trial_detail(trial)
    assert set(single) == SINGLE_KEYS  # --consecutive 1 keeps the JSON of single collisions


def test_consecutive_bad_input_is_one_line(capsys):
    assert sim_main(["experiment", "collision", "--robot", "arq", "--speed", "2", "--trials", "1",
                     "--consecutive", "0"]) == 2
    assert sim_main(["experiment", "collision", "--robot", "arq", "--speed", "2", "--trials", "1",
                     "--keep-going"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "--consecutive" in err[0] and "--keep-going" in err[1]


def test_human_output_lists_every_hit(capsys, flight):
    import argparse

    from arq_experiments.collision import _print_consecutive

    summary, _ = flight
    args = argparse.Namespace(json=False, robot="arq", speed=2.0, angle=0.0)
    assert _print_consecutive(args, summary) == 0
    out = capsys.readouterr().out.splitlines()
    assert "3/3 hits" in out[0] and "all 3 hits flown" in out[1]
    hits = [ln for ln in out if ln.lstrip().startswith("hit ")]
    assert len(hits) == 3 and all(" ok   strict ok " in ln and "hall" in ln for ln in hits)
