"""The simulated world: dynamics + motors + IMU + mocap estimator + emulated PX4 + emulated Nano.

One pure object (time is its own simulation time, advanced by `step`), shared by the two shells:
`sim_bridge/serve.py` (real time, UDP, pty) and `sim_bridge/lockstep.py` (in process, as fast as it
goes). Per physics step, at sim time t (state at t):

1. on a control tick: IMU sample and estimate at t, autopilot -> rotor thrust commands;
2. the motor model lags/limits the commands over [t, t+dt];
3. the dynamics integrates [t, t+dt] with those thrusts;
4. the emulated Nano samples the arm lengths up to t+dt (frames at its own 1 kHz clock);
5. the MAVLink endpoint emits whatever is due by t+dt.

Frames: world NWU, body FLU. Ground truth (`truth()`) is exact, the telemetry is what PX4 reports.
"""
from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from arq_contracts.errors import UserError

from .autopilot import Airframe, Autopilot, AutopilotConfig, ImuConfig, ImuModel, MocapConfig
from .autopilot.estimator import EstimatorConfig, make_estimator
from .autopilot.mixer import MotorModel
from .dynamics.state import ARM_LEN, ARM_RATE, OMEGA, POS, QUAT, VEL
from .geo import DEFAULT_ORIGIN, GlobalOrigin
from .gnss import GnssConfig, GnssModel
from .mavlink_server import Px4Endpoint

if TYPE_CHECKING:
    from .dynamics import Wall

DEFAULT_WALL_X_M = 2.75
#: Emulated Nano feeding (World._sample_hall): the arms count as still below this rate.
HALL_STILL_M_S = 1e-3


def _drop_partial_packet(mav) -> bool:
    """Forget a partial packet pymavlink's parser holds after a datagram; True if there was one.

    pymavlink keeps the bytes of an incomplete packet to join them with the next input (right for a
    serial stream, wrong for UDP, where a datagram never continues in the next one). The fields reset
    are the ones MAVLink.__init__ sets.
    """
    if mav.buf_len() == 0:
        return False
    dialect = sys.modules[type(mav).__module__]
    mav.buf = bytearray()
    mav.buf_index = 0
    mav.expected_length = dialect.HEADER_LEN_V1 + 2
    mav.have_prefix_error = False
    return True


def _reach_geometry(w, row):
    """(normal, offset) of a plane, or the packed row (dynamics.pack_walls) of a finite shape."""
    from .dynamics import Wall

    if isinstance(w, Wall):
        n = w.normal_nwu
        return float(n[0]), float(n[1]), float(n[2]), float(w.offset_m)
    return row


def _out_of_reach(g, px: float, py: float, pz: float, reach_m: float) -> bool:
    """True if no cage of a robot with its body origin at p (cages within reach_m of it) can touch g."""
    if type(g) is tuple:
        a, b, c, d = g
        return a * px + b * py + c * pz - d < -reach_m
    from .dynamics.shape_contact import shape_distance

    return shape_distance(px, py, pz, g) > reach_m


def default_walls(wall_x_m: float | None = DEFAULT_WALL_X_M) -> list[Wall]:
    """The floor (z = 0) and, unless wall_x_m is None, the paper's wall normal to +x at wall_x_m."""
    from .dynamics import Wall, floor

    walls = [floor()]
    if wall_x_m is not None:
        walls.append(Wall((1.0, 0.0, 0.0), float(wall_x_m), name="wall"))
    return walls


@dataclass(frozen=True)
class WorldConfig:
    robot: str = "arq"  # "arq" (compliant arms, Hall sensors) | "quad" (rigid)
    walls: tuple | None = None  # sim_bridge.dynamics.Wall objects; None = default_walls()
    physics_hz: int = 1000
    control_hz: int = 500  # PX4's rate loop; must divide physics_hz
    seed: int = 0
    start_pos_nwu_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    start_yaw_rad: float = 0.0
    autopilot: AutopilotConfig = field(default_factory=AutopilotConfig)
    imu: ImuConfig = field(default_factory=ImuConfig)
    mocap: MocapConfig = field(default_factory=MocapConfig)
    #: the emulated autopilot's estimator (sim_bridge/autopilot/estimator.py; default: the IMU-propagated EKF)
    estimator: EstimatorConfig = field(default_factory=EstimatorConfig)
    hall_noise_volts: float = 0.005
    #: while the arms are still, hand the Nano's frames over this often [s] (moving: every step)
    hall_idle_s: float = 0.01
    links: dict | None = None  # {link_id: "onboard"|"normal"}; None = companion + gcs
    signing_key: bytes | None = None
    params: object | None = None  # RobotParams override (a user's own robot)
    #: MAVLink handler exceptions re-raised (True) or logged and dropped (False); None: Px4Endpoint.STRICT_DEFAULT
    strict_endpoint: bool | None = None
    #: the global position of the world's origin (EKF2's origin: global messages, missions)
    origin: GlobalOrigin = DEFAULT_ORIGIN
    #: an emulated GNSS receiver (sim_bridge.gnss); off: PX4 with motion capture only
    gnss: GnssConfig = field(default_factory=GnssConfig)


@dataclass(frozen=True)
class Truth:
    """Ground truth at `t_s` (world NWU, body FLU)."""

    t_s: float
    state: object  # sim_bridge.dynamics.State
    pos_nwu_m: tuple[float, float, float]
    vel_nwu_m_s: tuple[float, float, float]
    q_wxyz: tuple[float, float, float, float]
    omega_flu_rad_s: tuple[float, float, float]
    arm_length_m: tuple[float, float, float, float]
    rotor_thrusts_N: tuple[float, float, float, float]
    contacts: list  # sim_bridge.dynamics.Contact, at t_s
    first_contact_t_s: float | None  # first touch of any wall not marked `floor`
    first_contact_by_wall_t_s: dict[str, float]  # by wall name
    max_body_accel_m_s2: float  # max |a| of the main body so far (mean over each physics step)
    max_body_accel_after_contact_m_s2: float
    imu_saturated_count: int
    mode: str
    armed: bool


class World:
    """See module docstring. `step()` advances one physics step; `advance(dt_s)` several."""

    def __init__(self, cfg: WorldConfig = WorldConfig()):
        from .dynamics import ARQ, QUAD, make_robot
        from .dynamics.params import pack_walls

        if cfg.robot not in ("arq", "quad"):
            raise UserError(f"robot must be 'arq' or 'quad', got {cfg.robot!r}")
        if not (isinstance(cfg.physics_hz, int) and isinstance(cfg.control_hz, int)) or cfg.physics_hz <= 0 or cfg.control_hz <= 0:
            raise UserError(f"physics_hz and control_hz must be positive integers, got {cfg.physics_hz!r}, {cfg.control_hz!r}")
        if cfg.physics_hz % cfg.control_hz:
            raise UserError(f"physics_hz={cfg.physics_hz} must be an integer multiple of control_hz={cfg.control_hz}")
        self.cfg = cfg
        params = cfg.params if cfg.params is not None else (ARQ if cfg.robot == "arq" else QUAD)
        self.params = params
        walls = list(cfg.walls) if cfg.walls is not None else default_walls()
        self.walls = walls
        self.robot = make_robot(params, walls=walls)
        self.dt_s = 1.0 / cfg.physics_hz
        self._ctrl_div = cfg.physics_hz // cfg.control_hz
        self.k = 0  # physics steps taken; t_s = k * dt_s exactly (no float drift)
        self.state = self._initial_state(cfg)
        self.airframe = Airframe.from_params(params)
        self.autopilot = Autopilot(self.airframe, cfg.autopilot)
        ss = np.random.SeedSequence(cfg.seed)
        r_imu, r_mocap, r_hall = (np.random.default_rng(s) for s in ss.spawn(3))
        self.imu = ImuModel(cfg.imu, r_imu)
        self.estimator = make_estimator(cfg.estimator, cfg.mocap, cfg.imu, r_mocap)
        self.motors = MotorModel(self.airframe.motor_time_constant_s, self.airframe.max_thrust_per_motor_N)
        self.endpoint = Px4Endpoint(self.autopilot, links=cfg.links, signing_key=cfg.signing_key,
                                    strict=cfg.strict_endpoint, origin=cfg.origin, has_gnss=cfg.gnss.enabled)
        # its own random stream: spawning a fourth child leaves the first three (and the seeded runs) as they were
        self.gnss = GnssModel(cfg.gnss, np.random.default_rng(ss.spawn(1)[0])) if cfg.gnss.enabled else None
        self.hall = None
        if params.compliant:
            from .hall_emulator import HallEmulator
            from .hall_sensor import HallSensor

            # the sensors of the simulated robot: free length from its parameters (Table I: 0.19 m)
            self.hall = HallEmulator(HallSensor(free_length_m=float(params.arm_length_m)), noise_volts=cfg.hall_noise_volts,
                                     seed=int(r_hall.integers(2**31)))
        self._cmd_N = [0.0, 0.0, 0.0, 0.0]
        self._thrust_N = [0.0, 0.0, 0.0, 0.0]
        self._accel = (0.0, 0.0, 0.0)
        self._hall_buf = bytearray()
        self._hall_last_t = -math.inf
        self._hall_moving = True
        self._mav_out: dict[str, bytearray] = {lid: bytearray() for lid in self.endpoint.links}
        self._max_acc = 0.0
        self._max_acc_after = 0.0
        self._first_contact: dict[int, float] = {}  # wall index -> first touch [s]
        self._first_wall_contact_t_s: float | None = None  # _first_contact_any(), kept up to date
        self._imu_sat = 0
        # the hit tracker (consecutive collisions, arm_hit_tracker): off until armed, so a plain run is unchanged
        self._hit_armed = False
        self._hit_onset_t_s: float | None = None
        self._hit_peak_m_s2 = 0.0
        self._wall_geom = [_reach_geometry(w, row) for w, row in zip(walls, pack_walls(walls))]
        self._floor_idx = frozenset(i for i, w in enumerate(walls) if w.floor)
        self._reach_m = float(params.arm_length_m) * 1.2 + float(params.cage_radius_m)

    @property
    def t_s(self) -> float:
        return self.k * self.dt_s

    @property
    def first_wall_contact_t_s(self) -> float | None:
        """Sim time [s] of the first touch of any non-floor wall so far (None: not yet). Read-only, O(1):
        the value `truth().first_contact_t_s` reports, kept up to date by `step`."""
        return self._first_wall_contact_t_s

    def _initial_state(self, cfg: WorldConfig):
        """At rest; a start on (or below) a floor becomes the static equilibrium on it, not a drop."""
        from .dynamics import Wall

        x0, y0, z0 = (float(v) for v in cfg.start_pos_nwu_m)
        for i, w in enumerate(self.walls):
            if not isinstance(w, Wall):
                continue  # a box top is no resting place to start from (Robot.resting_state needs a plane)
            n = w.normal_nwu
            if abs(n[0]) < 1e-9 and abs(n[1]) < 1e-9 and n[2] < 0 and z0 <= -w.offset_m + 1e-3:
                return self.robot.resting_state(i, pos_xy_m=(x0, y0), yaw_rad=cfg.start_yaw_rad)
        q0 = (math.cos(0.5 * cfg.start_yaw_rad), 0.0, 0.0, math.sin(0.5 * cfg.start_yaw_rad))
        return self.robot.initial_state(pos_nwu_m=(x0, y0, z0), q_wxyz=q0)

    # --- stepping ----------------------------------------------------------------------------
    def warm_up(self) -> None:
        """Load/compile the jitted dynamics, autopilot and Hall kernels without changing any state
        (call before a real-time run: the first calls otherwise cost ~1 s of wall time, several
        seconds while numba's on-disk cache is cold)."""
        self.robot.step(self.state, [0.0, 0.0, 0.0, 0.0], self.dt_s)
        self.robot.contacts(self.state)
        self.autopilot.warm_up()
        if self.hall is not None:
            self.hall.warm_up()

    def step(self) -> None:
        dt = self.dt_s
        t = self.k * dt
        s = self.state
        if self.k % self._ctrl_div == 0:
            self._control(t, s)
        thrust = self.motors.step(self._cmd_N, dt)
        x0 = s.x
        s = self.robot.step(s, thrust, dt)
        self.state = s
        self._thrust_N = thrust
        self.k += 1
        t = self.k * dt
        x = s.x
        xl = x.tolist()  # one conversion for every scalar read below
        if self.hall is not None:
            self._sample_hall(t, x, xl)
        # mean acceleration over the step (what an IMU integrating over the step sees)
        inv = 1.0 / dt
        v0, v1 = x0[VEL].tolist(), xl[VEL]
        a = ((v1[0] - v0[0]) * inv, (v1[1] - v0[1]) * inv, (v1[2] - v0[2]) * inv)
        self._accel = a
        amag = math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
        if amag > self._max_acc:
            self._max_acc = amag
        if len(self._first_contact) < len(self._wall_geom):
            self._track_contacts(s, xl)
        if self._first_wall_contact_t_s is not None and amag > self._max_acc_after:
            self._max_acc_after = amag
        if self._hit_armed:
            self._track_hit(s, xl, amag)
        for lid, data in self.endpoint.poll(t):
            self._mav_out[lid] += data

    def advance(self, dt_s: float) -> None:
        """Advance by dt_s [s], which must be a whole number of physics steps."""
        n = self.steps_for(dt_s)
        for _ in range(n):
            self.step()

    def steps_for(self, dt_s: float) -> int:
        if not (isinstance(dt_s, (int, float)) and math.isfinite(dt_s) and dt_s >= 0):
            raise UserError(f"dt_s must be a finite number >= 0, got {dt_s!r}")
        n = round(dt_s * self.cfg.physics_hz)
        if abs(n - dt_s * self.cfg.physics_hz) > 1e-6:
            raise UserError(f"dt_s={dt_s} is not a whole number of physics steps (1/{self.cfg.physics_hz} s)")
        return int(n)

    def _control(self, t: float, s) -> None:
        x = s.x
        xl = x.tolist()  # the sensors read scalars: one conversion instead of one per element
        q = xl[QUAT]
        imu = self.imu.sample(t, q, self._accel, xl[OMEGA])
        if self.imu.saturated:
            self._imu_sat += 1
        est = self.estimator.update(t, xl[POS], xl[VEL], q, imu)
        self.endpoint.update_sensors(imu)
        if self.gnss is not None:
            fix = self.gnss.sample(t, x[POS], x[VEL])
            if fix is not None:
                self.endpoint.update_gnss(fix)
        lengths = x[ARM_LEN] if self.params.compliant else None
        self._cmd_N = self.autopilot.update(t, est, lengths)

    def _sample_hall(self, t: float, x, xl=None) -> None:
        """Feed the emulated Nano. It interpolates arm lengths linearly between calls, so while the
        arms move we call it every physics step (1 kHz, the Nano's rate); while they are still
        (|dl/dt| < HALL_STILL_M_S, i.e. < 10 um of travel per 10 ms, well under one ADC count) every
        `hall_idle_s`. Same frames, a fraction of the cost in free flight. xl: x.tolist() if at hand."""
        if xl is None:
            xl = x.tolist()
        r0, r1, r2, r3 = xl[ARM_RATE]
        moving = max(abs(r0), abs(r1), abs(r2), abs(r3)) > HALL_STILL_M_S
        if moving or self._hall_moving or t - self._hall_last_t >= self.cfg.hall_idle_s - 1e-9:
            self._hall_buf += self.hall.sample_bytes(t, x[ARM_LEN])
            self._hall_last_t = t
        self._hall_moving = moving

    def _track_contacts(self, s, xl=None) -> None:
        if len(self._first_contact) == len(self._wall_geom):
            return
        px, py, pz = xl[POS] if xl is not None else s.x[POS].tolist()
        reach = self._reach_m
        for i, g in enumerate(self._wall_geom):
            if i in self._first_contact:
                continue
            # cheap bound first: the robot's reach is arm + cage radius around the body origin
            if _out_of_reach(g, px, py, pz, reach):
                continue
            for c in self.robot.contacts(s):
                if c.wall_index not in self._first_contact:
                    self._first_contact[c.wall_index] = self.t_s
            break
        self._first_wall_contact_t_s = self._first_contact_any()

    def arm_hit_tracker(self) -> None:
        """Watch for the next touch of any non-floor wall from now on: its time (`hit_onset_t_s`, physics-step
        resolution, as `first_wall_contact_t_s`) and the peak |a| of the main body from then on
        (`hit_peak_accel_m_s2`, as `max_body_accel_after_contact_m_s2`). Re-arming starts a new hit: one
        flight, many collisions (arq_experiments.collision, --consecutive)."""
        self._hit_armed = True
        self._hit_onset_t_s = None
        self._hit_peak_m_s2 = 0.0

    @property
    def hit_onset_t_s(self) -> float | None:
        """Sim time [s] of the first non-floor wall touch since `arm_hit_tracker` (None: none yet, or never armed)."""
        return self._hit_onset_t_s

    @property
    def hit_peak_accel_m_s2(self) -> float:
        """Peak |a| of the main body [m/s^2] since `hit_onset_t_s` (0 before it)."""
        return self._hit_peak_m_s2

    def _track_hit(self, s, xl, amag: float) -> None:
        if self._hit_onset_t_s is None:
            px, py, pz = xl[POS]
            near = any(i not in self._floor_idx and not _out_of_reach(g, px, py, pz, self._reach_m)
                       for i, g in enumerate(self._wall_geom))
            if not near or not any(c.wall_index not in self._floor_idx for c in self.robot.contacts(s)):
                return
            self._hit_onset_t_s = self.t_s
        if amag > self._hit_peak_m_s2:
            self._hit_peak_m_s2 = amag

    def _first_contact_any(self) -> float | None:
        ts = [t for i, t in self._first_contact.items() if i not in self._floor_idx]
        return min(ts) if ts else None

    def _first_contact_by_name(self) -> dict[str, float]:
        out: dict[str, float] = {}
        for i, t in sorted(self._first_contact.items()):
            name = self.walls[i].name
            out[name] = min(t, out.get(name, t))
        return out

    # --- I/O buffers (the shells move these bytes) -------------------------------------------
    def mavlink_in(self, data: bytes, link_id: str = "companion", arrival_t_s: float | None = None) -> int:
        """Handle one datagram of a client's bytes now (at `t_s`); returns how many valid messages it
        held (with signing: authenticated ones), which is what may latch a UDP link's partner
        (serve.PartnerLatch).

        `arrival_t_s`: the sim time the datagram arrived at, if later than `t_s` (a real-time shell
        that runs behind the wall clock; serve.Pacer.arrival_s). Setpoint freshness is judged on it.
        A datagram holds whole packets: a partial packet at its end is dropped, never completed by the
        next datagram (else a truncated datagram whose length byte says 255 swallows the next ~6 commands).
        """
        link = self.endpoint.links[link_id]
        n0 = link.stats.rx_messages
        self.endpoint.receive(self.t_s, data, link_id, arrival_t_s)
        if _drop_partial_packet(link.mav):
            link.stats.rx_bad += 1
        return link.stats.rx_messages - n0

    def take_mavlink(self, link_id: str = "companion") -> bytes:
        buf = self._mav_out[link_id]
        out = bytes(buf)
        buf.clear()
        return out

    def take_hall(self) -> bytes:
        out = bytes(self._hall_buf)
        self._hall_buf.clear()
        return out

    # --- ground truth ------------------------------------------------------------------------
    def contacts(self) -> list:
        """Ground-truth contacts now (sim_bridge.dynamics.Contact); cheap while no wall is within reach."""
        px, py, pz = self.state.x[POS].tolist()
        if all(_out_of_reach(g, px, py, pz, self._reach_m) for g in self._wall_geom):
            return []
        return self.robot.contacts(self.state)

    def truth(self) -> Truth:
        s = self.state
        x = s.x
        c = self.autopilot.commander
        return Truth(
            t_s=self.t_s,
            state=s,
            pos_nwu_m=tuple(x[POS].tolist()),
            vel_nwu_m_s=tuple(x[VEL].tolist()),
            q_wxyz=tuple(x[QUAT].tolist()),
            omega_flu_rad_s=tuple(x[OMEGA].tolist()),
            arm_length_m=tuple(x[ARM_LEN].tolist()),
            rotor_thrusts_N=tuple(float(f) for f in self._thrust_N),
            contacts=self.contacts(),
            first_contact_t_s=self._first_contact_any(),
            first_contact_by_wall_t_s=self._first_contact_by_name(),
            max_body_accel_m_s2=self._max_acc,
            max_body_accel_after_contact_m_s2=self._max_acc_after,
            imu_saturated_count=self._imu_sat,
            mode=c.mode,
            armed=c.armed,
        )

    def truth_row(self) -> list[float]:
        """One flat ground-truth log row (see TRUTH_COLUMNS)."""
        x = self.state.x
        c = self.autopilot.commander
        return [self.t_s, *x[POS].tolist(), *x[VEL].tolist(), *x[QUAT].tolist(), *x[OMEGA].tolist(),
                *x[ARM_LEN].tolist(), *[float(f) for f in self._thrust_N], float(c.armed)]


#: `t_s`: simulation time, which is also the emulated PX4's boot clock (its time_boot_ms / 1000);
#: q: body FLU -> world NWU, w first; f_j: rotor j's thrust along body +z; armed: 1 / 0.
TRUTH_COLUMNS = (
    ["t_s", "x_nwu_m", "y_nwu_m", "z_nwu_m", "vx_nwu_m_s", "vy_nwu_m_s", "vz_nwu_m_s",
     "q_nwu_flu_w", "q_nwu_flu_x", "q_nwu_flu_y", "q_nwu_flu_z",
     "wx_flu_rad_s", "wy_flu_rad_s", "wz_flu_rad_s", "l1_m", "l2_m", "l3_m", "l4_m", "f1_N", "f2_N", "f3_N", "f4_N", "armed"]
)

