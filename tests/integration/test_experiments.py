"""Flight experiments in lockstep through the real companion: JSON contracts and behaviour."""
from __future__ import annotations

import json

import numpy as np
import pytest

from arq_experiments.cli import main as sim_main
from arq_experiments.collision import PAPER_LIKE, Criterion, _contact_count, _second_contact, _settle_time, run_trial
from sim_bridge.autopilot.estimator import EstimatorConfig, EstimatorKind

#: The emulator's estimator before issue 10 (motion capture held): the scoring tests below were written
#: against its flights, and it is still a supported switch (--estimator mocap).
MOCAP_HELD = EstimatorConfig(kind=EstimatorKind.MOCAP)


@pytest.mark.slow
def test_collision_cli_json_contract_and_arq_recovers(capsys):
    rc = sim_main(["experiment", "collision", "--robot", "arq", "--speed", "2", "--angle", "0", "--trials", "1",
                   "--json"])
    out = capsys.readouterr().out
    assert rc == 0 and out.count("\n") == 1
    d = json.loads(out)
    assert set(d) == {"robot", "speed_m_s", "angle_deg", "trials", "successes", "success_rate", "a_max_m_s2",
                      "detection_latency_ms", "settle_time_s", "friction", "wall_mu",
                      "successes_strict", "success_rate_strict", "trials_detail",  # issue 10 (docs/architecture.md s.6)
                      "autopilot"}
    assert d["autopilot"] == "emulated"  # docs/architecture.md s.6: the experiment JSON names its autopilot
    assert d["friction"] == "coulomb" and d["wall_mu"] == 0.8  # the defaults: Table II's isotropic Coulomb wall
    assert d["robot"] == "arq" and d["trials"] == 1 and d["successes"] == 1 and d["success_rate"] == 1.0
    assert 0 <= d["detection_latency_ms"][0] <= 20  # Hall detection within a few frames of the contact
    assert 0 < d["settle_time_s"][0] <= 3.0
    assert d["a_max_m_s2"][0] > 50
    assert d["successes_strict"] == 1 and d["success_rate_strict"] == 1.0
    (td,) = d["trials_detail"]
    assert {"seed", "success", "success_strict", "failure_reason", "a_max_m_s2", "max_arm_compression_mm",
            "contact_pitch_deg", "wall_contacts", "min_height_m", "max_tilt_deg", "max_body_rate_deg_s",
            "settle_time_s", "hover_time_s", "imu_saturated_samples", "detection_latency_ms", "detector",
            "criteria"} <= set(td)
    assert td["seed"] == 0 and td["success"] and td["success_strict"] and td["failure_reason"] is None
    assert td["criteria"] and all(td["criteria"].values())
    # the per-trial entry is the same trial as the aggregate lists
    assert (td["a_max_m_s2"], td["settle_time_s"]) == (d["a_max_m_s2"][0], d["settle_time_s"][0])
    assert td["detector"] == "hall" and td["wall_contacts"] == 1
    assert 0 < td["max_arm_compression_mm"] < 30 and 0.5 < td["min_height_m"] < 1.1 and td["max_tilt_deg"] < 90
    assert td["max_body_rate_deg_s"] > 10  # the wall's blow spins the robot up
    assert 0 < td["hover_time_s"] <= 5.0


@pytest.mark.slow
def test_paper_like_scoring_allows_a_second_touch_strict_does_not():
    """ARQ at 2 m/s, +30 deg leans on the wall a second time, then hovers (docs/results.md V-B item 2)."""
    tr = run_trial("arq", 2.0, 30.0, seed=0)
    assert tr.wall_contacts >= 2
    assert not tr.criteria[Criterion.S4_ONE_CONTACT] and not tr.success_strict
    assert any(r.startswith("S4") for r in tr.reasons_strict)
    assert tr.success and tr.reasons == [] and all(tr.criteria[c] for c in PAPER_LIKE)


def test_quad_at_minus_45_fails_both_scorings_on_the_floor():
    tr = run_trial("quad", 2.0, -45.0, seed=0, estimator=MOCAP_HELD)
    assert not tr.criteria[Criterion.P1_NO_FLOOR] and not tr.criteria[Criterion.S3_NO_FLOOR]
    assert not tr.success and not tr.success_strict
    assert tr.reasons[0].startswith("P1 touched the floor") and tr.min_height_m < 0.2


def test_quad_detects_the_wall_with_the_imu():
    # with the mocap-held estimate: the eq. (17) check needs the detection point, which the EKF estimate
    # (corrupted by the clipped impact, as PX4's) misplaces by ~1 cm
    tr = run_trial("quad", 2.0, 0.0, seed=3, estimator=MOCAP_HELD)
    assert tr.detection_latency_ms is not None and tr.detection_latency_ms <= 50
    assert abs(tr.contact_speed_m_s - 2.0) < 0.2 and abs(tr.contact_pitch_deg) < 3
    # eq. (17): recovery setpoint 0.1 m back along -x from where the impact was detected
    assert tr.setpoint_nwu_m[0] < 2.75 - 0.244 - 0.05


def test_bad_arguments_are_one_line_errors(capsys):
    assert sim_main(["experiment", "collision", "--robot", "arq", "--speed", "9", "--trials", "1"]) == 2
    assert sim_main(["experiment", "collision", "--robot", "arq", "--speed", "2", "--trials", "0"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "--speed" in err[0] and "--trials" in err[1]


def test_step_json_contract_and_rise_times(capsys):
    rc = sim_main(["experiment", "step", "--robot", "quad", "--json"])
    d = json.loads(capsys.readouterr().out)
    assert rc == 0 and set(d) == {"rise_time_s", "mse_m", "autopilot"} and d["autopilot"] == "emulated"
    for k in ("rise_time_s", "mse_m"):
        assert set(d[k]) == {"x", "y", "z"}
    assert all(0.2 < d["rise_time_s"][a] < 1.5 for a in "xyz")
    assert all(0.0 < d["mse_m"][a] < 0.2 for a in "xyz")


@pytest.mark.slow
def test_circle_json_contract(capsys):
    rc = sim_main(["experiment", "circle", "--robot", "arq", "--json"])
    d = json.loads(capsys.readouterr().out)
    assert rc == 0 and set(d) == {"mse", "autopilot"} and set(d["mse"]) == {"slow", "fast"}
    for speed in ("slow", "fast"):
        assert set(d["mse"][speed]) == {"px", "py", "vx", "vy"}
    # the fast circle (2 m/s, 4 m/s^2) is tracked worse than the slow one, as in Table IV
    assert d["mse"]["fast"]["px"] > d["mse"]["slow"]["px"] and d["mse"]["fast"]["vy"] > d["mse"]["slow"]["vy"]


def test_scoring_helpers():
    t = np.arange(0, 1, 0.01)
    c = np.zeros_like(t, dtype=bool)
    c[0:5] = True
    assert not _second_contact(t, c)
    c[7] = True  # back after 30 ms: the same contact (chatter)
    assert not _second_contact(t, c)
    assert _contact_count(t, c) == 1
    c[20] = True  # back after 120 ms: a second contact
    assert _second_contact(t, c) and _contact_count(t, c) == 2
    c[22] = True  # 20 ms later: still the second
    c[40:45] = True  # a third
    assert _contact_count(t, c) == 3
    assert _contact_count(t, np.zeros_like(c)) == 0
    ok = np.array([False, True, False, True, True, True])
    assert _settle_time(np.arange(6) * 0.5, ok) == 1.5
    assert _settle_time(np.arange(3) * 1.0, np.array([True, True, False])) is None


@pytest.mark.slow
def test_collision_human_output_and_plot_name_both_scorings(capsys, tmp_path):
    rc = sim_main(["experiment", "collision", "--robot", "quad", "--speed", "2", "--angle", "30", "--trials", "1",
                   "--plots", str(tmp_path), "--estimator", "mocap"])
    out = capsys.readouterr().out.splitlines()
    assert rc == 0
    # +30 deg: a second touch of the wall -- allowed by the paper-like score, not by the strict one
    assert "1/1 successes paper-like (P1-P4), 0/1 strict (S1-S5)" in out[0]
    assert "ok   strict FAIL" in out[1] and "contacts 2" in out[1] and "S4 second wall contact" in out[1]
    assert (tmp_path / "collision_quad_2ms_30deg.png").stat().st_size > 10_000
