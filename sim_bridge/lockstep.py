"""In-process runner: the same World that `arq-sim serve` runs, stepped as fast as it goes.

Lockstep owns time (docs/architecture.md s.5): `advance(dt_s)` steps physics, the emulated PX4 and the
emulated Nano; the caller (CompanionCore's lockstep shell, tests, sweeps) moves the bytes:

    ls = Lockstep(robot="arq", seed=0)
    ls.advance(0.01)
    telemetry = ls.mavlink_out()      # what PX4 sent on the companion link since the last call
    ls.mavlink_in(setpoint_bytes)     # what the companion sends (handled at ls.t_s)
    hall = ls.hall_out()              # the Nano's serial bytes since the last call (b"" for quad)
    poses = ls.mocap_out()            # with mocap_stream=...: the motion-capture UDP stream's datagrams
    ls.truth                          # ground truth: state, contacts, first contact, max accel ...

The bytes are exactly those `serve` puts on UDP and on the pty.
"""
from __future__ import annotations

from typing import Sequence, TYPE_CHECKING

import numpy as np

from .dynamics.state import POS, QUAT, VEL
from .px4sitl.mocap import MocapStream, MocapStreamConfig, encode_pose
from .world import Truth, World, WorldConfig, default_walls

if TYPE_CHECKING:
    from .autopilot import Autopilot
    from .autopilot.commander import Event
    from .mavlink_server.endpoint import EndpointLog


class Lockstep:
    def __init__(self, robot: str = "arq", walls: Sequence | None = None, seed: int = 0, physics_hz: int = 1000,
                 start_pos_nwu_m=(0.0, 0.0, 0.0), control_hz: int = 500, start_yaw_rad: float = 0.0,
                 gcs_link: bool = False, strict: bool = True, mocap_stream: MocapStreamConfig | None = None,
                 **world_kw):
        """walls: sim_bridge.dynamics.Wall list (default: floor + wall at x = 2.75 m).

        Extra keyword arguments go to WorldConfig (autopilot=AutopilotConfig(...), params=..., ...).
        With gcs_link=True a second ("gcs") link with PX4's ground-station rates exists as well.
        strict: an exception in the emulated PX4's MAVLink handlers propagates out of mavlink_in
        (in process the bytes come from our own code, so that is a bug to see, not input to survive;
        `serve` logs and drops instead).
        mocap_stream: also publish the motion capture as the UDP stream's datagrams (`mocap_out`), the
        model the PX4 SITL bridge uses (px4sitl/mocap.py: capture at rate_hz, noise, delivered
        latency_s later) with the same noise stream as the PX4 session's for this seed, apart from the
        World's own (so the emulated autopilot's flight is unchanged); for a companion whose controller
        takes its state from motion capture. The emulated PX4 keeps its own internal mocap.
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
        self.mocap: MocapStream | None = None
        if mocap_stream is not None:
            div = physics_hz / mocap_stream.rate_hz
            if abs(div - round(div)) > 1e-9:
                raise ValueError(f"mocap rate {mocap_stream.rate_hz:g} Hz must divide the physics rate {physics_hz} Hz")
            self._mocap_div = int(round(div))
            # the PX4 session's mocap noise stream for this seed (px4sitl/session.py), apart from the World's
            r_mocap = np.random.default_rng(np.random.SeedSequence([seed, 4]).spawn(2)[0])
            self.mocap = MocapStream(mocap_stream, r_mocap)
            self._mocap_seq = 0

    @property
    def t_s(self) -> float:
        return self.world.t_s

    @property
    def physics_dt_s(self) -> float:
        return self.world.dt_s

    def advance(self, dt_s: float) -> None:
        """Step by dt_s [s] (a whole number of physics steps, else UserError)."""
        if self.mocap is None:
            self.world.advance(dt_s)
            return
        w = self.world
        for _ in range(w.steps_for(dt_s)):
            if w.k % self._mocap_div == 0:  # captured before the step, as Px4World does
                x = w.state.x
                self.mocap.capture(w.t_s, x[POS].tolist(), x[VEL].tolist(), x[QUAT].tolist())
            w.step()

    def mocap_out(self) -> list[bytes]:
        """The motion-capture datagrams due since the last call (arq_contracts.mocap_wire); [] without mocap_stream."""
        if self.mocap is None:
            return []
        out = []
        for s in self.mocap.due(self.t_s):
            out.append(encode_pose(s, self._mocap_seq))
            self._mocap_seq += 1
        return out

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
    def autopilot(self) -> Autopilot:
        """The emulated PX4 (read its commander.mode / armed / events; do not drive it directly)."""
        return self.world.autopilot

    @property
    def log(self) -> tuple[list[EndpointLog], list[Event]]:
        """Why the emulator refused or dropped things (endpoint log) and the autopilot's events."""
        return self.world.endpoint.log, self.world.autopilot.commander.events
