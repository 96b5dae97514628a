"""One PX4 SITL run with our physics: instance index, PX4 process, simulator link, world, boot.

    with Px4Sitl(locate_px4(None), Px4SitlConfig(robot="arq"), run_dir) as sitl:
        sitl.world.advance(1.0)          # lockstep: PX4's time is the world's
        sitl.offboard_port               # where PX4 sends the companion's MAVLink (14540 + i)

`start()` binds the simulator port, starts PX4 (external-simulator airframe, our parameters from
px4sitl.params), accepts PX4's connection and steps the world until PX4's commander says it is
ready for takeoff (EKF2 aligned on the mocap). Every wait has a timeout; any PX4 failure is a
Px4Error naming the cause with the tail of PX4's log. `stop()` shuts PX4 down and collects its
ULog files into run_dir.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from enum import Enum
from pathlib import Path
from typing import Mapping

import numpy as np

from ..world import WorldConfig, default_walls
from .bridge import BridgeConfig, Px4Bridge, SimulatorLink
from .locate import Px4Build
from .mocap import MocapStream, MocapStreamConfig
from .params import sitl_params
from .process import READY_MARKER, InstanceLock, Px4Error, Px4Mode, Px4Process, offboard_port, simulator_port
from .world import Px4World


class MocapRoute(str, Enum):
    """How the motion capture reaches PX4 once it is booted (docs/px4.md, "Motion capture")."""

    COMPANION = "companion"  # simulator -> UDP stream -> companion -> ODOMETRY -> PX4, as on the robot
    DIRECT = "direct"  # simulator -> ODOMETRY on the simulator link -> PX4


@dataclass(frozen=True)
class Px4SitlConfig:
    robot: str = "arq"
    walls: tuple | None = None  # None: floor + the default wall
    seed: int = 0
    physics_hz: int = 1000
    start_pos_nwu_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    start_yaw_rad: float = 0.0
    hall_idle_s: float = 0.01
    bridge: BridgeConfig = field(default_factory=BridgeConfig)
    mocap: MocapStreamConfig = field(default_factory=MocapStreamConfig)
    extra_params: Mapping[str, float | int] = field(default_factory=dict)
    connect_timeout_s: float = 30.0
    boot_timeout_s: float = 60.0  # wall time from start to "Ready for takeoff"
    instances: tuple[int, int] = (0, 9)
    params: object | None = None  # RobotParams override
    #: after boot (PX4 boots on the direct feed: no companion runs yet), who hands PX4 the mocap
    mocap_route: MocapRoute = MocapRoute.COMPANION


class Px4Sitl:
    def __init__(self, build: Px4Build, cfg: Px4SitlConfig, run_dir: str | Path):
        self.build = build
        self.cfg = cfg
        self.run_dir = Path(run_dir)
        self.lock: InstanceLock | None = None
        self.process: Px4Process | None = None
        self.link: SimulatorLink | None = None
        self.bridge: Px4Bridge | None = None
        self.world: Px4World | None = None
        self.boot_s: float | None = None  # PX4 start -> ready for takeoff, wall time

    @property
    def instance(self) -> int:
        return self.lock.index

    @property
    def offboard_port(self) -> int:
        return offboard_port(self.instance)

    def _robot_params(self):
        from ..dynamics import ARQ, QUAD

        if self.cfg.params is not None:
            return self.cfg.params
        return ARQ if self.cfg.robot == "arq" else QUAD

    def start(self) -> "Px4Sitl":
        c = self.cfg
        try:
            self.lock = InstanceLock(*c.instances)
            i = self.lock.index
            self.link = SimulatorLink(simulator_port(i))  # listening before PX4 starts: it connects at once
            params = dict(sitl_params(self._robot_params(), c.mocap, c.bridge))
            params.update(c.extra_params)
            self.run_dir.mkdir(parents=True, exist_ok=True)
            self.process = Px4Process(self.build, Px4Mode.EXTERNAL, self.run_dir, i, params)
            ss = np.random.SeedSequence([c.seed, 4])  # streams apart from the World's own
            r_mocap, r_sens = (np.random.default_rng(s) for s in ss.spawn(2))
            self.bridge = Px4Bridge(self.link, c.bridge, MocapStream(c.mocap, r_mocap),
                                    self._robot_params().max_thrust_per_motor_N, r_sens, self.process)
            walls = c.walls if c.walls is not None else tuple(default_walls())
            wcfg = WorldConfig(robot=c.robot, walls=tuple(walls), physics_hz=c.physics_hz, seed=c.seed,
                               start_pos_nwu_m=c.start_pos_nwu_m, start_yaw_rad=c.start_yaw_rad,
                               hall_idle_s=c.hall_idle_s, params=c.params)
            self.world = Px4World(wcfg, self.bridge)
            self.world.warm_up()  # compile before PX4 starts: PX4 waits for us once connected
            self.process.start()
            self.link.accept(c.connect_timeout_s, self.process.check_alive)
            step = c.bridge.step_s
            self.boot_s = self.process.wait_for(READY_MARKER, c.boot_timeout_s,
                                                pump=lambda: self.world.advance(25 * step),
                                                what="was not ready for takeoff")
            return self
        except BaseException:
            self.stop()
            raise

    def stop(self) -> None:
        if self.process is not None:
            self.process.stop()
        if self.link is not None:
            self.link.close()
            self.link = None
        if self.lock is not None:
            self.lock.release()

    def __enter__(self) -> "Px4Sitl":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


def run_dir_for(base: str | Path | None, tag: str = "px4") -> Path:
    """A fresh run folder under `base` (default: a new temporary folder)."""
    import tempfile

    if base is None:
        return Path(tempfile.mkdtemp(prefix=f"arq-{tag}-"))
    base = Path(base)
    base.mkdir(parents=True, exist_ok=True)
    d = base / time.strftime(f"%Y%m%d-%H%M%S-{tag}")
    k = 1
    while d.exists():
        d = base / time.strftime(f"%Y%m%d-%H%M%S-{tag}-{k}")
        k += 1
    d.mkdir(parents=True)
    return d


class Px4Sih:
    """PX4 with its own SIH quadrotor (no physics of ours): an instance index, the process, boot.

    SIH paces itself to the wall clock (PX4_SIM_SPEED_FACTOR for faster). MAV_SYS_ID is 1 as on a
    robot. `offboard_port` is where PX4 sends the companion's MAVLink.
    """

    def __init__(self, build: Px4Build, run_dir: str | Path, params: Mapping[str, float | int] | None = None,
                 instances: tuple[int, int] = (0, 9), boot_timeout_s: float = 60.0):
        self.build = build
        self.run_dir = Path(run_dir)
        self.params = {"MAV_SYS_ID": 1, **(params or {})}
        self.instances = instances
        self.boot_timeout_s = boot_timeout_s
        self.lock: InstanceLock | None = None
        self.process: Px4Process | None = None
        self.boot_s: float | None = None

    @property
    def instance(self) -> int:
        return self.lock.index

    @property
    def offboard_port(self) -> int:
        return offboard_port(self.instance)

    def start(self) -> "Px4Sih":
        try:
            self.lock = InstanceLock(*self.instances)
            self.run_dir.mkdir(parents=True, exist_ok=True)
            self.process = Px4Process(self.build, Px4Mode.SIH, self.run_dir, self.lock.index, self.params).start()
            self.boot_s = self.process.wait_for(READY_MARKER, self.boot_timeout_s, what="was not ready for takeoff")
            return self
        except BaseException:
            self.stop()
            raise

    def stop(self) -> None:
        if self.process is not None:
            self.process.stop()
        if self.lock is not None:
            self.lock.release()

    def __enter__(self) -> "Px4Sih":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


__all__ = ["MocapRoute", "Px4Sitl", "Px4SitlConfig", "Px4Sih", "Px4Error", "run_dir_for"]
