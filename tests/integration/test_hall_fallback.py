"""Hall data stops in flight: the ARQ falls back to IMU impact detection and still recovers.

End to end in lockstep (arq_experiments/runner.py): the real CompanionCore flies the wall mission
at 2 m/s, 0 deg; the emulated Nano's bytes stop reaching the companion (`hall_cut_at_s`) about a
second before the planned contact, as if the Hall cable came loose.
"""
from __future__ import annotations

from companion.config import default_config
from arq_contracts.types import ImpactSource
from arq_experiments.collision import WALL_X_M, plan_for, trial_walls
from arq_experiments.runner import LockstepRun

FALLBACK = "Hall data stopped: falling back to IMU impact detection"
CUT_S = 5.0  # the wall contact of this seed's flight is at ~6.2 s (mission clock: settle, take-off, hover, approach)


def _wall_run(hall_cut_at_s):
    plan_x, start_x = plan_for("arq", 2.0, 0.0)
    cfg = default_config("arq", mission={"settle_s": 1.5, "takeoff_speed_m_s": 1.0, "hover_s": 3.0,
                                         "wall_speed_m_s": 2.0, "wall_pitch_deg": 0.0, "wall_plan_x_m": plan_x})
    run = LockstepRun("arq", "wall", cfg, seed=0, walls=trial_walls(), start_pos_nwu_m=(start_x, 0.0, 0.0),
                      hall_cut_at_s=hall_cut_at_s)
    warnings = []  # (t_s, text): every warning the core emits (the runner does not keep them)
    step = run.core.step

    def spy(t_s, inputs):
        out = step(t_s, inputs)
        warnings.extend((t_s, w) for w in out.warnings)
        return out

    run.core.step = spy
    return run, warnings


def test_hall_cut_before_impact_falls_back_to_imu_and_recovers():
    run, warnings = _wall_run(CUT_S)
    res = run.run(60.0)
    assert not res.failures and run.core.failure is None
    fc = res.first_contact_t_s
    assert fc is not None and fc > CUT_S + 0.5  # the cut happened well before the impact

    # the core noticed within hall_timeout_s (+ one control cycle) and said so, once
    timeout_s = run.cfg.recovery.hall_timeout_s
    fell_back = [t for t, w in warnings if w == FALLBACK]
    assert len(fell_back) == 1 and CUT_S < fell_back[0] <= CUT_S + timeout_s + 2 * run.dt_s
    assert not any("resumed" in w for _, w in warnings) and run.core.hall_fallback

    # the impact was still detected, by the IMU detector, promptly after the first contact
    impacts = run.core.sup.impacts
    assert len(impacts) >= 1 and impacts[0].source is ImpactSource.IMU
    assert 0.0 <= impacts[0].t_s - fc <= 0.05  # S1 (50 ms) as in the collision experiment
    assert impacts[0].direction_nwu[0] > 0.9  # towards the wall (+x)
    # the approach speed before the contact slowed the robot (flown at 2.0 m/s; the estimate lags)
    assert 1.8 <= impacts[0].speed_m_s <= 2.2, impacts[0].speed_m_s

    # the mission ran to the end (recovery, hover, landing) and the summary reports success
    assert run.core.done
    s = res.summary
    assert s["mission"] == "wall" and s["completed"] is True
    assert len(s["impacts"]) == len(impacts) and s["impacts"][0]["t_s"] == impacts[0].t_s
    # it landed below the recovery setpoint, off the wall (eq. 17: the setpoint is back along -x)
    p_r, final = run.core.sup.setpoint_nwu_m, s["final_pos_nwu_m"]
    assert p_r[0] < WALL_X_M - 0.2
    assert abs(final[0] - p_r[0]) < 0.1 and abs(final[1] - p_r[1]) < 0.1 and final[2] < 0.1


def test_without_the_cut_the_hall_pipeline_detects_and_no_fallback_is_reported():
    """Control for the test above: same flight, no cut -> Hall detection, no fallback warning."""
    run, warnings = _wall_run(None)
    run.run(60.0, stop=lambda r: bool(r.core.sup.impacts))
    assert run.core.sup.impacts and run.core.sup.impacts[0].source is ImpactSource.HALL
    assert not any("Hall data" in w for _, w in warnings) and not run.core.hall_fallback
