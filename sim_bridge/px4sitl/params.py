"""PX4 parameters for ARQ and Quad, derived in one place from our robot parameters.

The same table is (a) set at PX4 SITL start-up (PX4_PARAM_<NAME>) when our physics drives PX4 and
(b) written as docs/deploy/px4-params.txt (ARQ) and docs/deploy/px4-params-quad.txt, the files a lab
loads on the Pixhawk (QGroundControl: Vehicle Setup > Parameters > Tools > Load from file). A test
checks the files against this code, so the docs and the simulation cannot disagree:

    python -m sim_bridge.px4sitl.params --write      # regenerate docs/deploy/px4-params*.txt
    python -m sim_bridge.px4sitl.params --check      # exit 1 if they differ

Names are PX4 main's (checked against the SITL build's etc/extras/parameters.json.xz in tests).
"""
from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from enum import Enum
from pathlib import Path
from typing import TYPE_CHECKING

from arq_contracts.types import ARM_DIRS_FLU, GRAVITY_M_S2

from ..ned import frd_from_flu
from .bridge import BridgeConfig
from .mocap import MocapStreamConfig

if TYPE_CHECKING:
    from ..dynamics.params import RobotParams

REPO = Path(__file__).resolve().parents[2]
DEPLOY_FILES = {"arq": REPO / "docs" / "deploy" / "px4-params.txt",
                "quad": REPO / "docs" / "deploy" / "px4-params-quad.txt"}


class Scope(Enum):
    BOTH = "both"  # set in SITL and on the Pixhawk
    PIXHAWK = "pixhawk"  # hardware only (serial ports the SITL build does not have)


@dataclass(frozen=True)
class Param:
    name: str
    value: float | int
    comment: str
    scope: Scope = Scope.BOTH

    @property
    def is_int(self) -> bool:
        return isinstance(self.value, int)


def _r(x: float, nd: int = 4) -> float:
    return float(round(x, nd))


def airframe_params(robot_params: RobotParams) -> list[Param]:
    """Rotor geometry, moment coefficients and thrust model of an X quad (sim_bridge.dynamics RobotParams).

    PX4 rotor i (CA_ROTORi_*, PWM_MAIN_FUNC i+1 = Motor i+1, HIL_ACTUATOR_CONTROLS.controls[i]) is our
    arm j = i + 1 at L e_j (FLU) -> FRD. PX4's rotor moment is -CT KM axis with axis (0, 0, -1) FRD,
    i.e. +CT KM about FRD z; our arms 1, 3 give -c_tau f about FLU z = +c_tau f about FRD z: KM = +c_tau.
    """
    L = float(robot_params.arm_length_m)
    c_tau = float(robot_params.c_tau_m)
    f_max = float(robot_params.max_thrust_per_motor_N)
    hover = robot_params.mass_kg * GRAVITY_M_S2 / (4.0 * f_max)
    out = [Param("CA_AIRFRAME", 0, "multicopter"), Param("CA_ROTOR_COUNT", 4, "X quadrotor")]
    for i in range(4):
        p = frd_from_flu(L * ARM_DIRS_FLU[i])
        km = c_tau if i in (0, 2) else -c_tau
        out += [
            Param(f"CA_ROTOR{i}_PX", _r(p[0]), f"arm {i + 1} at L e_{i + 1}, L = {L:g} m (FRD x)"),
            Param(f"CA_ROTOR{i}_PY", _r(p[1]), "FRD y"),
            Param(f"CA_ROTOR{i}_PZ", 0.0, "rotor plane through the centre of mass"),
            Param(f"CA_ROTOR{i}_CT", _r(f_max, 3), "thrust at full command [N] (max_thrust_per_motor_N)"),
            Param(f"CA_ROTOR{i}_KM", _r(km), "yaw moment per newton of thrust [m] (c_tau; + = CCW rotor)"),
        ]
    out += [
        Param("THR_MDL_FAC", 0.0, "thrust linear in the motor command: the thrust model the companion assumes"),
        Param("MPC_THR_HOVER", _r(hover, 3), f"mass {robot_params.mass_kg:.3f} kg * g / (4 x {f_max:g} N)"),
    ]
    return out


def control_params() -> list[Param]:
    """The attitude loop the companion's thrust direction relies on (1/MC_PITCH_P is the lookahead)."""
    return [
        Param("MC_ROLL_P", 6.5, "attitude P (PX4 main's default is 4.0)"),
        Param("MC_PITCH_P", 6.5, "attitude P"),
        Param("MC_ROLLRATE_MAX", 220.0, "deg/s"),
        Param("MC_PITCHRATE_MAX", 220.0, "deg/s"),
        Param("MC_YAWRATE_MAX", 200.0, "deg/s"),
    ]


def mocap_params(mocap: MocapStreamConfig = MocapStreamConfig(), bridge: BridgeConfig = BridgeConfig()) -> list[Param]:
    """Motion capture as external vision into EKF2: position, velocity and yaw, height from vision."""
    delay_ms = mocap.mean_delay_s(bridge.step_s) * 1000.0
    return [
        Param("EKF2_EV_CTRL", 15 if mocap.send_velocity else 11,
              "external vision: horizontal position 1 + vertical position 2 + velocity 4 + yaw 8"),
        Param("EKF2_HGT_REF", 3, "height from vision"),
        Param("EKF2_EV_DELAY", _r(delay_ms, 1), "ms, capture to PX4; measure it for your mocap pipeline"),
        Param("EKF2_EV_NOISE_MD", 0, "use the reported variances (the parameters are lower bounds)"),
        Param("EKF2_EVP_NOISE", _r(max(0.01, mocap.pos_noise_m), 3), "m (PX4's minimum 0.01)"),
        Param("EKF2_EVV_NOISE", _r(max(0.01, mocap.vel_noise_m_s), 3), "m/s"),
        Param("EKF2_EVA_NOISE", _r(max(0.05, mocap.att_noise_rad), 3), "rad (PX4's minimum 0.05)"),
        Param("EKF2_GPS_CTRL", 0, "no GNSS indoors"),
        Param("EKF2_BARO_CTRL", 0, "no barometer fusion: height from mocap only"),
        Param("EKF2_MAG_TYPE", 5, "no magnetometer fusion indoors: heading from mocap"),
        Param("SYS_HAS_GPS", 0, "no GNSS receiver expected"),
    ]


def failsafe_params() -> list[Param]:
    return [
        Param("COM_OF_LOSS_T", 1.0, "s without offboard setpoints -> offboard loss"),
        Param("COM_OBL_RC_ACT", 4, "offboard loss: 4 Land (5 Hold; 0 Position mode hands over to a safety "
                                   "pilot, falling back to NAV_RCL_ACT without RC); COM_OBL_ACT no longer exists"),
        Param("COM_DISARM_LAND", 2.0, "s on the ground after landing -> disarm"),
    ]


def link_params() -> list[Param]:
    """TELEM2 to the Odroid (hardware only) and the system id the companion expects."""
    return [
        Param("MAV_SYS_ID", 1, "the companion's target system (SITL would use instance + 1)"),
        Param("MAV_PROTO_VER", 2, "MAVLink 2"),
        Param("MAV_1_CONFIG", 102, "TELEM 2 to the Odroid", Scope.PIXHAWK),
        Param("MAV_1_MODE", 2, "onboard stream set", Scope.PIXHAWK),
        Param("MAV_1_RATE", 0, "B/s; 0 = half the link's maximum", Scope.PIXHAWK),
        Param("MAV_1_FORWARD", 0, "no forwarding to other links", Scope.PIXHAWK),
        Param("SER_TEL2_BAUD", 921600, "baud", Scope.PIXHAWK),
    ]


def px4_param_table(robot_params: RobotParams, mocap: MocapStreamConfig = MocapStreamConfig(),
                    bridge: BridgeConfig = BridgeConfig()) -> list[Param]:
    """Every parameter we set, in file order."""
    return (link_params() + failsafe_params() + mocap_params(mocap, bridge) + control_params()
            + airframe_params(robot_params))


def sitl_params(robot_params: RobotParams, mocap: MocapStreamConfig = MocapStreamConfig(),
                bridge: BridgeConfig = BridgeConfig()) -> dict[str, float | int]:
    """{NAME: value} for PX4 SITL start-up (the hardware-only ones left out)."""
    return {p.name: p.value for p in px4_param_table(robot_params, mocap, bridge) if p.scope is Scope.BOTH}


def render_params_file(robot_name: str, table: list[Param]) -> str:
    """QGroundControl's parameter file format: `sysid compid NAME value type` (6 INT32, 9 REAL32)."""
    lines = [
        f"# PX4 parameters for {robot_name.upper()} with the ARQ companion (PX4 main names).",
        "# Generated by `python -m sim_bridge.px4sitl.params --write` from the robot parameters the simulator",
        "# flies with; the PX4 SITL runs set the same values (except the [pixhawk only] lines). Do not edit.",
        "# Load: QGroundControl > Vehicle Setup > Parameters > Tools > Load from file; reboot afterwards.",
        "# Vehicle-Id\tComponent-Id\tName\tValue\tType",
    ]
    for p in table:
        tag = " [pixhawk only]" if p.scope is Scope.PIXHAWK else ""
        if p.comment or tag:
            lines.append(f"# {p.name}: {p.comment}{tag}")
        if p.is_int:
            lines.append(f"1\t1\t{p.name}\t{p.value}\t6")
        else:
            v = float(p.value)
            assert math.isfinite(v)
            text = f"{v:.6g}"
            lines.append(f"1\t1\t{p.name}\t{text if any(c in text for c in '.e') else text + '.0'}\t9")
    return "\n".join(lines) + "\n"


def deploy_texts() -> dict[str, str]:
    from ..dynamics import ARQ, QUAD

    return {name: render_params_file(name, px4_param_table(p)) for name, p in (("arq", ARQ), ("quad", QUAD))}


def parse_params_file(text: str) -> dict[str, float]:
    """{NAME: value} from a QGroundControl parameter file (comments skipped)."""
    out = {}
    for ln in text.splitlines():
        if not ln.strip() or ln.lstrip().startswith("#"):
            continue
        cols = ln.split("\t")
        out[cols[2]] = float(cols[3])
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m sim_bridge.px4sitl.params")
    g = ap.add_mutually_exclusive_group(required=True)
    g.add_argument("--write", action="store_true")
    g.add_argument("--check", action="store_true")
    a = ap.parse_args(argv)
    bad = 0
    for name, text in deploy_texts().items():
        path = DEPLOY_FILES[name]
        if a.write:
            path.write_text(text)
            print(f"wrote {path}")
        elif not path.exists() or path.read_text() != text:
            print(f"{path} differs from the parameters the simulation sets (run with --write)", file=sys.stderr)
            bad = 1
    return bad


if __name__ == "__main__":
    raise SystemExit(main())
