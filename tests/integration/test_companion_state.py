"""--companion-state mocap in lockstep with the emulated autopilot: the world's motion-capture stream and a
collision trial flown on it (companion/state_source.py, docs/companion.md "State source")."""
from __future__ import annotations

import numpy as np
import pytest

from arq_contracts.errors import UserError
from arq_experiments.collision import run_trial
from companion.mocap import decode_pose
from sim_bridge.lockstep import Lockstep
from sim_bridge.px4sitl.mocap import MocapStreamConfig


def test_the_emulated_world_publishes_the_mocap_stream_at_200_hz_after_its_latency():
    assert Lockstep(robot="quad", seed=0).mocap_out() == []  # off by default
    ls = Lockstep(robot="quad", seed=0, mocap_stream=MocapStreamConfig())
    ls.advance(0.098)
    poses = [decode_pose(d, ls.t_s) for d in ls.mocap_out()]
    # captured at 0, 5, ..., 95 ms; delivered 5 ms later: 0..90 ms are due at 98 ms
    assert [round(p.t_capture_s * 1e3) for p in poses] == list(range(0, 95, 5))
    assert [p.seq for p in poses] == list(range(19))
    truth = ls.truth.pos_nwu_m
    assert np.allclose(poses[-1].pos_nwu_m, truth, atol=0.005) and poses[-1].vel_nwu_m_s is not None
    ls.advance(0.002)
    assert [round(decode_pose(d, ls.t_s).t_capture_s * 1e3) for d in ls.mocap_out()] == [95]


@pytest.mark.slow
def test_arq_flies_the_wall_on_motion_capture_and_recovers():
    on_mocap: list[bool] = []
    warnings: list[str] = []

    def observe(run):
        on_mocap.append(run.companion.state.on_mocap)
        if run.core.sup.impacts and not warnings:
            warnings.extend(w for _, w in run.warnings)

    trial = run_trial("arq", 2.0, 0.0, 0, companion_state="mocap", observe=observe)
    assert trial.success and trial.success_strict, trial.reasons + trial.reasons_strict
    assert trial.detector == "hall"
    # on the motion capture from the first cycles to the end, never fell back
    assert all(on_mocap[50:]) and not any("stale" in w for w in warnings)


def test_a_bad_companion_state_is_a_one_line_error():
    with pytest.raises(UserError, match="--companion-state must be one of autopilot, mocap"):
        run_trial("arq", 2.0, 0.0, 0, companion_state="vicon")
