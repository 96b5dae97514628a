"""arq_experiments.ablation's pure parts: the switch catalogue as trial options, the rows, the specs and the
table from hand-made rows (no trial is flown here; `make ablation` flies them)."""
from __future__ import annotations

import dataclasses
import math

import pytest

from arq_contracts.errors import UserError
from arq_contracts.types import GRAVITY_M_S2
from arq_experiments import ablation as A
from arq_experiments.collision import robot_overrides, trial_walls
from sim_bridge.autopilot.attitude import AttitudeGains
from sim_bridge.autopilot.estimator import EstimatorConfig, EstimatorKind


def test_the_default_row_is_the_emulator_as_it_ships():
    assert A.ROWS["default"] == () and A.switch_config("arq", ()) == {}


@pytest.mark.parametrize("key, expected", [
    ("eq14_friction", {"friction": "paper"}),
    ("frictionless_wall", {"wall_mu": 0.0}),
    ("sticking_cages", {"params": {"friction_v_eps_m_s": 0.001}}),
    ("eq13_motor_height", {"params": {"cage_contact_point": "eq13_motor_height"}}),
    ("eq13_arm_point", {"params": {"cage_contact_point": "eq13_arm_point"}}),
    ("companion_on_mocap", {"companion_state": "mocap", "companion_mocap_velocity": "stream"}),
    ("companion_on_mocap_diff", {"companion_state": "mocap", "companion_mocap_velocity": "difference"}),
])
def test_each_world_and_companion_switch_sets_only_its_own_option(key, expected):
    assert A.ROWS[key] == (key,)  # a row of its own: one switch on the default
    assert A.switch_config("quad", (key,)) == expected


def test_the_estimator_switches_change_only_the_estimator():
    mocap = A.switch_config("arq", ("mocap_estimator",))["estimator"]
    assert (mocap.kind, mocap.gyro_cutoff_hz) == (EstimatorKind.MOCAP, None)
    lpf = A.switch_config("arq", ("gyro_lpf",))
    assert set(lpf) == {"estimator"}
    assert (lpf["estimator"].kind, lpf["estimator"].gyro_cutoff_hz) == (EstimatorConfig().kind, 40.0)
    both = A.switch_config("arq", ("mocap_estimator", "gyro_lpf"))["estimator"]
    assert (both.kind, both.gyro_cutoff_hz) == (EstimatorKind.MOCAP, 40.0)


def test_the_rate_switch_raises_roll_and_pitch_limits_to_1800_deg_s_and_keeps_the_rest():
    att = A.switch_config("arq", ("rate_1800",))["autopilot"].attitude
    g = AttitudeGains()
    assert att.rate_max_rad_s == (math.radians(1800.0), math.radians(1800.0), g.rate_max_rad_s[2])
    assert (att.p_rad_s_per_rad, att.yaw_weight) == (g.p_rad_s_per_rad, g.yaw_weight)


@pytest.mark.parametrize("robot, t_w", [("arq", 1.98), ("quad", 2.35)])  # the T/W docs/results.md quotes
def test_payload_over_battery_raises_the_thrust_to_the_documented_t_w(robot, t_w):
    kw = A.switch_config(robot, ("tw_payload_over_battery",))
    p, vehicle = robot_overrides(robot, kw["params"])
    assert 4.0 * p.max_thrust_per_motor_N / (p.mass_kg * GRAVITY_M_S2) == pytest.approx(t_w, abs=0.01)
    assert "max_total_thrust_N" in vehicle  # the companion's thrust model follows the robot's


@pytest.mark.parametrize("row", list(A.ROWS))
def test_every_row_gives_options_the_trial_accepts(row):
    for robot in ("arq", "quad"):
        kw = A.switch_config(robot, A.ROWS[row])
        robot_overrides(robot, kw.get("params"))  # real RobotParams fields and values
        trial_walls(kw.get("friction", "coulomb"), kw.get("wall_mu"))
    assert row in A.ROW_LABELS


def test_together_combines_the_five_switches_and_leave_one_out_drops_one_each():
    kw = A.switch_config("arq", A.TOGETHER)
    assert kw["friction"] == "paper" and kw["estimator"].gyro_cutoff_hz == 40.0
    assert kw["estimator"].kind == EstimatorConfig().kind
    assert kw["params"]["cage_contact_point"] == "eq13_motor_height" and "max_thrust_per_motor_N" in kw["params"]
    assert kw["autopilot"].attitude.rate_max_rad_s[0] == math.radians(1800.0)
    assert A.switch_config("arq", A.ROWS["together_mocap"])["estimator"].kind == EstimatorKind.MOCAP
    for k in A.TOGETHER:
        rest = A.ROWS[f"together_but_{k}"]
        assert len(rest) == len(A.TOGETHER) - 1 and set(rest) == set(A.TOGETHER) - {k}
        assert A.ROW_LABELS[f"together_but_{k}"] == f"all switches but: {A.SWITCHES[k].label}"
    assert "friction" not in A.switch_config("arq", A.ROWS["together_but_eq14_friction"])


@pytest.mark.parametrize("keys, message", [
    (("eq13_motor_height", "eq13_arm_point"), "set cage_contact_point twice"),
    (("companion_on_mocap", "companion_on_mocap_diff"), "companion's state source twice"),
    (("no_such_switch",), "unknown ablation switch 'no_such_switch'"),
])
def test_switches_that_collide_or_do_not_exist_are_refused(keys, message):
    with pytest.raises(UserError, match=message):
        A.switch_config("arq", keys)


def test_specs_cover_every_row_cell_and_seed_and_check_them_first():
    cells = [("arq", 2.0, -45.0), ("quad", 3.5, 0.0)]
    specs = A.specs_for(cells, ["default", "together"], seeds=3, seed0=7)
    assert len(specs) == 2 * 2 * 3
    assert {(s.row, s.robot, s.pitch_deg, s.seed) for s in specs} == {
        (r, c[0], c[2], 7 + k) for r in ("default", "together") for c in cells for k in range(3)}
    assert all(s.switches == A.ROWS[s.row] for s in specs)
    assert len({s.trial_id() for s in specs}) == len(specs)  # one id per trial ...
    assert specs[0].trial_id() == dataclasses.replace(specs[0]).trial_id()  # ... that only the coordinates make
    with pytest.raises(UserError, match="unknown ablation row 'nope'"):
        A.specs_for(cells, ["default", "nope"], seeds=1)
    with pytest.raises(UserError, match="--seeds must be an integer"):
        A.specs_for(cells, ["default"], seeds=0)


def _row(row, robot, v, p, seed, ok, ok_strict, failed=(), hover=None, pitch=(-30.0, 20.0), error=None):
    criteria = {c: c not in failed for c in ("P1_no_floor_contact", "P2_tilt_below_90deg", "P3_no_loss_of_control",
                                             "P4_stable_hover", "S3_no_floor_contact")}
    return {"row": row, "robot": robot, "speed_m_s": v, "pitch_deg": p, "seed": seed, "success": ok,
            "success_strict": ok_strict, "criteria": criteria, "hover_time_s": hover, "pitch_range_deg": list(pitch),
            "error": error}


def test_the_table_counts_successes_and_failed_paper_like_criteria_per_row_and_cell():
    cells = [("arq", 2.0, -45.0), ("quad", 3.5, 0.0)]
    rows = [
        _row("default", "arq", 2.0, -45.0, 0, False, False, failed=("P1_no_floor_contact", "S3_no_floor_contact"),
             hover=1.8, pitch=(-72.0, 20.0)),
        _row("default", "arq", 2.0, -45.0, 1, False, False, failed=("P1_no_floor_contact", "P4_stable_hover"),
             pitch=(-70.0, 15.0)),
        _row("default", "arq", 2.0, -45.0, 2, True, True, hover=2.5, pitch=(-60.0, 10.0)),
        _row("default", "arq", 2.0, -45.0, 3, True, True, error="PX4 died"),  # errors are not counted
        _row("together", "arq", 2.0, -45.0, 0, True, False, hover=1.4),
    ]
    s = A.summarize(rows)
    d = s[("default", "arq", 2.0, -45.0)]
    assert (d["n"], d["paper_like"], d["strict"]) == (3, 1, 1)
    assert d["failures"] == {"P1": 2, "P4": 1}  # strict criteria (S3) are not listed
    assert d["hover_s"] == [1.8, 2.5] and (d["pitch_lo"], d["pitch_hi"]) == (-72.0, 20.0)
    md = A.table_markdown(rows, cells, ["default", "together"]).splitlines()
    assert md[0] == ("| row | switches | ARQ 2 m/s -45 deg (paper 10/10) | QUAD 3.5 m/s +0 deg (paper 0/10) |")
    assert md[2] == ("| default (EKF2-like estimator) | - | **1/3** (1/3 strict); hover 1.8-2.5 s; pitch -72..+20; "
                     "P1 x2, P4 x1 | - |")
    assert md[3] == (f"| {A.ROW_LABELS['together']} | {', '.join(A.TOGETHER)} | **1/1** (0/1 strict); "
                     "hover 1.4-1.4 s; pitch -30..+20 | - |")
    assert len(md) == 4
