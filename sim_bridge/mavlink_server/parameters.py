"""The emulated PX4's parameters: one table (name, MAVLink type, how to read and set it, PX4's
default and metadata bounds), and the PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET protocol.

Values live where the emulator uses them (the commander's config, the airframe, the attitude
controller); the table reads them from there, so what PARAM_VALUE reports is what the vehicle flies.
`default`, `px4_min` and `px4_max` are PX4 main's parameter metadata (etc/extras/parameters.json of
the SITL build in ../shared/px4-sitl); PX4 itself does not enforce the bounds on PARAM_SET, and the
emulator takes any finite value >= 0 for its settable ones.

Wire encoding: every value goes out as the float PARAM_VALUE.param_value; integers are C-cast
(float(3) = 3.0), not PX4's bytewise encoding (the int32's bytes in the float's place). `wire_value`
is the one place that changes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Callable

from pymavlink.dialects.v20 import common as mavlink2

from arq_contracts.px4 import ParamType

from ..autopilot import Autopilot
from .links import SYSTEM_ID

M = mavlink2
Log = Callable[[str], None]

#: SYS_AUTOSTART the emulator reports: PX4 SITL's first multicopter airframe (4001, gz_x500).
SYS_AUTOSTART_SITL_X500 = 4001
#: COM_OBL_RC_ACT (PX4 main): 4 Land, 5 Hold -- the choices the emulator flies (no RC: no Position mode).
_OBL_RC_ACT_OF = {"land": 4, "hold": 5}
_OBL_RC_ACTION_OF = {v: k for k, v in _OBL_RC_ACT_OF.items()}
#: COM_OBL_ACT (older PX4, kept for old ground stations): 0 land, 1 hold.
_OBL_ACT_OF = {"land": 0, "hold": 1}
_OBL_ACTION_OF = {0: "land", 1: "hold"}


@dataclass(frozen=True)
class ParamSpec:
    """One parameter. `write(ap, value)` applies a PARAM_SET and says whether it took the value;
    None means read-only (the vehicle's value is sent back unchanged)."""

    name: str
    type: ParamType
    read: Callable[[Autopilot], float]
    write: Callable[[Autopilot, float], bool] | None = None
    default: float | None = None  # PX4 main's default; None: not in PX4 main, or set by the airframe
    px4_min: float | None = None
    px4_max: float | None = None


def _commander(field: str) -> tuple[Callable[[Autopilot], float], Callable[[Autopilot, float], bool]]:
    """Read/write of a non-negative float in the commander's config (CommanderConfig.<field>)."""

    def read(ap: Autopilot) -> float:
        return getattr(ap.commander.cfg, field)

    def write(ap: Autopilot, value: float) -> bool:
        if not (math.isfinite(value) and value >= 0):
            return False
        cmdr = ap.commander
        cmdr.cfg = replace(cmdr.cfg, **{field: float(value)})
        return True

    return read, write


def _action_writer(table: dict[int, str]) -> Callable[[Autopilot, float], bool]:
    """PARAM_SET of an offboard-loss action parameter whose values `table` maps to actions."""

    def write(ap: Autopilot, value: float) -> bool:
        if value not in table:
            return False
        cmdr = ap.commander
        cmdr.cfg = replace(cmdr.cfg, offboard_loss_action=table[int(value)])
        return True

    return write


_write_obl_act = _action_writer(_OBL_ACTION_OF)


_R, _I = ParamType.REAL32, ParamType.INT32
#: The parameter table, in PARAM_VALUE index order.
PARAMS: tuple[ParamSpec, ...] = (
    ParamSpec("COM_OF_LOSS_T", _R, *_commander("offboard_loss_timeout_s"), default=1.0, px4_min=0.0, px4_max=60.0),
    ParamSpec("COM_OBL_ACT", _I, lambda ap: float(_OBL_ACT_OF[ap.commander.cfg.offboard_loss_action]), _write_obl_act),
    ParamSpec("COM_OBL_RC_ACT", _I, lambda ap: float(_OBL_RC_ACT_OF[ap.commander.cfg.offboard_loss_action]),
              _action_writer(_OBL_RC_ACTION_OF), px4_min=0.0, px4_max=7.0),
    ParamSpec("COM_FAIL_ACT_T", _R, *_commander("failsafe_hold_s"), default=5.0, px4_min=0.0, px4_max=25.0),
    ParamSpec("COM_DISARM_LAND", _R, *_commander("disarm_land_s"), default=2.0),
    ParamSpec("COM_DISARM_PRFLT", _R, *_commander("disarm_preflight_s"), default=10.0),
    ParamSpec("MIS_TAKEOFF_ALT", _R, *_commander("takeoff_alt_m"), default=2.5, px4_min=0.0),
    ParamSpec("MPC_LAND_SPEED", _R, *_commander("land_speed_m_s"), default=0.7, px4_min=0.6),
    ParamSpec("MPC_THR_HOVER", _R, lambda ap: ap.af.hover_thrust_norm, px4_min=0.1, px4_max=0.8),
    ParamSpec("MC_YAW_WEIGHT", _R, lambda ap: ap.att_ctl.yaw_weight, default=0.4, px4_min=0.0, px4_max=1.0),
    ParamSpec("MAV_SYS_ID", _I, lambda ap: float(SYSTEM_ID), default=1.0, px4_min=1.0, px4_max=250.0),
    ParamSpec("SYS_AUTOSTART", _I, lambda ap: float(SYS_AUTOSTART_SITL_X500), px4_min=0.0, px4_max=9999999.0),
)
INDEX: dict[str, int] = {p.name: i for i, p in enumerate(PARAMS)}


def wire_value(spec: ParamSpec, value: float) -> float:
    """PARAM_VALUE.param_value for a value of `spec` (C-cast for every type, see module docstring)."""
    return float(value)


def param_value(mav: M.MAVLink, ap: Autopilot, index: int) -> M.MAVLink_message:
    spec = PARAMS[index]
    return mav.param_value_encode(spec.name.encode(), wire_value(spec, spec.read(ap)), spec.type, len(PARAMS), index)


def _param_id(raw: str | bytes) -> str:
    pid = raw if isinstance(raw, str) else raw.decode(errors="replace")
    return pid.rstrip("\x00")


def request_list(mav: M.MAVLink, ap: Autopilot) -> list[M.MAVLink_message]:
    """PARAM_REQUEST_LIST: every parameter, in index order."""
    return [param_value(mav, ap, i) for i in range(len(PARAMS))]


def request_read(mav: M.MAVLink, ap: Autopilot, param_id: str | bytes, param_index: int) -> M.MAVLink_message | None:
    """PARAM_REQUEST_READ by index (if in range) or else by name; None if neither names a parameter."""
    if 0 <= param_index < len(PARAMS):
        return param_value(mav, ap, param_index)
    i = INDEX.get(_param_id(param_id))
    return None if i is None else param_value(mav, ap, i)


def set_param(mav: M.MAVLink, ap: Autopilot, param_id: str | bytes, value: float, log: Log) -> M.MAVLink_message | None:
    """PARAM_SET: apply what the table allows and answer with the value now in force (PX4 answers a
    refused set the same way); an unknown name gets no answer."""
    name = _param_id(param_id)
    i = INDEX.get(name)
    if i is None:
        log(f"PARAM_SET {name}: unknown parameter, ignored")
        return None
    spec = PARAMS[i]
    if spec.write is None or not spec.write(ap, value):
        log(f"PARAM_SET {name}={value}: read-only or invalid here, unchanged")
    return param_value(mav, ap, i)
