"""[estimation].state_source: which VehicleState the core gets (companion/state_source.py), and its config."""
from __future__ import annotations

import math

import pytest

from arq_contracts.errors import UserError
from arq_contracts.quat import q_from_euler
from arq_contracts.types import VehicleState
from companion.config import EstimationConfig, default_config, load_config
from companion.mocap import MocapPose
from companion.rotation import pitch_of, tilt_of, yaw_of
from companion.state_source import MocapStateSelector, with_yaw


def _autopilot(t_s=1.0, roll=0.1, pitch=-0.2, yaw=0.3) -> VehicleState:
    return VehicleState(t_s, (1.0, 2.0, 3.0), (0.5, 0.0, 0.0), q_from_euler(roll, pitch, yaw), (0.1, 0.2, 0.3),
                        t_autopilot_s=0.99)


def _pose(t_s, x=0.0, vel=(2.0, 0.0, 0.0), yaw=-0.4) -> MocapPose:
    return MocapPose(t_s, (x, -1.0, 1.5), q_from_euler(0.0, 0.0, yaw), vel, t_capture_s=t_s - 0.005)


def test_with_yaw_replaces_the_heading_and_keeps_the_tilt():
    q = q_from_euler(0.3, -0.5, 1.2)
    out = with_yaw(q, -2.0)
    assert yaw_of(out) == pytest.approx(-2.0)
    assert tilt_of(out) == pytest.approx(tilt_of(q))
    assert pitch_of(out) == pytest.approx(pitch_of(q))


def test_the_default_is_the_autopilots_estimate():
    assert default_config("arq").estimation.state_source == "autopilot"


def test_fresh_mocap_gives_position_velocity_yaw_and_keeps_the_autopilots_tilt_and_rates():
    sel = MocapStateSelector(EstimationConfig(state_source="mocap"))
    ap = _autopilot()
    v, warnings = sel.select(1.0, [_pose(1.0)], ap)
    assert v.pos_nwu_m == (0.0, -1.0, 1.5) and v.vel_nwu_m_s == (2.0, 0.0, 0.0)
    assert yaw_of(v.q_wxyz) == pytest.approx(-0.4)
    assert tilt_of(v.q_wxyz) == pytest.approx(tilt_of(ap.q_wxyz))
    assert v.omega_flu_rad_s == ap.omega_flu_rad_s and v.t_autopilot_s == ap.t_autopilot_s
    assert any("state from motion capture" in w for w in warnings)
    # a silent autopilot still ages the state: its attitude is as old as its last message
    v, _ = sel.select(1.3, [_pose(1.3)], ap)
    assert v.t_s == ap.t_s


def test_no_autopilot_state_yet_means_no_state():
    sel = MocapStateSelector(EstimationConfig(state_source="mocap"))
    assert sel.select(0.0, [_pose(0.0)], None) == (None, [])


def test_stale_mocap_falls_back_to_the_autopilot_with_a_warning_and_resumes():
    cfg = EstimationConfig(state_source="mocap", mocap_stale_s=0.2)
    sel = MocapStateSelector(cfg)
    ap = _autopilot()
    sel.select(1.0, [_pose(1.0)], ap)
    v, w = sel.select(1.2, [], ap)  # exactly mocap_stale_s old: still used
    assert v.pos_nwu_m == (0.0, -1.0, 1.5) and w == []
    v, w = sel.select(1.21, [], ap)
    assert v is ap
    assert len(w) == 1 and "motion capture stale" in w[0] and "autopilot's estimate" in w[0]
    v, w = sel.select(1.25, [], ap)
    assert v is ap and w == []  # one warning per switch
    v, w = sel.select(1.3, [_pose(1.3, x=0.2)], ap)
    assert v.pos_nwu_m[0] == 0.2 and "again" in w[0]
    assert sel.fallbacks == 1


@pytest.mark.parametrize("mode,stream_vel", [("stream", None), ("difference", (9.0, 9.0, 9.0))])
def test_differenced_velocity_when_the_stream_has_none_or_when_asked(mode, stream_vel):
    sel = MocapStateSelector(EstimationConfig(state_source="mocap", mocap_velocity=mode, mocap_vel_cutoff_hz=20.0))
    ap = _autopilot()
    v_true = 1.5
    v = None
    for k in range(60):  # 0.3 s at 200 Hz, moving at 1.5 m/s in x
        t = 1.0 + 0.005 * k
        v, _ = sel.select(t, [_pose(t, x=v_true * t, vel=stream_vel)], ap)
        if k == 0:
            assert v is ap  # one pose: no velocity yet, so the autopilot's estimate
    assert v.vel_nwu_m_s[0] == pytest.approx(v_true, rel=1e-6)
    assert v.vel_nwu_m_s[1] == pytest.approx(0.0, abs=1e-9)


def test_differenced_velocity_is_low_passed():
    cutoff = 20.0
    sel = MocapStateSelector(EstimationConfig(state_source="mocap", mocap_velocity="difference",
                                              mocap_vel_cutoff_hz=cutoff))
    ap = _autopilot()
    sel.select(1.0, [_pose(1.0, x=0.0)], ap)
    sel.select(1.005, [_pose(1.005, x=0.0)], ap)  # at rest: the first difference is 0
    v, _ = sel.select(1.01, [_pose(1.01, x=0.01)], ap)  # a 1 cm jump: raw 2 m/s
    alpha = 0.005 / (0.005 + 1.0 / (2 * math.pi * cutoff))
    assert v.vel_nwu_m_s[0] == pytest.approx(alpha * 2.0)


@pytest.mark.parametrize("text,needle", [
    ("[estimation]\nstate_source = 'vicon'\n", "[estimation].state_source"),
    ("[estimation]\nmocap_velocity = 'fast'\n", "[estimation].mocap_velocity"),
    ("[estimation]\nmocap_stale_s = 0\n", "[estimation].mocap_stale_s"),
    ("[estimation]\nmocap_vel_cutoff_hz = 1000\n", "[estimation].mocap_vel_cutoff_hz"),
])
def test_bad_values_are_one_line_errors(tmp_path, text, needle):
    p = tmp_path / "c.toml"
    p.write_text(text)
    with pytest.raises(UserError) as e:
        load_config(p)
    assert needle in str(e.value) and "\n" not in str(e.value)


def test_mocap_state_without_a_mocap_input_is_refused():
    from pymavlink.dialects.v20 import common as M

    from companion.core import CompanionCore
    from companion.cycle import CompanionCycle
    from companion.mavlink.session import OffboardSession

    cfg = default_config("quad", estimation={"state_source": "mocap"})
    mav = M.MAVLink(None)
    cycle = CompanionCycle(CompanionCore(cfg, "hover"), OffboardSession(mav, cfg), mavlink=None)
    with pytest.raises(UserError, match=r"state_source = \"mocap\" needs a motion-capture input"):
        cycle.open(0.0)
