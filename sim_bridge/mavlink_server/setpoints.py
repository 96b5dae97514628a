"""Offboard setpoints as PX4 takes them: SET_POSITION_TARGET_LOCAL_NED and SET_ATTITUDE_TARGET
decoded with PX4's type_mask rules into the autopilot's NWU/FLU setpoints, or rejected with a reason.

Pure functions of the message (and, where PX4 needs it, the current heading or the previous thrust).
A set type_mask bit means "field unused" (POSITION_TARGET_TYPEMASK / ATTITUDE_TARGET_TYPEMASK in
arq_contracts.px4); an unused field becomes NaN ("unset") in the autopilot's setpoint.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from pymavlink.dialects.v20 import common as mavlink2

from arq_contracts.px4 import AttitudeTargetIgnore, MavFrame, PositionTargetIgnore

from .. import ned
from ..autopilot import OffboardSetpoint, TrajectorySetpoint
from ..autopilot import qmath as qm

M = mavlink2
NAN = float("nan")
#: |position|, |velocity|, |acceleration| beyond this is garbage, not a setpoint.
SETPOINT_LIMIT = 1.0e4
#: A quaternion whose norm is further than this from 1 is not an attitude.
UNIT_QUATERNION_TOLERANCE = 0.1
_P = PositionTargetIgnore
_A = AttitudeTargetIgnore
# plain ints for the per-message tests (an int & IntFlag costs ~2 us: the enum machinery builds a flag)
_P_FORCE_SET, _P_ACCELERATION, _P_YAW, _P_YAW_RATE = (int(f) for f in (_P.FORCE_SET, _P.ACCELERATION, _P.YAW, _P.YAW_RATE))
_A_ATTITUDE, _A_THROTTLE, _A_THRUST_BODY_SET = int(_A.ATTITUDE), int(_A.THROTTLE), int(_A.THRUST_BODY_SET)
_A_RATES = (int(_A.ROLL_RATE), int(_A.PITCH_RATE), int(_A.YAW_RATE))


@dataclass(frozen=True)
class Rejected:
    """Why a setpoint message is not flown (logged, counted in LinkStats.setpoints_rejected)."""

    reason: str


def _field3(msg: M.MAVLink_message, tm: int, first_bit: int, names: tuple[str, str, str]) -> list[float]:
    """Values of three fields, NaN where the type_mask ignores them (PX4's 'unset')."""
    return [NAN if tm & (1 << (first_bit + k)) else float(getattr(msg, n)) for k, n in enumerate(names)]


def decode_position_target(msg: M.MAVLink_message, q_nwu_flu: qm.Q | None) -> TrajectorySetpoint | Rejected:
    """SET_POSITION_TARGET_LOCAL_NED -> TrajectorySetpoint (NWU).

    Frames LOCAL_NED and BODY_NED (velocity/acceleration turned by the current heading, taken from
    `q_nwu_flu`, the estimate's attitude; None = heading 0). Accepted mixes are PX4's: every axis
    needs a position, velocity or acceleration, x and y in pairs; force setpoints are refused.
    """
    tm = msg.type_mask
    if msg.coordinate_frame not in (MavFrame.LOCAL_NED, MavFrame.BODY_NED):
        return Rejected(f"coordinate_frame {msg.coordinate_frame} unsupported "
                        f"(use LOCAL_NED={int(MavFrame.LOCAL_NED)} or BODY_NED={int(MavFrame.BODY_NED)})")
    if tm & _P_FORCE_SET and (tm & _P_ACCELERATION) != _P_ACCELERATION:
        return Rejected(f"force setpoints (type_mask bit {int(_P.FORCE_SET)}) are not supported by PX4")
    pos = _field3(msg, tm, 0, ("x", "y", "z"))
    vel = _field3(msg, tm, 3, ("vx", "vy", "vz"))
    acc = _field3(msg, tm, 6, ("afx", "afy", "afz"))
    used = [v for k, v in enumerate(pos + vel + acc) if not tm & (1 << k)]
    if any(not math.isfinite(v) for v in used):
        return Rejected("NaN/inf in a field the type_mask marks as used")
    if any(abs(v) > SETPOINT_LIMIT for v in used):
        return Rejected(f"setpoint value beyond {SETPOINT_LIMIT:g}")
    yaw_used = not tm & _P_YAW
    yaw_rate_used = not tm & _P_YAW_RATE
    if (yaw_used and not math.isfinite(msg.yaw)) or (yaw_rate_used and not math.isfinite(msg.yaw_rate)):
        return Rejected("NaN yaw / yaw_rate marked as used")
    if msg.coordinate_frame == MavFrame.BODY_NED:
        # velocity/acceleration in a frame rotated by the current heading (PX4)
        heading = ned.heading_ned_from_nwu(qm.yaw_of(q_nwu_flu)) if q_nwu_flu is not None else 0.0
        c, s = math.cos(heading), math.sin(heading)
        for vec in (vel, acc):
            if math.isfinite(vec[0]):
                vec[0], vec[1] = c * vec[0] - s * vec[1], s * vec[0] + c * vec[1]
    sp = TrajectorySetpoint(
        pos_nwu_m=ned.nwu_from_ned(pos),
        vel_nwu_m_s=ned.nwu_from_ned(vel),
        acc_nwu_m_s2=ned.nwu_from_ned(acc),
        yaw_rad=ned.heading_nwu_from_ned(msg.yaw) if yaw_used else NAN,
        yaw_rate_rad_s=ned.heading_nwu_from_ned(msg.yaw_rate) if yaw_rate_used else NAN,
    )
    if not sp.valid():
        return Rejected(f"type_mask {tm:#06x}: every axis needs a position, velocity or acceleration, x/y in pairs")
    return sp


def decode_attitude_target(msg: M.MAVLink_message, t_s: float,
                           prev_thrust_norm: float) -> tuple[OffboardSetpoint, str | None] | Rejected:
    """SET_ATTITUDE_TARGET -> (OffboardSetpoint 'attitude' or 'rates' in FLU/NWU, note or None).

    q is body FRD -> local NED; thrust is PX4's normalized collective thrust, clipped to 0..1 (the
    note says so); with the throttle bit set the previous attitude setpoint's thrust is kept
    (`prev_thrust_norm`). thrust_body (3-D thrust) is refused: PX4's multicopter takes normalized thrust.
    """
    tm = msg.type_mask
    use_att = not tm & _A_ATTITUDE
    use_thrust = not tm & _A_THROTTLE
    rate_used = [not tm & bit for bit in _A_RATES]
    if tm & _A_THRUST_BODY_SET:
        return Rejected(f"thrust_body (type_mask bit {int(_A.THRUST_BODY_SET)}) is not supported: send normalized thrust")
    q_nwu = None
    if use_att:
        q = [float(x) for x in msg.q]
        n = math.sqrt(sum(x * x for x in q)) if all(math.isfinite(x) for x in q) else NAN
        if not (math.isfinite(n) and abs(n - 1.0) < UNIT_QUATERNION_TOLERANCE):
            return Rejected(f"attitude quaternion {q} is not a unit quaternion")
        q_nwu = ned.q_nwu_flu_from_ned_frd([x / n for x in q])
    rates_frd = [float(msg.body_roll_rate), float(msg.body_pitch_rate), float(msg.body_yaw_rate)]
    if any(u and not math.isfinite(r) for u, r in zip(rate_used, rates_frd)):
        return Rejected("NaN body rate marked as used")
    rates_flu = ned.flu_from_frd([r if u else NAN for u, r in zip(rate_used, rates_frd)])
    if not use_att and not any(rate_used):
        return Rejected("type_mask ignores both attitude and body rates")
    thrust = prev_thrust_norm
    note = None
    if use_thrust:
        thrust = float(msg.thrust)
        if not math.isfinite(thrust):
            return Rejected("NaN thrust")
        if thrust < 0.0 or thrust > 1.0:
            note = f"thrust {thrust:g} outside 0..1: clipped"
            thrust = min(1.0, max(0.0, thrust))
    kind = "attitude" if use_att else "rates"
    return OffboardSetpoint(kind, t_s, q_wxyz=q_nwu, thrust_norm=thrust, body_rates_flu_rad_s=rates_flu), note
