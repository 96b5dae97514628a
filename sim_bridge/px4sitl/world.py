"""Our world with real PX4 as its autopilot: sim_bridge.world.World with the emulated autopilot's
control tick replaced by one lockstep exchange with PX4 (Px4Bridge).

Everything else is the World's own: the multibody dynamics of ARQ or Quad with the walls, the motor
lag and limits, the IMU model (noise, bias, 16 g / 2000 deg/s clipping), the emulated Nano, the
ground truth. Per control tick (the bridge step, 4 ms) at sim time t: IMU sample at t -> HIL_SENSOR
-> PX4 -> HIL_ACTUATOR_CONTROLS -> rotor thrust commands for [t, t + 4 ms]. Motion capture is taken
every 1/rate on the physics grid and handed to PX4 after its latency. The emulated PX4 object still
exists inside World (its construction is cheap) but never runs and has no MAVLink link.
"""
from __future__ import annotations

import dataclasses

from arq_contracts.errors import UserError

from ..world import Truth, World, WorldConfig
from .bridge import Px4Bridge


class Px4World(World):
    def __init__(self, cfg: WorldConfig, bridge: Px4Bridge):
        step_hz = round(1.0 / bridge.cfg.step_s)
        if abs(step_hz * bridge.cfg.step_s - 1.0) > 1e-9 or cfg.physics_hz % step_hz:
            raise UserError(f"PX4 bridge step {bridge.cfg.step_s} s must be a whole number of physics steps "
                            f"(1/{cfg.physics_hz} s)")
        rate = bridge.mocap.cfg.rate_hz
        div = cfg.physics_hz / rate
        if abs(div - round(div)) > 1e-9:
            raise UserError(f"mocap rate {rate:g} Hz must divide the physics rate {cfg.physics_hz} Hz")
        super().__init__(dataclasses.replace(cfg, control_hz=step_hz, links={}))
        self.bridge = bridge
        self._mocap_div = int(round(div))

    def _control(self, t: float, s) -> None:
        x = s.x
        imu = self.imu.sample(t, x[6:10], self._accel, x[10:13])
        if self.imu.saturated:
            self._imu_sat += 1
        self._cmd_N = self.bridge.exchange(t, imu, x, self._accel)

    def step(self) -> None:
        if self.k % self._mocap_div == 0:
            x = self.state.x
            self.bridge.mocap.capture(self.t_s, x[0:3].tolist(), x[3:6].tolist(), x[6:10].tolist())
        super().step()

    @property
    def armed(self) -> bool:
        """PX4's arming state, from the mode flags of its last HIL_ACTUATOR_CONTROLS."""
        return self.bridge.armed

    def truth(self) -> Truth:
        return dataclasses.replace(super().truth(), mode="px4", armed=self.armed)

    def truth_row(self) -> list[float]:
        row = super().truth_row()
        row[-1] = float(self.armed)
        return row
