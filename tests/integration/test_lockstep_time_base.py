"""One time base in lockstep: the companion's t_autopilot_s (the emulated PX4's time_boot_ms of the pose
it used) is the simulation time of that pose, i.e. truth.csv's t_s for the same instant."""
from __future__ import annotations

import numpy as np

from arq_experiments.runner import LockstepRun
from companion.config import default_config
from companion.logs import companion_to_autopilot_s
from sim_bridge.world import TRUTH_COLUMNS


def test_t_autopilot_s_is_the_truth_logs_time_of_the_same_instant():
    cfg = default_config("quad", mission={"takeoff_speed_m_s": 1.0})
    run = LockstepRun("quad", "hover", cfg, seed=0)
    truth_rows = []  # what `arq-sim serve --truth-log` writes, here at every control cycle
    res = run.run(4.0, stop=lambda r: truth_rows.append(r.ls.world.truth_row()) and False)
    truth = np.asarray(truth_rows)
    t_truth, z_truth = truth[:, TRUTH_COLUMNS.index("t_s")], truth[:, TRUTH_COLUMNS.index("z_nwu_m")]
    tr = res.trace
    t_s, t_ap, z_est = tr["t_s"], tr["t_autopilot_s"], tr["est_pos"][:, 2]
    ok = np.isfinite(t_ap)
    assert ok.sum() > 800  # a pose in (nearly) every cycle of 4 s at 250 Hz
    period_s = 1.0 / cfg.link.telemetry_hz
    age = t_s[ok] - t_ap[ok]  # in lockstep the companion's clock is the simulation's
    assert age.min() >= 0.0 and age.max() <= period_s + 1e-9, (age.min(), age.max())
    # the 250 Hz cycle reads each 100 Hz pose 0-8 ms after it was sent: the send time, not the arrival
    assert np.ptp(age) >= 0.5 * period_s

    # the estimate matches the truth log best at t_autopilot_s (give or take the emulated mocap's
    # 200 Hz hold), not a telemetry period or more away: the climb at 1 m/s makes 10 ms = 1 cm
    climbing = ok & (tr["vel"][:, 2] > 0.5)
    assert climbing.sum() > 100
    shifts = np.arange(-0.03, 0.0301, 0.001)
    rms = [np.sqrt(np.mean((z_est[climbing] - np.interp(t_ap[climbing] + d, t_truth, z_truth)) ** 2)) for d in shifts]
    best = shifts[int(np.argmin(rms))]
    assert abs(best) < period_s, best
    assert min(rms) < 0.002 and rms[0] > 5 * min(rms) and rms[-1] > 5 * min(rms)

    # and companion-clock times map onto it with no offset (every pose is read the cycle it is sent)
    assert np.allclose(companion_to_autopilot_s(t_s, t_s, t_ap), t_s, atol=1e-9)
