"""Our world with real PX4 as its autopilot: sim_bridge.world.World with the emulated autopilot's
control tick replaced by one lockstep exchange with PX4 (Px4Bridge).

Everything else is the World's own: the multibody dynamics of ARQ or Quad with the walls, the motor
lag and limits, the IMU model (noise, bias, 16 g / 2000 deg/s clipping), the emulated Nano, the
ground truth. Per control tick (the bridge step, 4 ms) at sim time t: IMU sample at t -> HIL_SENSOR
-> PX4 -> HIL_ACTUATOR_CONTROLS -> rotor thrust commands for [t, t + 4 ms]. Motion capture is taken
every 1/rate on the physics grid and handed to PX4 after its latency. The World's `autopilot` is a
view of real PX4's state (`Px4AutopilotView`): readers of `autopilot.commander` (the ground truth,
the experiments' scoring) see PX4's arming and flight mode. (The emulated PX4 object World builds
still exists inside its MAVLink endpoint, which has no link here; it never runs.)
"""
from __future__ import annotations

import dataclasses

from arq_contracts.errors import UserError
from arq_contracts.px4 import CustomMode, ModeFlag, mode_of

from ..dynamics.state import OMEGA, POS, QUAT, VEL
from ..world import World, WorldConfig
from .bridge import Px4Bridge


class Px4CommanderView:
    """PX4's arming state and flight mode, read as the emulated commander's `armed`, `mode`, `events`.

    armed: from PX4's last HIL_ACTUATOR_CONTROLS (every step). mode: from PX4's HEARTBEAT as whoever
    reads PX4's MAVLink reports it with `report_heartbeat` (1 Hz; "UNKNOWN" before the first).
    """

    def __init__(self, bridge: Px4Bridge):
        self._bridge = bridge
        self.mode = "UNKNOWN"
        self.heartbeat_armed: bool | None = None
        self.events: list = []  # PX4's own messages are in its console and ULog, not here

    @property
    def armed(self) -> bool:
        return self._bridge.armed

    def report_heartbeat(self, custom_mode: int, base_mode: int) -> None:
        main, sub = CustomMode.unpack(custom_mode)
        m = mode_of(main, sub)
        self.mode = str(m) if m is not None else f"main {main} sub {sub}"
        self.heartbeat_armed = bool(base_mode & ModeFlag.SAFETY_ARMED)


class Px4AutopilotView:
    """Stands in for World's emulated autopilot: `commander` is real PX4's state; nothing to warm up."""

    def __init__(self, bridge: Px4Bridge):
        self.commander = Px4CommanderView(bridge)

    def warm_up(self) -> None:
        pass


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
        self.autopilot = Px4AutopilotView(bridge)  # type: ignore[assignment] - World reads only .commander
        self._mocap_div = int(round(div))

    def _control(self, t: float, s) -> None:
        x = s.x
        imu = self.imu.sample(t, x[QUAT], self._accel, x[OMEGA])
        if self.imu.saturated:
            self._imu_sat += 1
        self._cmd_N = self.bridge.exchange(t, imu, x, self._accel)

    def step(self) -> None:
        if self.k % self._mocap_div == 0:
            x = self.state.x
            self.bridge.mocap.capture(self.t_s, x[POS].tolist(), x[VEL].tolist(), x[QUAT].tolist())
        super().step()

    @property
    def armed(self) -> bool:
        """PX4's arming state, from the mode flags of its last HIL_ACTUATOR_CONTROLS."""
        return self.bridge.armed
