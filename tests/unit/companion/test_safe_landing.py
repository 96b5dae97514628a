"""The terminal-failure policy's ladder, pure: LAND -> NAV_LAND -> HOLD -> LAND ..., never DISARM in the air."""
from __future__ import annotations

import pytest

from arq_contracts.types import AutopilotStatus, Request, VehicleState
from companion.safe_landing import LandingOutcome, SafeLanding, SafeLandingConfig, VehicleAtExit, airborne

CFG = SafeLandingConfig()
DT = 0.01


def _drive(landing, mode_of, z_of, armed_of=lambda t: True, landed_of=lambda t: False, t_end=200.0):
    t, asked = 0.0, []
    while not landing.done and t < t_end:
        st = AutopilotStatus(t, armed_of(t), mode_of(t, asked), landed_of(t))
        for r in landing.update(t, st, VehicleState(t, (0.0, 0.0, z_of(t)), (0.0, 0.0, 0.0), (1.0, 0.0, 0.0, 0.0))):
            asked.append((t, r))
        t = round(t + DT, 6)
    return asked


def _mode_follows(t, asked):
    """PX4 accepts every mode order (NAV_LAND switches to LAND)."""
    last = [r for _, r in asked if r is not Request.DISARM]
    return {Request.LAND: "LAND", Request.NAV_LAND: "LAND", Request.HOLD: "HOLD"}[last[-1]] if last else "OFFBOARD"


def test_a_vehicle_that_descends_gets_one_land_and_is_left_to_px4():
    landing = SafeLanding(0.0)
    z = lambda t: max(1.0 - 0.7 * t, 0.0)  # noqa: E731
    asked = _drive(landing, _mode_follows, z, armed_of=lambda t: t < 4.0, landed_of=lambda t: t > 1.6)
    assert [r for _, r in asked] == [Request.LAND]
    assert landing.report().outcome is LandingOutcome.DISARMED and landing.report().duration_s == pytest.approx(4.0)


def test_stuck_vehicle_climbs_the_ladder_never_disarms_and_gives_up_bounded():
    landing = SafeLanding(0.0)
    asked = _drive(landing, _mode_follows, lambda t: 0.24)
    kinds = [r for _, r in asked]
    assert Request.DISARM not in kinds
    firsts = []
    for t, r in asked:
        if not firsts or firsts[-1][1] is not r:
            firsts.append((t, r))
    assert [r for _, r in firsts[:5]] == [Request.LAND, Request.NAV_LAND, Request.HOLD, Request.LAND, Request.NAV_LAND]
    assert [t for t, _ in firsts[:4]] == pytest.approx([0.0, CFG.stuck_s, 2 * CFG.stuck_s, 2 * CFG.stuck_s + CFG.hold_s],
                                                       abs=2 * DT)
    rep = landing.report()
    assert rep.outcome is LandingOutcome.AIRBORNE and rep.duration_s == pytest.approx(CFG.max_wait_s, abs=2 * DT)
    assert rep.height_m == 0.24


def test_land_is_re_requested_each_second_until_the_mode_shows_it():
    landing = SafeLanding(0.0)
    asked = _drive(landing, lambda t, a: "OFFBOARD" if t < 2.5 else "LAND", lambda t: max(1.0 - 0.3 * t, 0.0),
                   armed_of=lambda t: t < 4.0, landed_of=lambda t: t > 3.4)
    assert [t for t, r in asked] == pytest.approx([0.0, 1.0, 2.0], abs=2 * DT) and {r for _, r in asked} == {Request.LAND}


def test_landed_but_not_disarmed_asks_disarm_only_on_the_ground():
    landing = SafeLanding(0.0)
    asked = _drive(landing, _mode_follows, lambda t: 0.0, landed_of=lambda t: t >= 1.0, t_end=20.0)
    disarms = [t for t, r in asked if r is Request.DISARM]
    assert disarms and disarms[0] == pytest.approx(1.0 + CFG.disarm_wait_s, abs=2 * DT)
    assert landing.report().outcome is LandingOutcome.ARMED_ON_GROUND  # PX4 here never disarms


def test_vehicle_state_at_exit():
    assert not airborne(None) and not airborne(AutopilotStatus(0.0, True, "LAND", True))
    assert airborne(AutopilotStatus(0.0, True, "LAND", False))
    v = VehicleAtExit.of(AutopilotStatus(0.0, True, "HOLD", False), VehicleState(0.0, (0, 0, 1.5), (0, 0, 0), (1, 0, 0, 0)))
    assert v.armed_in_air and v.to_json() == {"armed": True, "in_air": True, "mode": "HOLD", "height_m": 1.5}
    assert not VehicleAtExit.of(None, None).armed_in_air
