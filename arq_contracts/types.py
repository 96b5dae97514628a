"""Typed values shared by the companion and the simulator.

Conventions (docs/architecture.md s.4):
- World frame NWU (x north, y west, z up); body frame FLU (x forward, y left, z up).
- Arm j (1..4) points along e_j in FLU: e_1 = [1, 1, 0]/sqrt2, e_2 = [1, -1, 0]/sqrt2,
  e_3 = [-1, -1, 0]/sqrt2, e_4 = [-1, 1, 0]/sqrt2 (X configuration, eq. 2 of the paper).
- Quaternions are w-first (`q_wxyz`) and rotate body vectors into the world frame.
- SI units, named in the field (`_m`, `_m_s`, `_rad`, `_N`, `_s`, `_us`, `_volts`).
- Every input sample carries the time it was taken (`t_s`, the owner clock of docs/architecture.md s.5).

Only companion/mavlink/frames.py (the companion) and sim_bridge/ned.py (the simulator, its own) convert
to NED/FRD, each at its MAVLink boundary.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum
from typing import Any

import numpy as np

SQRT1_2 = float(np.sqrt(0.5))

#: Arm directions e_j in the body frame (FLU), rows j = 1..4.
ARM_DIRS_FLU = np.array(
    [
        [SQRT1_2, SQRT1_2, 0.0],
        [SQRT1_2, -SQRT1_2, 0.0],
        [-SQRT1_2, -SQRT1_2, 0.0],
        [-SQRT1_2, SQRT1_2, 0.0],
    ]
)
ARM_DIRS_FLU.setflags(write=False)

N_ARMS = 4
GRAVITY_M_S2 = 9.81


Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


@dataclass(frozen=True)
class HallFrame:
    """One frame from the Nano: sequence number, Nano clock, and four raw 10-bit ADC counts.

    `adc[j-1]` is arm j's A1302 output, 0..1023 counts of the 5 V reference.
    """

    seq: int
    t_us: int
    adc: tuple[int, int, int, int]


@dataclass(frozen=True)
class ArmState:
    """Filtered state of the four arms: length l_j [m] and rate dl_j/dt [m/s], body frame along e_j."""

    t_s: float
    length_m: tuple[float, float, float, float]
    rate_m_s: tuple[float, float, float, float]
    deflection_m: tuple[float, float, float, float]  # L - l_j, positive when compressed
    stale: bool = False
    faulty: tuple[bool, bool, bool, bool] = (False, False, False, False)


@dataclass(frozen=True)
class ImuSample:
    """Body-frame IMU sample (FLU): specific force [m/s^2] and angular rate [rad/s]."""

    t_s: float
    accel_flu_m_s2: Vec3
    gyro_flu_rad_s: Vec3


@dataclass(frozen=True)
class VehicleState:
    """Estimated vehicle state as the autopilot reports it, converted to NWU/FLU."""

    t_s: float
    pos_nwu_m: Vec3
    vel_nwu_m_s: Vec3
    q_wxyz: Quat  # body FLU -> world NWU
    omega_flu_rad_s: Vec3 = (0.0, 0.0, 0.0)
    #: the autopilot's own clock for this state [s]: the older `time_boot_ms` / 1000 of the pose and
    #: attitude messages it came from. PX4's boot clock: the simulation time under arq-sim serve and
    #: under PX4 SITL in lockstep. None: not reported.
    t_autopilot_s: float | None = None


class ImpactSource(str, Enum):
    HALL = "hall"
    IMU = "imu"


@dataclass(frozen=True)
class ImpactEvent:
    """A detected impact.

    `direction_*` is the unit vector from the robot's centre towards the contact (the direction the
    obstacle pushes from, negated): the recovery moves along -direction (eq. 17).
    """

    t_s: float
    source: ImpactSource
    direction_flu: Vec3
    direction_nwu: Vec3
    arms: tuple[int, ...]  # arm numbers 1..4 that see the contact (empty for IMU detection)
    force_N: float  # magnitude of the estimated contact force at detection
    speed_m_s: float  # estimated approach speed along the direction (0 if unknown)
    contact_pos_nwu_m: Vec3 | None = None


@dataclass(frozen=True)
class AttitudeTarget:
    """Attitude + collective thrust setpoint (maps to SET_ATTITUDE_TARGET).

    `thrust_N` is the total thrust along body +z; the MAVLink boundary normalizes it.
    """

    t_s: float
    q_wxyz: Quat  # desired body FLU -> world NWU
    thrust_N: float
    body_rate_flu_rad_s: Vec3 | None = None  # None: let the autopilot's attitude loop decide


@dataclass(frozen=True)
class PositionTarget:
    """Position/velocity/acceleration setpoint (maps to SET_POSITION_TARGET_LOCAL_NED).

    A field set to None is unset (ignored by the autopilot), as PX4's type_mask does.
    """

    t_s: float
    pos_nwu_m: Vec3 | None = None
    vel_nwu_m_s: Vec3 | None = None
    acc_nwu_m_s2: Vec3 | None = None
    yaw_rad: float | None = None  # yaw about +z up, NWU (0 = north, positive towards west)


@dataclass(frozen=True)
class FlatOutput:
    """Reference for the tracking controller at one instant (trajectory.update(t_s) -> FlatOutput)."""

    pos_nwu_m: Vec3
    vel_nwu_m_s: Vec3 = (0.0, 0.0, 0.0)
    acc_nwu_m_s2: Vec3 = (0.0, 0.0, 0.0)
    yaw_rad: float = 0.0
    yaw_rate_rad_s: float = 0.0


@dataclass(frozen=True)
class StampedHallFrame:
    """A Hall frame with the host time it arrived (`t_s`, the companion's clock)."""

    t_s: float
    frame: HallFrame


@dataclass(frozen=True)
class AutopilotStatus:
    """What the autopilot reports about itself (HEARTBEAT, EXTENDED_SYS_STATE), decoded."""

    t_s: float
    armed: bool
    mode: str  # PX4 mode name: "POSCTL", "OFFBOARD", "HOLD", "LAND", "TAKEOFF", ...
    landed: bool


@dataclass(frozen=True)
class HallLinkCounts:
    """Cumulative counters of the companion's Hall decoder (its HallPort's stats) at one step."""

    frames_ok: int = 0
    bad_frames: int = 0  # candidates that failed the CRC or reserved-bit check
    bytes_skipped: int = 0  # bytes discarded while searching for frames


@dataclass(frozen=True)
class CoreInputs:
    """Everything CompanionCore.step sees in one cycle; each item carries its own timestamp.

    `hall` and `imu` hold every sample that arrived since the previous step (possibly none);
    `vehicle` and `status` are the latest received (None until the first one arrives);
    `hall_link` the Hall decoder's counters (None: the shell has no Hall port).
    """

    hall: tuple[StampedHallFrame, ...] = ()
    imu: tuple[ImuSample, ...] = ()
    vehicle: VehicleState | None = None
    status: AutopilotStatus | None = None
    hall_link: HallLinkCounts | None = None


class Request(str, Enum):
    """Actions the core asks its shell to perform on the autopilot."""

    ARM = "arm"
    OFFBOARD = "offboard"
    LAND = "land"  # DO_SET_MODE AUTO.LAND
    NAV_LAND = "nav_land"  # MAV_CMD_NAV_LAND: land here (PX4 switches to AUTO.LAND too)
    HOLD = "hold"
    DISARM = "disarm"  # never forced: PX4 refuses it in the air


def components(word: str, labels: tuple[str, ...]) -> dict[str, Any]:
    """Field metadata of a tuple-valued signal: one CSV column per component, named by replacing
    `word` in the field's name with each label, as truth.csv names them (pos_nwu_m -> x_nwu_m, ...)."""
    return {"components": (word, labels)}


_XYZ = ("x", "y", "z")
_XYZ_DIR = ("dir_x", "dir_y", "dir_z")
_ARMS = ("1", "2", "3", "4")


@dataclass(frozen=True)
class CoreSignals:
    """The companion's own signals of one control cycle: one row of its signals.csv.

    None: unknown in this cycle (no pose yet, no setpoint, no Hall data yet). companion/logs.py
    derives the CSV columns from these fields (their `components` metadata for tuples), so the
    columns cannot drift from the fields.
    """

    t_s: float  # the companion's clock (seconds since its start; simulation time in lockstep)
    phase: str
    #: the autopilot's clock of the pose used this cycle (VehicleState.t_autopilot_s): joins truth.csv's t_s
    t_autopilot_s: float | None = None
    pos_nwu_m: Vec3 | None = field(default=None, metadata=components("pos", _XYZ))  # the autopilot's estimate
    vel_nwu_m_s: Vec3 | None = field(default=None, metadata=components("vel", ("vx", "vy", "vz")))
    pitch_deg: float | None = None
    tilt_deg: float | None = None
    ref_pos_nwu_m: Vec3 | None = field(default=None, metadata=components("pos", _XYZ))  # controller reference
    ref_vel_nwu_m_s: Vec3 | None = field(default=None, metadata=components("vel", ("vx", "vy", "vz")))
    thrust_N: float | None = None  # the attitude setpoint sent: collective thrust along body +z
    q_des_wxyz: Quat | None = field(  # body FLU -> world NWU
        default=None, metadata=components("wxyz", tuple(f"nwu_flu_{c}" for c in "wxyz")))
    adc_counts: tuple[int, int, int, int] | None = field(  # raw Hall ADC of arm j (0..1023)
        default=None, metadata=components("adc", tuple(f"adc{j}" for j in _ARMS)))
    arm_length_m: tuple[float, float, float, float] | None = field(  # filtered l_j
        default=None, metadata=components("arm_length", tuple(f"l{j}" for j in _ARMS)))
    deflection_m: tuple[float, float, float, float] | None = field(  # L - l_j, positive when compressed
        default=None, metadata=components("deflection", tuple(f"defl{j}" for j in _ARMS)))
    hall_fallback: bool = False  # impact detection from the IMU alone (Hall data stale or bad)
    detector_mode: str | None = None  # the arbiter's: hall | hall_confirmed | imu (None: no Hall detector)
    hall_health: str | None = None  # the Hall link: good | degraded | bad (None: no Hall detector)
    impacts_rejected: int = 0  # Hall events the arbiter rejected (contradicted by the pose, unconfirmed)
    impact_count: int = 0
    # Each detector's own detection in this cycle, whether or not the supervisor acted on it (ARQ flies
    # on the Hall one, Quad and the fallback on the IMU one): its time (companion clock) and direction.
    hall_impact_t_s: float | None = None
    hall_impact_dir_nwu: Vec3 | None = field(default=None, metadata=components("dir", _XYZ_DIR))
    imu_impact_t_s: float | None = None
    imu_impact_dir_nwu: Vec3 | None = field(default=None, metadata=components("dir", _XYZ_DIR))
    #: time since the last motion-capture pose the companion forwarded to PX4 (companion/mocap.py);
    #: None without a motion-capture input or before its first pose
    mocap_age_s: float | None = None


@dataclass(frozen=True)
class CoreOutputs:
    """What CompanionCore.step decides: at most one setpoint, requests, events, its phase and signals."""

    attitude: AttitudeTarget | None = None
    position: PositionTarget | None = None
    requests: tuple[Request, ...] = ()
    impacts: tuple[ImpactEvent, ...] = ()
    phase: str = "idle"
    done: bool = False
    warnings: tuple[str, ...] = ()
    signals: CoreSignals | None = None  # None only for outputs not made by CompanionCore.step
