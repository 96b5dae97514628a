"""Flight experiments in lockstep through the real companion: JSON contracts and behaviour."""
from __future__ import annotations

import json

import numpy as np
import pytest

from arq_experiments.cli import main as sim_main
from arq_experiments.collision import _second_contact, _settle_time, run_trial


@pytest.mark.slow
def test_collision_cli_json_contract_and_arq_recovers(capsys):
    rc = sim_main(["experiment", "collision", "--robot", "arq", "--speed", "2", "--angle", "0", "--trials", "1",
                   "--json"])
    out = capsys.readouterr().out
    assert rc == 0 and out.count("\n") == 1
    d = json.loads(out)
    assert set(d) == {"robot", "speed_m_s", "angle_deg", "trials", "successes", "success_rate", "a_max_m_s2",
                      "detection_latency_ms", "settle_time_s", "friction", "wall_mu"}
    assert d["friction"] == "coulomb" and d["wall_mu"] == 0.8  # the defaults: Table II's isotropic Coulomb wall
    assert d["robot"] == "arq" and d["trials"] == 1 and d["successes"] == 1 and d["success_rate"] == 1.0
    assert 0 <= d["detection_latency_ms"][0] <= 20  # Hall detection within a few frames of the contact
    assert 0 < d["settle_time_s"][0] <= 3.0
    assert d["a_max_m_s2"][0] > 50


def test_quad_detects_the_wall_with_the_imu():
    tr = run_trial("quad", 2.0, 0.0, seed=3)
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
    assert rc == 0 and set(d) == {"rise_time_s", "mse_m"}
    for k in ("rise_time_s", "mse_m"):
        assert set(d[k]) == {"x", "y", "z"}
    assert all(0.2 < d["rise_time_s"][a] < 1.5 for a in "xyz")
    assert all(0.0 < d["mse_m"][a] < 0.2 for a in "xyz")


@pytest.mark.slow
def test_circle_json_contract(capsys):
    rc = sim_main(["experiment", "circle", "--robot", "arq", "--json"])
    d = json.loads(capsys.readouterr().out)
    assert rc == 0 and set(d) == {"mse"} and set(d["mse"]) == {"slow", "fast"}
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
    c[20] = True  # back after 120 ms: a second contact
    assert _second_contact(t, c)
    ok = np.array([False, True, False, True, True, True])
    assert _settle_time(np.arange(6) * 0.5, ok) == 1.5
    assert _settle_time(np.arange(3) * 1.0, np.array([True, True, False])) is None
