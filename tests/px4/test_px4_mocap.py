"""Motion capture through the companion on real PX4: simulator -> UDP-stream datagrams -> the
companion's MocapRelay -> ODOMETRY (VISION) on PX4's offboard link -> EKF2. And what happens when the
poses stop: the companion says so (warnings, mocap_age_s) and EKF2 stops vision fusion, as logged.
"""
import numpy as np
import pytest

from companion.config import CompanionConfig
from arq_experiments.px4_lockstep import px4_lockstep_run
from sim_bridge.px4sitl.session import MocapRoute, Px4Sitl, Px4SitlConfig
from sim_bridge.px4sitl.ulog import read_topic

pytestmark = [pytest.mark.px4, pytest.mark.slow]


class Watch:
    """Every cycle's warnings and mocap_age_s (what the companion's signals.csv gets)."""

    def __init__(self, run):
        self.warnings, self.age = [], []
        step = run.companion.step

        def watched(t_s):
            res = step(t_s)
            if res.outputs is not None:
                self.warnings += [(t_s, w) for w in res.outputs.warnings]
                s = res.outputs.signals
                self.age.append((t_s, s.mocap_age_s if s is not None else None))
            return res

        run.companion.step = watched


def test_hover_on_poses_forwarded_by_the_companion(px4_build, tmp_path):
    # SDLOG_PROFILE 3: the default set + estimator replay, which logs every vehicle_visual_odometry
    cfg = Px4SitlConfig(robot="arq", instances=(3, 9), mocap_route=MocapRoute.COMPANION,
                        extra_params={"SDLOG_PROFILE": 3})
    with Px4Sitl(px4_build, cfg, tmp_path / "px4") as sitl:
        run = px4_lockstep_run(sitl, "hover", CompanionConfig())
        w = Watch(run)
        t0 = sitl.world.t_s
        r = run.run(40.0)
        run.ls.close()
        relay = run.companion.mocap
        t1 = sitl.world.t_s
    assert r.summary["completed"] is True and not r.failures
    assert relay.forwarded == pytest.approx((t1 - t0) * 200.0, rel=0.02)  # every 200 Hz pose, once
    assert relay.dropped_late == relay.dropped_old == relay.source.bad == 0 and w.warnings == []
    ages = np.array([a for _, a in w.age if a is not None])
    assert len(ages) > 0.9 * len(w.age) and ages.max() <= 0.0081  # at most two 4 ms cycles old
    tr = r.trace
    hold = np.isin(tr["phase"], ("mission", "hover_post"))
    assert np.abs(tr["pos"][hold, 2] - np.asarray(tr["ref_pos"], dtype=float)[hold, 2]).max() <= 0.05
    # PX4 took them from its MAVLink link (not the simulator link) and EKF2 fused them
    ulog = sitl.process.ulogs[0]
    vo = read_topic(ulog, "vehicle_visual_odometry", ("position[0]",))
    after = vo["t_s"] > t0 + 1.0
    assert np.median(np.diff(vo["t_s"][after])) == pytest.approx(0.005, abs=0.0015)
    ev = read_topic(ulog, "estimator_aid_src_ev_pos", ("fused",))
    assert ev["fused"][ev["t_s"] > t0 + 1.0].mean() > 0.95


def test_poses_that_stop_are_said_and_ekf2_stops_vision_fusion(px4_build, tmp_path):
    cfg = Px4SitlConfig(robot="arq", instances=(3, 9), mocap_route=MocapRoute.COMPANION)
    with Px4Sitl(px4_build, cfg, tmp_path / "px4") as sitl:
        run = px4_lockstep_run(sitl, "hover", CompanionConfig())
        w = Watch(run)
        state = {}

        def cut(r) -> bool:  # 2 s into the hold the mocap stops (the camera system dies)
            if r.core.m.stage == "mission":
                state.setdefault("t", r.ls.t_s)
                if r.ls.t_s - state["t"] >= 2.0 and "cut" not in state:
                    state["cut"] = r.ls.t_s
                    sitl.bridge.mocap_sink = lambda datagram: None  # published into the void
            return "cut" in state and r.ls.t_s > state["cut"] + 3.0

        run.run(60.0, stop=cut)
        run.ls.close()
    t_cut = state["cut"]
    said = [(round(t - t_cut, 3), m) for t, m in w.warnings]
    assert [m.split(":")[0].split(" for")[0] for _, m in said][:2] == ["motion capture", "motion capture lost"]
    assert said[0][0] == pytest.approx(0.2, abs=0.02) and said[1][0] == pytest.approx(0.4, abs=0.02)
    assert "dead-reckons" in said[1][1]
    age = dict(w.age)
    last = max(t for t in age if t <= t_cut + 3.0)
    assert age[last] == pytest.approx(last - t_cut, abs=0.01)  # the signal column grows with the gap
    # PX4's EKF2 stopped fusing vision about 0.4 s after the last pose (2 x EV_MAX_INTERVAL)
    ulog = sitl.process.ulogs[0]
    ev = read_topic(ulog, "estimator_status_flags", ("cs_ev_pos",))
    on_before = ev["cs_ev_pos"][(ev["t_s"] > t_cut - 1.0) & (ev["t_s"] < t_cut)]
    off_after = ev["cs_ev_pos"][ev["t_s"] > t_cut + 0.6]
    assert on_before.all() and len(off_after) and not off_after.any()
