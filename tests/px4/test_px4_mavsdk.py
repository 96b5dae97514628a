"""An unmodified MAVSDK 4.x client flies real PX4 + our physics (`arq-sim serve --autopilot px4`),
as it would fly PX4 SITL with Gazebo: health, arm, OFFBOARD climb and hold, LAND, disarm."""
import asyncio
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytestmark = [pytest.mark.px4, pytest.mark.e2e, pytest.mark.slow]
pytest.importorskip("mavsdk.asyncio")

from mavsdk.asyncio import Autopilot, ComponentType, Configuration, Mavsdk  # noqa: E402
from mavsdk.asyncio.plugins.action import ActionAsync  # noqa: E402
from mavsdk.asyncio.plugins.offboard import OffboardAsync, PositionNedYaw  # noqa: E402
from mavsdk.asyncio.plugins.telemetry import FlightMode, LandedState, TelemetryAsync  # noqa: E402

REPO = Path(__file__).resolve().parents[2]


async def _until(coro_fn, pred, timeout_s: float, what: str):
    t_end = time.monotonic() + timeout_s
    last = None
    while time.monotonic() < t_end:
        last = await coro_fn()
        if pred(last):
            return last
        await asyncio.sleep(0.1)
    if hasattr(last, "is_armable"):
        last = {k: getattr(last, k) for k in dir(last) if k.startswith("is_")}
    raise AssertionError(f"timed out waiting for {what}; last value {last!r}")


async def _fly(port: int) -> dict:
    async with Mavsdk(Configuration.create_with_component_type(ComponentType.GROUND_STATION)) as mavsdk:
        await mavsdk.add_any_connection(f"udpin://127.0.0.1:{port}")
        system = await mavsdk.first_autopilot(timeout_s=20.0)
        assert system is not None, "MAVSDK found no autopilot"
        action, offboard, telem = ActionAsync(system), OffboardAsync(system), TelemetryAsync(system)
        out: dict = {"autopilot": Autopilot(int(await system.autopilot_type()))}
        health = await _until(telem.health, lambda h: h.is_local_position_ok, 20, "local position")
        out["global_position_ok"] = health.is_global_position_ok
        # PX4 boots in Position mode, which needs manual control to arm (no RC here, and no GNSS for
        # Hold): as on a mocap robot, switch to OFFBOARD first (setpoints streaming), then arm
        await offboard.set_position_ned(PositionNedYaw(0.0, 0.0, -1.0, 0.0))
        await offboard.start()
        out["mode"] = await _until(telem.flight_mode, lambda m: int(m) == FlightMode.OFFBOARD, 5, "OFFBOARD")
        await action.arm()
        await _until(telem.position_velocity_ned, lambda p: abs(p.position.down_m + 1.0) < 0.05, 20, "climb to 1 m")
        await asyncio.sleep(1.0)
        downs = []
        for _ in range(20):
            downs.append((await telem.position_velocity_ned()).position.down_m)
            await asyncio.sleep(0.05)
        out["hold_err_m"] = max(abs(d + 1.0) for d in downs)
        await action.land()
        await _until(telem.landed_state, lambda s: int(s) == LandedState.ON_GROUND, 30, "landed")
        await _until(telem.armed, lambda a: not a, 10, "PX4's auto-disarm")
        return out


def test_mavsdk_flies_px4_with_our_quad_physics(px4_build, tmp_path):
    cmd = [sys.executable, "-m", "arq_experiments.cli", "serve", "--autopilot", "px4", "--px4", str(px4_build.root),
           "--robot", "quad", "--px4-log", str(tmp_path / "px4"), "--duration", "120"]
    proc = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        text = ""
        t_end = time.monotonic() + 120
        while "udpin://" not in text:
            line = proc.stdout.readline()
            assert line and time.monotonic() < t_end, f"no banner: {text} {proc.stderr.read()[-1500:]}"
            text += line
        port = int(re.search(r"udpin://127\.0\.0\.1:(\d+)", text).group(1))
        out = asyncio.run(asyncio.wait_for(_fly(port), timeout=100))
    finally:
        proc.send_signal(signal.SIGTERM)
        proc.communicate(timeout=60)
    assert out["autopilot"] == Autopilot.PX4 and out["mode"] == FlightMode.OFFBOARD
    assert out["global_position_ok"] is False  # mocap only: no GNSS
    assert out["hold_err_m"] < 0.1, out
