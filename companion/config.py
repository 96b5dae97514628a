"""Companion configuration: dataclasses with units and bounds, loaded from TOML (stdlib tomllib).

Every section is a frozen dataclass; every numeric field declares its unit and bounds in the field
metadata, and `load_config` rejects unknown sections/keys, wrong types and out-of-range values with a
`UserError` that names the key (`[control].kx_N_m`). Defaults describe the ARQ robot of the paper
flown through the emulated PX4 (docs/companion.md lists every key); `robot = "quad"` switches the
vehicle defaults to the rigid twin.

The thrust model must match the autopilot: PX4-style normalized collective thrust u in [0, 1] maps to
newtons as thrust_N = max_total_thrust_N * u (the emulator's model, docs/mavlink.md). On a real robot
set `max_total_thrust_N` from a thrust-stand measurement or from the hover throttle:
max_total_thrust_N = mass_kg * g / hover_throttle.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from arq_contracts.cli_checks import parse_toml_bytes, read_regular_file
from arq_contracts.errors import UserError
from arq_contracts.types import GRAVITY_M_S2


def _num(default: float, lo: float, hi: float, unit: str, doc: str = ""):
    """A numeric field with inclusive bounds [lo, hi] and its unit (for messages and docs)."""
    return field(default=default, metadata={"min": lo, "max": hi, "unit": unit, "doc": doc})


def _choice(default: str, choices: tuple[str, ...], doc: str = ""):
    return field(default=default, metadata={"choices": choices, "doc": doc})


def _text(default: str, doc: str = ""):
    return field(default=default, metadata={"doc": doc})


@dataclass(frozen=True)
class VehicleConfig:
    """Physical vehicle as the companion sees it (weigh the robot; measure the thrust)."""

    robot: str = _choice("arq", ("arq", "quad"), "arq: Hall-based impact detection; quad: IMU-based")
    mass_kg: float = _num(1.408, 0.05, 20.0, "kg", "take-off mass including battery")
    max_total_thrust_N: float = _num(23.68, 1.0, 500.0, "N", "collective thrust at normalized thrust 1.0")
    arm_length_m: float = _num(0.19, 0.01, 2.0, "m", "free arm length L")


@dataclass(frozen=True)
class ControlConfig:
    """SE(3) geometric tracking controller (Lee, Leok, McClamroch 2010), gains in force units.

    Gains are forces per error (N/m, N s/m), as in Lee et al.: the same gains on a heavier robot give
    a slower response, which is how the paper's two robots share one controller.
    """

    rate_hz: float = _num(250.0, 20.0, 1000.0, "Hz", "control loop rate")
    kx_N_m: float = _num(14.0, 0.0, 500.0, "N/m", "position gain")
    kv_N_s_m: float = _num(7.0, 0.0, 200.0, "N s/m", "velocity gain")
    ki_N_m_s: float = _num(1.0, 0.0, 100.0, "N/(m s)", "integral gain (mass/thrust-model mismatch)")
    integral_limit_N: float = _num(2.0, 0.0, 50.0, "N", "anti-windup clamp on the integral force")
    integral_zone_m: float = _num(0.2, 0.0, 10.0, "m", "integrate only within this distance of the reference")
    acc_lookahead_s: float = _num(0.15, 0.0, 0.5, "s", "feed the reference acceleration forward this early: "
                                  "the autopilot's attitude time constant, ~1/MC_PITCH_P = 1/6.5 s")
    max_tilt_deg: float = _num(75.0, 5.0, 89.0, "deg", "commanded tilt limit (vertical force has priority)")
    min_thrust_N: float = _num(0.5, 0.0, 50.0, "N", "lowest collective thrust commanded in flight")
    max_thrust_fraction: float = _num(0.95, 0.1, 1.0, "1", "highest collective thrust, fraction of max_total_thrust_N")
    xy_margin_fraction: float = _num(0.3, 0.0, 0.9, "1", "thrust kept for horizontal control when the vertical "
                                     "demand saturates, fraction of the max (PX4's MPC_THR_XY_MARG)")
    telemetry_timeout_s: float = _num(0.5, 0.02, 10.0, "s", "pose older than this in flight (link alive) -> LAND, "
                                      "mission aborted")
    arming_timeout_s: float = _num(10.0, 1.0, 120.0, "s", "OFFBOARD + armed must be confirmed within this")
    land_timeout_s: float = _num(20.0, 1.0, 300.0, "s", "landed/disarmed must be reported within this after LAND")


@dataclass(frozen=True)
class RecoveryConfig:
    """Collision recovery supervisor NOMINAL -> IMPACT -> RECOVER -> HOVER (eq. 17)."""

    detector: str = _choice("auto", ("auto", "hall", "imu"), "auto: hall for arq, imu for quad")
    recovery_distance_m: float = _num(0.1, 0.0, 2.0, "m", "L_c of eq. (17): distance back from the contact")
    recovery_duration_s: float = _num(0.6, 0.05, 5.0, "s", "smooth reference from detection point to p_r")
    impact_phase_max_s: float = _num(0.25, 0.01, 2.0, "s", "longest IMPACT phase before RECOVER")
    settle_pos_m: float = _num(0.15, 0.01, 2.0, "m", "HOVER when within this of p_r ...")
    settle_vel_m_s: float = _num(0.2, 0.01, 5.0, "m/s", "... and slower than this ...")
    settle_dwell_s: float = _num(0.3, 0.0, 10.0, "s", "... for this long")
    recover_timeout_s: float = _num(5.0, 0.5, 60.0, "s", "RECOVER gives up (warns) and hovers after this")
    rearm_s: float = _num(0.3, 0.0, 10.0, "s", "ignore new detections this long after one (contact chatter)")
    hall_timeout_s: float = _num(0.1, 0.005, 10.0, "s", "Hall stream silent this long (awake time) -> IMU fallback + warning")
    release_deflection_m: float = _num(0.004, 0.0, 0.1, "m", "contact over when every arm is compressed less than this")
    calibration: str = _text("", "Hall calibration file; empty: physical model")


@dataclass(frozen=True)
class MissionConfig:
    """Mission geometry (world NWU, m). The wall's position is never given to the robot."""

    takeoff_alt_m: float = _num(1.0, 0.2, 20.0, "m", "hover altitude above the start point")
    takeoff_speed_m_s: float = _num(0.5, 0.05, 5.0, "m/s", "climb speed")
    settle_s: float = _num(2.0, 0.0, 600.0, "s", "hover after take-off, before the mission")
    hover_s: float = _num(3.0, 0.0, 600.0, "s", "hover after the mission or a recovery, before landing")
    land_speed_m_s: float = _num(0.4, 0.05, 3.0, "m/s", "descent speed")
    wall_speed_m_s: float = _num(2.0, 0.1, 6.0, "m/s", "approach speed at the planned contact")
    wall_pitch_deg: float = _num(0.0, -60.0, 60.0, "deg", "pitch at contact (+ nose down, accelerating)")
    wall_plan_x_m: float = _num(2.5, 0.3, 50.0, "m", "where the offline plan expects contact (centre x); "
                                "the plan continues past it, the supervisor never uses it")
    wall_accel_m_s2: float = _num(4.0, 0.5, 15.0, "m/s^2", "run-up acceleration")
    wall_lead_s: float = _num(0.3, 0.0, 1.0, "s", "contact acceleration blended in over this long before the plan point")
    wall_timeout_s: float = _num(4.0, 0.5, 60.0, "s", "after the plan point without impact: stop, hover, land")
    wall_repeats: int = _num(1, 1, 100, "1", "wall approaches in one flight: after each recovery hover hover_s, "
                             "fly back to the start point, hover settle_s, approach again (Fig. 10)")
    wall_return_speed_m_s: float = _num(1.0, 0.1, 5.0, "m/s", "peak speed of the flight back to the start point "
                                        "between wall approaches")
    step_interval_s: float = _num(5.0, 1.0, 60.0, "s", "Section V-C: setpoints every interval")
    circle_radius_m: float = _num(1.0, 0.1, 10.0, "m", "Section V-C circle radius")
    circle_periods_s: tuple = field(default=(2 * math.pi, math.pi), metadata={"doc": "periods flown in turn, s"})
    circle_laps: float = _num(2.0, 0.25, 100.0, "1", "laps per period")


@dataclass(frozen=True)
class LinkConfig:
    """MAVLink link behaviour (companion/mavlink/link.py)."""

    system_id: int = _num(1, 1, 255, "1", "companion's MAVLink system id (same system as PX4)")
    component_id: int = _num(191, 1, 255, "1", "MAV_COMP_ID_ONBOARD_COMPUTER")
    target_system: int = _num(1, 1, 255, "1", "autopilot system id")
    target_component: int = _num(1, 0, 255, "1", "autopilot component id")
    connect_timeout_s: float = _num(10.0, 0.1, 600.0, "s", "wait this long for the autopilot's heartbeat")
    link_loss_s: float = _num(1.0, 0.1, 60.0, "s", "no message at all for this long -> link lost (streams run at "
                              "telemetry_hz, so silence means the link, not one stream)")
    command_timeout_s: float = _num(1.5, 0.1, 30.0, "s", "COMMAND_ACK wait per attempt")
    offboard_prestream_s: float = _num(1.0, 0.5, 10.0, "s", "stream setpoints this long before OFFBOARD")
    telemetry_hz: float = _num(100.0, 1.0, 1000.0, "Hz", "requested rate of pose/IMU streams")
    signing_key_hex: str = _text("", "64 hex chars: MAVLink 2 signing key; empty: unsigned")


@dataclass(frozen=True)
class EstimationConfig:
    """Where the position controller and the recovery supervisor take their state from (companion/state_source.py).

    autopilot: the autopilot's estimate (LOCAL_POSITION_NED + ATTITUDE_QUATERNION), as before.
    mocap: position, velocity and yaw from the companion's motion-capture input (`--mocap`), tilt and body
    rates from the autopilot (the paper: the controller "reads estimated current states (p, v, psi)" and
    "the project relies on motion capture for state estimation"); falls back to the autopilot's estimate,
    with a warning, while no pose has arrived for mocap_stale_s.
    """

    state_source: str = _choice("autopilot", ("autopilot", "mocap"),
                                "autopilot: PX4's estimate; mocap: p, v, yaw from the motion-capture input")
    mocap_velocity: str = _choice("stream", ("stream", "difference"),
                                  "stream: the pose's own velocity where it carries one (else the difference); "
                                  "difference: always the low-passed difference of successive poses")
    mocap_vel_cutoff_hz: float = _num(20.0, 1.0, 100.0, "Hz", "first-order low-pass of the differenced velocity")
    mocap_stale_s: float = _num(0.2, 0.01, 5.0, "s", "no pose for this long -> the autopilot's estimate (warning); "
                                "PX4 EKF2's EV_MAX_INTERVAL")


@dataclass(frozen=True)
class LogConfig:
    flush_s: float = _num(0.5, 0.05, 1.0, "s", "flush the CSV and .tlog at least this often")


@dataclass(frozen=True)
class CompanionConfig:
    vehicle: VehicleConfig = field(default_factory=VehicleConfig)
    control: ControlConfig = field(default_factory=ControlConfig)
    recovery: RecoveryConfig = field(default_factory=RecoveryConfig)
    mission: MissionConfig = field(default_factory=MissionConfig)
    link: LinkConfig = field(default_factory=LinkConfig)
    log: LogConfig = field(default_factory=LogConfig)
    estimation: EstimationConfig = field(default_factory=EstimationConfig)

    @property
    def detector(self) -> str:
        """The impact detector in use: 'hall' or 'imu'."""
        if self.recovery.detector != "auto":
            return self.recovery.detector
        return "hall" if self.vehicle.robot == "arq" else "imu"


#: Table I per robot: (mass without battery, maximum payload) [kg]; and the battery, 0.374 kg (the
#: value docs/model.md infers from the hover flight times, rounded as a lab's scale would read it).
#: Deliberately the companion's own numbers, not the simulator's (sim_bridge.dynamics.params): the
#: companion is configured by its user for the vehicle in front of them ([vehicle] in the config),
#: never by the simulator, and must not import it (docs/architecture.md s.2); so its defaults are
#: what a lab would measure (1.408 kg for ARQ against the simulator's 1.40771 kg).
_TABLE1_KG = {"arq": (1.034, 1.38), "quad": (0.844, 1.64)}
_BATTERY_KG = 0.374
#: Vehicle defaults per robot: mass with the battery, and the maximum collective thrust from Table I,
#: (mass without battery + maximum payload) g. config_from_dict starts every [vehicle] from these;
#: VehicleConfig's own field defaults are ARQ's, rounded (23.68 N) as docs/companion.md lists them.
ROBOT_DEFAULTS: dict[str, dict[str, float]] = {
    robot: {"mass_kg": m_nb + _BATTERY_KG, "max_total_thrust_N": (m_nb + payload) * GRAVITY_M_S2}
    for robot, (m_nb, payload) in _TABLE1_KG.items()
}

_SECTION_TYPES = {
    "vehicle": VehicleConfig, "control": ControlConfig, "recovery": RecoveryConfig,
    "mission": MissionConfig, "link": LinkConfig, "log": LogConfig, "estimation": EstimationConfig,
}


def _check_value(section: str, f: dataclasses.Field, value: Any) -> Any:
    key = f"[{section}].{f.name}"
    meta = f.metadata
    if "choices" in meta:
        if value not in meta["choices"]:
            raise UserError(f"config {key} must be one of {', '.join(meta['choices'])}, got {value!r}")
        return value
    if "min" in meta:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise UserError(f"config {key} must be a number ({meta['unit']}), got {value!r}")
        if not math.isfinite(value) or not meta["min"] <= value <= meta["max"]:
            raise UserError(f"config {key} = {value!r} is out of range [{meta['min']}, {meta['max']}] {meta['unit']}")
        if isinstance(f.default, int) and not isinstance(f.default, bool):
            if value != int(value):
                raise UserError(f"config {key} must be an integer, got {value!r}")
            return int(value)
        return float(value)
    if isinstance(f.default, str):
        if not isinstance(value, str):
            raise UserError(f"config {key} must be a string, got {value!r}")
        return value
    if isinstance(f.default, tuple):
        if not isinstance(value, list) or not value or not all(
                isinstance(v, (int, float)) and not isinstance(v, bool) and 0 < v < 1e4 for v in value):
            raise UserError(f"config {key} must be a non-empty list of positive numbers, got {value!r}")
        return tuple(float(v) for v in value)
    raise UserError(f"config {key}: unsupported value {value!r}")  # pragma: no cover


def config_from_dict(data: dict[str, Any]) -> CompanionConfig:
    """Build a validated CompanionConfig from nested dicts (as tomllib returns); UserError names the key."""
    if not isinstance(data, dict):
        raise UserError("config must be a table of sections")
    for name in data:
        if name not in _SECTION_TYPES:
            raise UserError(f"config: unknown section [{name}] (known: {', '.join(_SECTION_TYPES)})")
    robot = data.get("vehicle", {}).get("robot", "arq") if isinstance(data.get("vehicle"), dict) else "arq"
    sections = {}
    for name, cls in _SECTION_TYPES.items():
        raw = data.get(name, {})
        if not isinstance(raw, dict):
            raise UserError(f"config: [{name}] must be a table")
        fields = {f.name: f for f in dataclasses.fields(cls)}
        values: dict[str, Any] = {}
        if name == "vehicle" and robot in ROBOT_DEFAULTS:
            values.update(ROBOT_DEFAULTS[robot])
        for key, value in raw.items():
            if key not in fields:
                raise UserError(f"config: unknown key [{name}].{key} (known: {', '.join(fields)})")
            values[key] = _check_value(name, fields[key], value)
        sections[name] = cls(**values)
    cfg = CompanionConfig(**sections)
    _check_consistency(cfg)
    return cfg


def _check_consistency(cfg: CompanionConfig) -> None:
    """Cross-field rules that single bounds cannot express."""
    weight_N = cfg.vehicle.mass_kg * GRAVITY_M_S2
    usable_N = cfg.vehicle.max_total_thrust_N * cfg.control.max_thrust_fraction
    if usable_N <= 1.1 * weight_N:
        raise UserError(
            f"config [vehicle].max_total_thrust_N = {cfg.vehicle.max_total_thrust_N:g} N leaves no margin over "
            f"the weight {weight_N:.2f} N of [vehicle].mass_kg (need > 1.1 x weight after max_thrust_fraction)")
    key = cfg.link.signing_key_hex
    if key:
        try:
            raw = bytes.fromhex(key)
        except ValueError:
            raw = b""
        if len(raw) != 32:
            raise UserError("config [link].signing_key_hex must be 64 hexadecimal characters (32 bytes)")


def default_config(robot: str = "arq", **overrides: dict[str, Any]) -> CompanionConfig:
    """Defaults for `robot`, with optional per-section overrides: default_config('quad', mission={...})."""
    data: dict[str, Any] = {k: dict(v) for k, v in overrides.items()}
    data.setdefault("vehicle", {})["robot"] = robot
    return config_from_dict(data)


def load_config(path: str | Path | None, robot: str | None = None) -> CompanionConfig:
    """Load and validate a TOML file (None: defaults). `robot` overrides [vehicle].robot if given."""
    if path is None:
        return default_config(robot or "arq")
    p = Path(path)
    if p.is_dir():
        raise UserError(f"--config: {p} is a directory, expected a TOML file")
    try:
        data = parse_toml_bytes(read_regular_file(p, f"--config: {p}"), f"--config: {p}")
    except FileNotFoundError:
        raise UserError(f"--config: file not found: {p}") from None
    except OSError as exc:
        raise UserError(f"--config: {p} cannot be read: {exc.strerror or exc}") from None
    if robot is not None:
        data.setdefault("vehicle", {})["robot"] = robot
    return config_from_dict(data)


def describe(cfg_cls: type[CompanionConfig] = CompanionConfig) -> list[tuple[str, str, Any, str, str]]:
    """(key, unit, default, bounds, doc) rows for docs/companion.md."""
    rows = []
    for name, cls in _SECTION_TYPES.items():
        for f in dataclasses.fields(cls):
            m = f.metadata
            bounds = f"[{m['min']}, {m['max']}]" if "min" in m else ("|".join(m["choices"]) if "choices" in m else "")
            default = f.default if f.default is not dataclasses.MISSING else "(list)"
            rows.append((f"[{name}].{f.name}", m.get("unit", ""), default, bounds, m.get("doc", "")))
    return rows
