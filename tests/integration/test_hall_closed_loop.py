"""The companion's arm estimate in closed-loop flight agrees with the simulated arms.

End to end in lockstep (arq_experiments/runner.py): the real CompanionCore flies the wall mission at
2 m/s, 0 deg; its Hall chain (decoder, calibration, arm filter) reads the bytes of the emulated Nano,
whose sensor model (sim_bridge/hall_sensor.py) is written independently of the companion's
calibration (companion/hall/calibration.py). Both model the same A1302 and magnet, so with both
right the companion's estimated deflection is the true one; an error on either side (a wrong
gain, quiescent voltage or gap) shows up as a bias here instead of cancelling out.
"""
from __future__ import annotations

import numpy as np

from companion.config import default_config
from arq_experiments.collision import plan_for, trial_walls
from arq_experiments.runner import LockstepRun
from sim_bridge.dynamics.state import ARM_LEN

#: One ADC count at free length is 5 V / 1024 / (0.117 V/mm) = 0.042 mm (docs/hall.md s.1). The
#: companion reconstructs each count's bin centre and its arm filter averages the 5 mV noise over
#: ~16 frames, so a correct chain has no bias beyond a fraction of a count (measured: 0.004 mm).
STEADY_BIAS_TOL_M = 0.05e-3


def _fly_to_the_wall():
    plan_x, start_x = plan_for("arq", 2.0, 0.0)
    cfg = default_config("arq", mission={"settle_s": 1.5, "takeoff_speed_m_s": 1.0, "hover_s": 3.0,
                                         "wall_speed_m_s": 2.0, "wall_pitch_deg": 0.0, "wall_plan_x_m": plan_x})
    run = LockstepRun("arq", "wall", cfg, seed=0, walls=trial_walls(), start_pos_nwu_m=(start_x, 0.0, 0.0))
    free_length_m = run.ls.world.params.arm_length_m
    t_s, true_defl, est_defl = [], [], []
    core_step = run.core.step

    def step(t, inputs):  # the companion's estimate after each cycle, beside the truth at that time
        out = core_step(t, inputs)
        a = run.core.arm_state
        t_s.append(t)
        true_defl.append(free_length_m - run.ls.world.state.x[ARM_LEN])
        est_defl.append(np.full(4, np.nan) if a is None or a.stale else np.asarray(a.deflection_m))
        return out

    run.core.step = step
    world = run.ls.world
    res = run.run(12.0, stop=lambda r: world.first_wall_contact_t_s is not None and world.t_s > world.first_wall_contact_t_s + 0.1)
    assert not res.failures and res.first_contact_t_s is not None, "the robot never reached the wall"
    return np.asarray(t_s), np.asarray(true_defl), np.asarray(est_defl), res.first_contact_t_s


def test_estimated_arm_deflection_matches_the_simulated_arms():
    t, true_defl, est, t_contact = _fly_to_the_wall()
    # Steady flight (take-off, hover, approach; before the wall): the arms carry no axial load
    # (thrust is perpendicular to them), so truth and estimate are both ~0, and must agree in mean.
    steady = np.isfinite(est[:, 0]) & (t > 1.0) & (t < t_contact - 0.05)
    assert steady.sum() > 1000
    assert np.abs(true_defl[steady]).max() < 0.01e-3
    bias = (est[steady] - true_defl[steady]).mean(axis=0)
    assert np.all(np.abs(bias) < STEADY_BIAS_TOL_M), f"estimated - true arm deflection in steady flight: {bias * 1e3} mm"
    # The wall contact: the loaded front arms (1, 2) compress by ~1.6 mm and the estimate follows
    # (the constant-velocity filter overshoots the turning point a little: within 20 %).
    win = (t >= t_contact) & (t <= t_contact + 0.1)
    peak_true, peak_est = true_defl[win].max(axis=0), np.nanmax(est[win], axis=0)
    assert np.all(peak_true[:2] > 1.0e-3)
    assert np.all(np.abs(peak_est[:2] / peak_true[:2] - 1.0) < 0.2), (peak_est * 1e3, peak_true * 1e3)
