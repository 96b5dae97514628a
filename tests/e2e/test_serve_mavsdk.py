"""An unmodified MAVSDK 4.x client (native binding) flies `arq-sim serve` as it would fly PX4 SITL."""
from __future__ import annotations

import asyncio
import time

import pytest

pytestmark = pytest.mark.e2e

mavsdk_asyncio = pytest.importorskip("mavsdk.asyncio")

from mavsdk.asyncio import Autopilot, ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.offboard import Attitude, OffboardAsync, PositionNedYaw  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import FlightMode, LandedState, TelemetryAsync  # noqa: E402

from _serve_helpers import serve  # noqa: E402


async def _until(coro_fn, pred, timeout_s: float, what: str):
    t_end = time.monotonic() + timeout_s
    last = None
    while time.monotonic() < t_end:
        last = await coro_fn()
        if pred(last):
            return last
        await asyncio.sleep(0.1)
    raise AssertionError(f"timed out waiting for {what}; last value {last!r}")


async def _fly(port: int, robot: str) -> dict:
    cfg = Configuration.create_with_component_type(ComponentType.GROUND_STATION)
    async with Mavsdk(cfg) as mavsdk:
        await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await mavsdk.first_autopilot(timeout_s=10.0)
        assert system is not None, "MAVSDK found no autopilot"
        action, offboard, telem = ActionAsync(system), OffboardAsync(system), TelemetryAsync(system)
        out: dict = {"autopilot": Autopilot(int(await system.autopilot_type()))}
        health = await _until(telem.health, lambda h: h.is_local_position_ok and h.is_armable
                              and h.is_gyrometer_calibration_ok and h.is_accelerometer_calibration_ok, 10, "health")
        out["global_position_ok"] = health.is_global_position_ok
        await telem.set_rate_position_velocity_ned(50.0)

        await action.arm()
        await offboard.set_position_ned(PositionNedYaw(0.0, 0.0, -1.5, 0.0))
        await offboard.start()
        # the ACK came back; the next HEARTBEAT shows the mode (MAVSDK itself waits up to ~3 s for it)
        out["mode_after_start"] = await _until(telem.flight_mode, lambda m: int(m) == FlightMode.OFFBOARD, 3, "OFFBOARD")
        # climb, then hold 2 s
        await _until(telem.position_velocity_ned, lambda p: abs(p.position.down_m + 1.5) < 0.05, 12, "climb to 1.5 m")
        downs = []
        t_end = time.monotonic() + 2.0
        while time.monotonic() < t_end:
            downs.append((await telem.position_velocity_ned()).position.down_m)
            await asyncio.sleep(0.05)
        out["hold_err_m"] = max(abs(d + 1.5) for d in downs)

        # attitude setpoints: level at hover thrust, then land from there
        hover = 0.49  # QUAD: mass 1.218 kg * g / (4 * 6.09 N), docs/mavlink.md
        await offboard.set_attitude(Attitude(0.0, 0.0, 0.0, hover))
        await asyncio.sleep(1.0)
        out["mode_attitude"] = FlightMode(int(await telem.flight_mode()))
        out["down_after_attitude_m"] = (await telem.position_velocity_ned()).position.down_m

        await action.land()
        await _until(telem.landed_state, lambda s: int(s) == LandedState.ON_GROUND, 15, "landed")
        await action.disarm()  # (PX4 would also auto-disarm 2 s after landing; disarming twice is fine)
        await _until(telem.armed, lambda a: not a, 3, "disarmed")
        out["final_down_m"] = (await telem.position_velocity_ned()).position.down_m
        return out


def test_mavsdk_connects_arms_offboard_climbs_holds_attitude_lands(tmp_path):
    with serve(robot="quad", duration_s=60, tmp_path=tmp_path) as (proc, port, _):
        out = asyncio.run(asyncio.wait_for(_fly(port, "quad"), timeout=50))
    assert out["autopilot"] == Autopilot.PX4
    # serve has a GNSS receiver by default, as PX4 SITL (PX4 sets the GPS bit only while fusing GNSS; with
    # --gnss off, mocap only, MAVSDK's global position health stays false, as on PX4)
    assert out["global_position_ok"] is True
    assert out["mode_after_start"] == FlightMode.OFFBOARD
    assert out["hold_err_m"] < 0.1, out
    assert out["mode_attitude"] == FlightMode.OFFBOARD
    assert abs(out["down_after_attitude_m"] + 1.5) < 0.3, out
    assert abs(out["final_down_m"]) < 0.15, out
    assert proc.returncode == 0, proc.stderr_text
