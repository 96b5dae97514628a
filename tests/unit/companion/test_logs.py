"""signals.csv: columns derived from CoreSignals' fields, named as the simulator's truth.csv names them."""
from __future__ import annotations

import csv
import dataclasses
import re

import pytest

from arq_contracts.types import CoreSignals
from companion.logs import CSV_COLUMNS, SIGNAL_COLUMNS, SignalCsv, signal_values
from sim_bridge.world import TRUTH_COLUMNS

FULL = CoreSignals(
    t_s=1.25, phase="recover", pos_nwu_m=(1.0, -2.0, 3.0), vel_nwu_m_s=(0.1, 0.2, -0.3), pitch_deg=-12.5,
    tilt_deg=12.75, ref_pos_nwu_m=(1.5, -2.5, 3.5), ref_vel_nwu_m_s=(0.0, 0.5, 0.0), thrust_N=21.0,
    q_des_wxyz=(0.9, 0.1, -0.2, 0.3), adc_counts=(500, 501, 502, 503), arm_length_m=(0.19, 0.18, 0.17, 0.16),
    deflection_m=(0.0, 0.01, 0.02, 0.03), hall_fallback=True, detector_mode="imu", hall_health="bad",
    impacts_rejected=3, impact_count=2, t_autopilot_s=7.5,
    hall_impact_t_s=1.246, hall_impact_dir_nwu=(1.0, 0.0, 0.0), imu_impact_t_s=1.25, imu_impact_dir_nwu=(0.8, 0.6, 0.0),
    mocap_age_s=0.005,
)


def test_columns_follow_the_fields_in_order():
    assert CSV_COLUMNS[:2] == ("t_s", "phase") and CSV_COLUMNS[-1] == "cycle_us"
    assert len(set(CSV_COLUMNS)) == len(CSV_COLUMNS)
    n = sum(len(v) if isinstance(v, tuple) else 1 for v in (getattr(FULL, f.name) for f in dataclasses.fields(FULL)))
    assert len(SIGNAL_COLUMNS) == n
    values = signal_values(FULL)
    assert tuple(values) == SIGNAL_COLUMNS  # every field, every component, in field order
    assert values["x_nwu_m"] == 1.0 and values["vz_nwu_m_s"] == -0.3 and values["ref_y_nwu_m"] == -2.5
    assert values["q_des_nwu_flu_w"] == 0.9 and values["q_des_nwu_flu_z"] == 0.3 and values["adc4_counts"] == 503
    assert values["l1_m"] == 0.19 and values["defl4_m"] == 0.03 and values["hall_fallback"] == 1
    assert values["t_autopilot_s"] == 7.5 and values["imu_impact_dir_y_nwu"] == 0.6


def test_the_estimate_has_the_truth_logs_column_names():
    # the companion's estimate and the simulator's truth can be joined by name
    shared = ["x_nwu_m", "y_nwu_m", "z_nwu_m", "vx_nwu_m_s", "vy_nwu_m_s", "vz_nwu_m_s", "l1_m", "l2_m", "l3_m", "l4_m"]
    assert set(shared) <= set(SIGNAL_COLUMNS) and set(shared) <= set(TRUTH_COLUMNS)


UNIT = re.compile(r"_(s|m|m_s|deg|N|us|counts)$")
DIMENSIONLESS = {"phase", "hall_fallback", "detector_mode", "hall_health", "impacts_rejected", "impact_count"}
UNIT_VECTOR = re.compile(r"_dir_[xyz]_nwu$")  # a direction: dimensionless, its frame named
QUATERNION = re.compile(r"^q_des_nwu_flu_[wxyz]$")  # body FLU -> world NWU


def test_every_column_names_its_unit():
    assert [c for c in CSV_COLUMNS if c not in DIMENSIONLESS and not UNIT.search(c)
            and not UNIT_VECTOR.search(c) and not QUATERNION.match(c)] == []
    # vectors also name their frame
    assert all("_nwu_" in c for c in CSV_COLUMNS if re.match(r"(ref_)?v?[xyz]_", c))


def test_truth_log_columns_name_their_unit_and_frame():
    assert [c for c in TRUTH_COLUMNS if c != "armed" and not UNIT.search(c) and not re.match(r"^q_nwu_flu_[wxyz]$", c)
            and not c.endswith("_rad_s")] == []
    assert all(re.search(r"_(nwu|flu)_", c) for c in TRUTH_COLUMNS if re.match(r"^(v|w)?[xyz]_", c))


def test_csv_round_trip_and_unknown_cells_empty(tmp_path):
    w = SignalCsv(tmp_path / "s.csv")
    w.write(1.25, FULL, cycle_us=812.5)
    w.write(1.5, CoreSignals(t_s=1.5, phase="wait"), cycle_us=3.0)
    w.write(1.75, {**signal_values(FULL), "cycle_us": 9.0})  # the flat form (companion/runtime.py)
    w.close()
    with open(tmp_path / "s.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert tuple(rows[0]) == CSV_COLUMNS and len(rows) == 3
    for c, v in signal_values(FULL).items():
        got = rows[0][c]
        assert (float(got) == pytest.approx(v, abs=1e-6)) if not isinstance(v, str) else got == v
    assert rows[0]["cycle_us"] == "812.5" and rows[0]["hall_fallback"] == "1"
    assert rows[1]["x_nwu_m"] == "" and rows[1]["q_des_nwu_flu_w"] == "" and rows[1]["impact_count"] == "0"
    assert rows[2] == {**rows[0], "cycle_us": "9"}
