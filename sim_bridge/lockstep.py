"""In-process runner: the same World that `arq-sim serve` runs, stepped as fast as it goes.

Lockstep owns time (docs/architecture.md s.5): `advance(dt_s)` steps physics, the emulated PX4 and the
emulated Nano; the caller (CompanionCore's lockstep shell, tests, sweeps) moves the bytes:

    ls = Lockstep(robot="arq", seed=0)
    ls.advance(0.01)
    telemetry = ls.mavlink_out()      # what PX4 sent on the companion link since the last call
    ls.mavlink_in(setpoint_bytes)     # what the companion sends (handled at ls.t_s)
    hall = ls.hall_out()              # the Nano's serial bytes since the last call (b"" for quad)
    ls.truth                          # ground truth: state, contacts, first contact, max accel ...

The bytes are exactly those `serve` puts on UDP and on the pty.
"""
from __future__ import annotations

from typing import Sequence

from .world import Truth, World, WorldConfig, default_walls


class Lockstep:
    def __init__(self, robot: str = "arq", walls: Sequence | None = None, seed: int = 0, physics_hz: int = 1000,
                 start_pos_nwu_m=(0.0, 0.0, 0.0), control_hz: int = 500, start_yaw_rad: float = 0.0,
                 gcs_link: bool = False, strict: bool = True, **world_kw):
        """walls: sim_bridge.dynamics.Wall list (default: floor + wall at x = 2.75 m).

        Extra keyword arguments go to WorldConfig (autopilot=AutopilotConfig(...), params=..., ...).
        With gcs_link=True a second ("gcs") link with PX4's ground-station rates exists as well.
        strict: an exception in the emulated PX4's MAVLink handlers propagates out of mavlink_in
        (in process the bytes come from our own code, so that is a bug to see, not input to survive;
        `serve` logs and drops instead).
        """
        links = {"companion": "onboard", "gcs": "normal"} if gcs_link else {"companion": "onboard"}
        cfg = WorldConfig(
            robot=robot,
            walls=tuple(walls) if walls is not None else tuple(default_walls()),
            physics_hz=physics_hz,
            control_hz=control_hz,
            seed=seed,
            start_pos_nwu_m=tuple(float(v) for v in start_pos_nwu_m),
            start_yaw_rad=start_yaw_rad,
            links=links,
            strict_endpoint=strict,
            **world_kw,
        )
        self.world = World(cfg)

    @property
    def t_s(self) -> float:
        return self.world.t_s

    @property
    def physics_dt_s(self) -> float:
        return self.world.dt_s

    def advance(self, dt_s: float) -> None:
        """Step by dt_s [s] (a whole number of physics steps, else UserError)."""
        self.world.advance(dt_s)

    def mavlink_out(self, link_id: str = "companion") -> bytes:
        return self.world.take_mavlink(link_id)

    def mavlink_in(self, data: bytes, link_id: str = "companion") -> None:
        self.world.mavlink_in(data, link_id)

    def hall_out(self) -> bytes:
        return self.world.take_hall()

    @property
    def truth(self) -> Truth:
        return self.world.truth()

    @property
    def autopilot(self):
        """The emulated PX4 (read its commander.mode / armed / events; do not drive it directly)."""
        return self.world.autopilot

    @property
    def log(self):
        """Why the emulator refused or dropped things (endpoint log) and the autopilot's events."""
        return self.world.endpoint.log, self.world.autopilot.commander.events
