"""One time base: the autopilot's clock (time_boot_ms) reaches signals.csv as t_autopilot_s, each
detector's own detections are logged, and companion-clock times can be put on the autopilot's clock."""
from __future__ import annotations

import io
from dataclasses import replace

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink2

from arq_contracts.types import ImpactEvent, ImpactSource
from companion.config import default_config
from companion.core import CompanionCore
from companion.logs import companion_to_autopilot_s
from companion.mavlink import codec
from test_core import DT, FakeHall, Plant


def _msg(build):
    tx = mavlink2.MAVLink(io.BytesIO(), srcSystem=1, srcComponent=1)
    rx = mavlink2.MAVLink(io.BytesIO(), srcSystem=1, srcComponent=191)
    (m,) = rx.parse_buffer(build(tx).pack(tx))
    return m


def test_vehicle_state_carries_the_older_time_boot_ms_of_pose_and_attitude():
    tel = codec.TelemetryState()
    tel.update(100.0, _msg(lambda tx: tx.local_position_ned_encode(12_340, 1.0, 2.0, -3.0, 0, 0, 0)))
    assert tel.vehicle() is None
    tel.update(100.004, _msg(lambda tx: tx.attitude_quaternion_encode(12_345, 1, 0, 0, 0, 0, 0, 0)))
    v = tel.vehicle()
    assert v.t_s == 100.0 and v.t_autopilot_s == pytest.approx(12.340)  # both the pose's: the older
    tel.update(100.008, _msg(lambda tx: tx.local_position_ned_encode(12_350, 1.0, 2.0, -3.0, 0, 0, 0)))
    assert tel.vehicle().t_autopilot_s == pytest.approx(12.345)  # now the attitude is the older


class _ImuOnce:
    """An IMU detector that fires once, at t_fire_s (the Hall one flies ARQ: this one is only logged)."""

    def __init__(self, t_fire_s: float):
        self.t_fire_s, self.fired = t_fire_s, False

    def update(self, s, q, *rest):
        if s.t_s >= self.t_fire_s and not self.fired:
            self.fired = True
            return ImpactEvent(s.t_s, ImpactSource.IMU, (0.0, 1.0, 0.0), (0.0, 1.0, 0.0), (), 9.0, 0.0)
        return None


def test_signals_carry_the_autopilot_time_and_each_detectors_own_detections():
    cfg = default_config("arq")
    plant = Plant(cfg.vehicle.mass_kg, cfg.vehicle.max_total_thrust_N, wall_x=2.75)
    hall = FakeHall(plant)
    core = CompanionCore(cfg, "wall", hall_pipeline=hall, imu_detector=_ImuOnce(3.0))
    t, rows = 0.0, []
    while t < 30 and not core.done:
        inp = plant.inputs(t)
        inp = replace(inp, vehicle=replace(inp.vehicle, t_autopilot_s=t + 1000.0))  # another clock
        out = core.step(t, inp)
        rows.append(out.signals)
        plant.apply(t, out)
        t += DT
    assert core.completed and len(core.sup.impacts) == 1
    assert all(s.t_autopilot_s == pytest.approx(s.t_s + 1000.0) for s in rows)
    hall_rows = [s for s in rows if s.hall_impact_t_s is not None]
    imu_rows = [s for s in rows if s.imu_impact_t_s is not None]
    assert len(hall_rows) == 1 and len(imu_rows) == 1
    (h,), (i,) = hall_rows, imu_rows
    assert h.hall_impact_t_s == core.sup.impacts[0].t_s and h.hall_impact_dir_nwu == (1.0, 0.0, 0.0)
    assert h.imu_impact_t_s is None and i.hall_impact_t_s is None
    assert i.imu_impact_t_s == pytest.approx(3.0, abs=DT) and i.imu_impact_dir_nwu == (0.0, 1.0, 0.0)
    assert rows[-1].impact_count == 1  # the IMU detection was logged, not acted on


def _synthetic_log(offset_s, drift, n=5000, period_s=0.004, telemetry_s=0.01, transport_s=0.0007, seed=0):
    """Rows of a companion at 250 Hz using 100 Hz poses: t_s - t_autopilot_s = clock offset (with a
    drift) + transport + the pose's age at the cycle; a few cycles stamped 15 ms late (descheduled)."""
    rng = np.random.default_rng(seed)
    t_s = 10.0 + period_s * np.arange(n) + rng.normal(0.0, 1e-4, n)
    clock_ap = t_s - (offset_s + drift * (t_s - t_s[0]))  # the autopilot's clock at each cycle
    t_ap = np.floor((clock_ap - transport_s) / telemetry_s) * telemetry_s  # the freshest pose that arrived
    late = rng.random(n) < 0.01
    t_s = t_s - np.where(late, 0.015, 0.0)  # stamped, then descheduled: its pose looks early
    return t_s, t_ap, late


@pytest.mark.parametrize("offset_s, drift", [(0.0, 0.0), (-1.1957, 0.0), (5.0, 5e-5)])  # 5e-5: a cheap crystal
def test_companion_times_go_onto_the_autopilot_clock(offset_s, drift):
    t_s, t_ap, late = _synthetic_log(offset_s, drift)
    mapped = companion_to_autopilot_s(t_s, t_s, t_ap)
    truth = t_s - (offset_s + drift * (t_s - t_s[0]))
    err = (mapped - truth)[~late]
    # early by the transport (0.7 ms) and the percentile's slack, never by a telemetry period (10 ms)
    # of pose age as each row's own t_s - t_autopilot_s would be
    assert np.all((err < 0.0) & (err > -0.0007 - 0.0015)), (err.min(), err.max())
    naive = (t_ap + (t_s - t_ap)[0]) - truth  # one row's offset for all: off by that row's pose age
    assert np.ptp(naive[~late]) > 0.008


def test_an_autopilot_running_behind_is_followed_within_a_telemetry_period():
    # the simulator falls 50 ms behind the wall clock for 0.3 s (contact on a loaded machine), then
    # catches up: its poses arrive late, and the companion's times must not run ahead of its clock
    t_s, t_ap, late = _synthetic_log(0.5, 0.0)
    truth = t_s - 0.5
    behind = (t_s > 20.0) & (t_s < 20.3)
    # the autopilot's clock at each cycle: stalls for 50 ms, runs 50 ms behind, catches up in a burst
    t_sim = np.where(behind, truth - np.clip(t_s - 20.0, 0.0, 0.05), truth)
    t_ap = np.where(behind, np.floor((t_sim - 0.0007) / 0.01) * 0.01, t_ap)
    mapped = companion_to_autopilot_s(t_s, t_s, t_ap)
    err = (mapped - t_sim)[~late]
    assert np.abs(err).max() < 0.01 + 0.004 + 0.001, np.abs(err).max()  # a period, a cycle, the jitter
    # without the cap, the lower envelope alone would be 50 ms ahead there
    assert np.abs((mapped - t_sim)[behind & ~late]).max() < 0.015


def test_without_any_autopilot_time_there_is_no_mapping():
    with pytest.raises(ValueError, match="t_autopilot_s"):
        companion_to_autopilot_s([1.0], [1.0, 2.0], [np.nan, np.nan])


def test_times_are_logged_to_the_microsecond_after_an_hour(tmp_path):
    import csv

    from arq_contracts.types import CoreSignals
    from companion.logs import SignalCsv

    w = SignalCsv(tmp_path / "s.csv")
    w.write(3600.123456, CoreSignals(t_s=3600.123456, phase="hover", t_autopilot_s=7200.654321, pitch_deg=1.23456789))
    w.close()
    (row,) = csv.DictReader(open(tmp_path / "s.csv", newline=""))
    assert row["t_s"] == "3600.123456" and row["t_autopilot_s"] == "7200.654321"
    assert row["pitch_deg"] == "1.23457"  # the rest keeps 6 significant digits
