"""The emulated PX4's parameters: one table (name, MAVLink type, how to read and set it, PX4's
default and metadata bounds), and the PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET protocol.

Values live where the emulator uses them (the commander's config, the navigator's, the airframe, the
attitude controller); the table reads them from there, so what PARAM_VALUE reports is what the vehicle
flies. `default`, `px4_min` and `px4_max` are PX4 main's parameter metadata (etc/extras/parameters.json
of the SITL build in ../shared/px4-sitl); `default` is None where PX4 SITL's multicopter airframe
(rc.mc_defaults) overrides main's default, and the emulator then flies the SITL's value (NAV_ACC_RAD 2,
RTL_RETURN_ALT 30, RTL_DESCEND_ALT 10). PX4 itself does not enforce the bounds on PARAM_SET; the
emulator refuses values it cannot fly (negative times, ...) and answers with the value in force.

Wire encoding as PX4's (mavlink_parameters.cpp, PARAM_ENCODE_BYTEWISE in AUTOPILOT_VERSION): an
INT32's four bytes travel in PARAM_VALUE.param_value's place (memcpy), so MAVProxy, MAVSDK and QGC
read 1 as 1, and a PARAM_SET of an INT32 is decoded the same way. As PX4 main: PARAM_SET and
PARAM_REQUEST_READ must name system 1 (not broadcast); an unknown name or index, or a PARAM_SET of the
wrong type, is answered with PARAM_ERROR.
"""
from __future__ import annotations

import math
import struct
from dataclasses import dataclass, replace
from typing import Callable

from pymavlink.dialects.v20 import common as mavlink2

from arq_contracts.px4 import ParamError, ParamType

from ..autopilot import Autopilot
from .links import COMPONENT_ID, SYSTEM_ID, Link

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


def _navigator(field: str, lo: float = 0.0) -> tuple[Callable[[Autopilot], float], Callable[[Autopilot, float], bool]]:
    """Read/write of a float >= lo in the navigator's config (NavigatorConfig.<field>)."""

    def read(ap: Autopilot) -> float:
        return getattr(ap.navigator.cfg, field)

    def write(ap: Autopilot, value: float) -> bool:
        if not (math.isfinite(value) and value >= lo):
            return False
        nav = ap.navigator
        nav.cfg = replace(nav.cfg, **{field: float(value)})
        if field == "cruise_xy_m_s":
            nav.set_cruise_speed(value)
        return True

    return read, write


def _manual(field: str, scale: float = 1.0) -> tuple[Callable[[Autopilot], float], Callable[[Autopilot, float], bool]]:
    """Read/write of a float >= 0 in ManualConfig.<field> (PX4 unit = emulator unit / scale)."""

    def read(ap: Autopilot) -> float:
        return getattr(ap.cfg.manual, field) / scale

    def write(ap: Autopilot, value: float) -> bool:
        if not (math.isfinite(value) and value >= 0):
            return False
        ap.cfg = replace(ap.cfg, manual=replace(ap.cfg.manual, **{field: float(value) * scale}))
        return True

    return read, write


_R, _I = ParamType.REAL32, ParamType.INT32
_DEG = math.pi / 180.0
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
    # the navigator (missions, RTL, DO_REPOSITION) and the auto flight task
    ParamSpec("MPC_XY_CRUISE", _R, *_navigator("cruise_xy_m_s", 0.1), default=5.0, px4_min=3.0, px4_max=20.0),
    ParamSpec("MPC_XY_VEL_MAX", _R, lambda ap: ap.navigator.cfg.vel_max_xy_m_s, default=12.0, px4_min=0.0, px4_max=20.0),
    ParamSpec("MPC_ACC_HOR", _R, *_navigator("acc_xy_m_s2", 0.1), default=3.0, px4_min=2.0, px4_max=15.0),
    ParamSpec("MPC_Z_V_AUTO_UP", _R, *_navigator("vel_up_m_s", 0.1), default=3.0, px4_min=0.5, px4_max=8.0),
    ParamSpec("MPC_Z_V_AUTO_DN", _R, *_navigator("vel_down_m_s", 0.1), default=1.5, px4_min=0.5, px4_max=4.0),
    ParamSpec("MPC_ACC_UP_MAX", _R, *_navigator("acc_up_m_s2", 0.1), default=4.0, px4_min=2.0, px4_max=15.0),
    ParamSpec("MPC_ACC_DOWN_MAX", _R, *_navigator("acc_down_m_s2", 0.1), default=3.0, px4_min=2.0, px4_max=15.0),
    ParamSpec("MPC_TKO_SPEED", _R, *_navigator("takeoff_speed_m_s", 0.1), default=1.5, px4_min=1.0, px4_max=5.0),
    ParamSpec("MPC_LAND_ALT1", _R, *_navigator("land_alt1_m"), default=10.0, px4_min=0.0, px4_max=122.0),
    ParamSpec("MPC_LAND_ALT2", _R, *_navigator("land_alt2_m"), default=5.0, px4_min=0.0, px4_max=122.0),
    ParamSpec("NAV_ACC_RAD", _R, *_navigator("acceptance_radius_m", 0.05), px4_min=0.05, px4_max=200.0),
    ParamSpec("NAV_MC_ALT_RAD", _R, *_navigator("alt_acceptance_m", 0.05), default=0.8, px4_min=0.05, px4_max=200.0),
    ParamSpec("RTL_RETURN_ALT", _R, *_navigator("rtl_return_alt_m"), px4_min=0.0),
    ParamSpec("RTL_DESCEND_ALT", _R, *_navigator("rtl_descend_alt_m"), px4_min=0.0),
    ParamSpec("RTL_LAND_DELAY", _R, *_navigator("rtl_land_delay_s", -1.0), default=0.0, px4_min=-1.0),
    ParamSpec("RTL_MIN_DIST", _R, *_navigator("rtl_min_dist_m", 0.5), default=10.0, px4_min=0.5),
    ParamSpec("RTL_CONE_ANG", _I, *_navigator("rtl_cone_deg"), default=45.0, px4_min=0.0, px4_max=90.0),
    # POSCTL with MANUAL_CONTROL
    ParamSpec("MPC_VEL_MANUAL", _R, *_manual("vel_xy_m_s"), default=10.0, px4_min=3.0, px4_max=20.0),
    ParamSpec("MPC_Z_VEL_MAX_UP", _R, *_manual("vel_up_m_s"), default=3.0, px4_min=0.5, px4_max=8.0),
    ParamSpec("MPC_Z_VEL_MAX_DN", _R, *_manual("vel_down_m_s"), default=1.5, px4_min=0.5, px4_max=4.0),
    ParamSpec("MPC_MAN_Y_MAX", _R, *_manual("yaw_rate_rad_s", _DEG), default=150.0, px4_min=0.0, px4_max=400.0),
    ParamSpec("COM_RC_LOSS_T", _R, *_manual("loss_timeout_s"), default=0.5, px4_min=0.0, px4_max=35.0),
)
INDEX: dict[str, int] = {p.name: i for i, p in enumerate(PARAMS)}


def wire_value(spec: ParamSpec, value: float) -> float:
    """PARAM_VALUE.param_value for a value of `spec`: a float as it is, an INT32's bytes (PX4's memcpy)."""
    if spec.type == ParamType.INT32:
        return struct.unpack("<f", struct.pack("<i", int(round(value))))[0]
    return float(value)


def value_of_wire(spec: ParamSpec, wire: float) -> float:
    """The value a PARAM_SET's param_value carries for `spec` (the inverse of wire_value)."""
    if spec.type == ParamType.INT32:
        return float(struct.unpack("<i", struct.pack("<f", wire))[0])
    return float(wire)


def param_value(mav: M.MAVLink, ap: Autopilot, index: int) -> M.MAVLink_message:
    spec = PARAMS[index]
    return mav.param_value_encode(spec.name.encode(), wire_value(spec, spec.read(ap)), spec.type, len(PARAMS), index)


def param_error(mav: M.MAVLink, src: tuple[int, int], error: int, name: str = "", index: int = -1) -> M.MAVLink_message:
    """PARAM_ERROR (PX4 main): the name, or the index when the request gave one."""
    return mav.param_error_encode(src[0], src[1], name.encode()[:16], index, int(error))


def _param_id(raw: str | bytes) -> str:
    pid = raw if isinstance(raw, str) else raw.decode(errors="replace")
    return pid.rstrip("\x00")


def addressed(target_system: int, target_component: int) -> bool:
    """PX4's parameter rule: system 1 exactly (no broadcast), component 1 or 0 (MAV_COMP_ID_ALL)."""
    return target_system == SYSTEM_ID and target_component in (0, COMPONENT_ID)


def request_list(mav: M.MAVLink, ap: Autopilot) -> list[M.MAVLink_message]:
    """PARAM_REQUEST_LIST: every parameter, in index order."""
    return [param_value(mav, ap, i) for i in range(len(PARAMS))]


def request_read(mav: M.MAVLink, ap: Autopilot, param_id: str | bytes, param_index: int,
                 src: tuple[int, int] = (0, 0)) -> M.MAVLink_message:
    """PARAM_REQUEST_READ by index (>= 0) or else by name; PARAM_ERROR DOES_NOT_EXIST if neither names one."""
    if param_index >= 0:
        if param_index < len(PARAMS):
            return param_value(mav, ap, param_index)
        return param_error(mav, src, ParamError.DOES_NOT_EXIST, index=param_index)
    name = _param_id(param_id)
    i = INDEX.get(name)
    return param_value(mav, ap, i) if i is not None else param_error(mav, src, ParamError.DOES_NOT_EXIST, name)


def set_param(mav: M.MAVLink, ap: Autopilot, param_id: str | bytes, value: float, log: Log,
              param_type: int | None = None, src: tuple[int, int] = (0, 0)) -> M.MAVLink_message:
    """PARAM_SET: apply what the table allows and answer with the value now in force (PX4 answers a
    refused set the same way); an unknown name or a type that is not the parameter's gets PARAM_ERROR."""
    name = _param_id(param_id)
    i = INDEX.get(name)
    if i is None:
        log(f"PARAM_SET {name}: unknown parameter, ignored")
        return param_error(mav, src, ParamError.DOES_NOT_EXIST, name)
    spec = PARAMS[i]
    if param_type is not None and param_type not in (ParamType.INT32, ParamType.REAL32):
        return param_error(mav, src, ParamError.TYPE_UNSUPPORTED, name)
    if param_type is not None and param_type != spec.type:
        log(f"PARAM_SET {name}: type {param_type} is not the parameter's ({int(spec.type)}), ignored")
        return param_error(mav, src, ParamError.TYPE_MISMATCH, name)
    v = value_of_wire(spec, value)
    if spec.write is None or not spec.write(ap, v):
        log(f"PARAM_SET {name}={v:g}: read-only or invalid here, unchanged")
    return param_value(mav, ap, i)


class ParamProtocol:
    """PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET handlers `(t_s, link, msg, src)`."""

    def __init__(self, ap: Autopilot, log: Callable[[float, str, str], None]):
        self.ap = ap
        self._log = log

    def on_request_list(self, t_s: float, link: Link, msg: mavlink2.MAVLink_param_request_list_message,
                        src: tuple[int, int]) -> None:
        if addressed(msg.target_system, msg.target_component):
            for m in request_list(link.mav, self.ap):
                link.send(m)

    def on_request_read(self, t_s: float, link: Link, msg: mavlink2.MAVLink_param_request_read_message,
                        src: tuple[int, int]) -> None:
        if addressed(msg.target_system, msg.target_component):
            link.send(request_read(link.mav, self.ap, msg.param_id, msg.param_index, src))

    def on_set(self, t_s: float, link: Link, msg: mavlink2.MAVLink_param_set_message, src: tuple[int, int]) -> None:
        if addressed(msg.target_system, msg.target_component):
            link.send(set_param(link.mav, self.ap, msg.param_id, msg.param_value,
                                lambda text: self._log(t_s, link.id, text), msg.param_type, src))
