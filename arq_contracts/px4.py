"""PX4's MAVLink contract: mode encoding, type_mask bits, commands, results, the ids both sides use.

A table, not behaviour: the companion encodes with it what it asks of PX4, the emulated PX4 decodes
with it what it is asked; what each side *does* with the bits is its own code. Built from pymavlink's
enums (pymavlink.dialects.v20.common) wherever MAVLink defines the value, from PX4's
src/modules/commander/px4_custom_mode.h for the custom modes.

PX4 custom mode (HEARTBEAT.custom_mode, the DO_SET_MODE parameters): a union of a uint32 with
{uint16 reserved; uint8 main_mode; uint8 sub_mode}, so on the little-endian wire
custom_mode = main << 16 | sub << 24. Sub-modes exist only under AUTO (main 4).
"""
from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum, IntFlag, StrEnum

from pymavlink.dialects.v20 import common as mavlink2

M = mavlink2

#: PX4's own ids: system 1, the autopilot component.
PX4_SYSTEM_ID = 1
PX4_COMPONENT_ID = M.MAV_COMP_ID_AUTOPILOT1

#: MAV_CMD_COMPONENT_ARM_DISARM param2 that forces arming/disarming past PX4's checks (PX4 Commander).
FORCE_ARM_MAGIC = 21196


class MainMode(IntEnum):
    """PX4_CUSTOM_MAIN_MODE (px4_custom_mode.h)."""

    MANUAL = 1
    ALTCTL = 2
    POSCTL = 3
    AUTO = 4
    ACRO = 5
    OFFBOARD = 6
    STABILIZED = 7


class AutoSubMode(IntEnum):
    """PX4_CUSTOM_SUB_MODE_AUTO (px4_custom_mode.h); 0 under every main mode but AUTO."""

    NONE = 0
    READY = 1
    TAKEOFF = 2
    LOITER = 3  # shown as "Hold" by QGroundControl and MAVSDK
    MISSION = 4
    RTL = 5
    LAND = 6


@dataclass(frozen=True)
class CustomMode:
    """One PX4 custom mode as (main, sub) and its packed HEARTBEAT word."""

    main: MainMode
    sub: AutoSubMode = AutoSubMode.NONE

    @property
    def word(self) -> int:
        """HEARTBEAT.custom_mode: main << 16 | sub << 24."""
        return (int(self.main) << 16) | (int(self.sub) << 24)

    @staticmethod
    def unpack(word: int) -> tuple[int, int]:
        """(main, sub) bytes of a HEARTBEAT.custom_mode word (not checked against the enums)."""
        return (int(word) >> 16) & 0xFF, (int(word) >> 24) & 0xFF


class Px4Mode(StrEnum):
    """The PX4 flight modes by the names this project uses (HOLD is AUTO.LOITER).

    A StrEnum: Px4Mode.HOLD == "HOLD", so the names stay the plain strings the status types carry.
    """

    MANUAL = "MANUAL"
    ALTCTL = "ALTCTL"
    POSCTL = "POSCTL"
    ACRO = "ACRO"
    OFFBOARD = "OFFBOARD"
    STABILIZED = "STABILIZED"
    TAKEOFF = "TAKEOFF"
    HOLD = "HOLD"
    MISSION = "MISSION"
    RTL = "RTL"
    LAND = "LAND"

    @property
    def custom(self) -> CustomMode:
        return CUSTOM_MODES[self]


#: Each mode's (main, sub), from px4_custom_mode.h.
CUSTOM_MODES: dict[Px4Mode, CustomMode] = {
    Px4Mode.MANUAL: CustomMode(MainMode.MANUAL),
    Px4Mode.ALTCTL: CustomMode(MainMode.ALTCTL),
    Px4Mode.POSCTL: CustomMode(MainMode.POSCTL),
    Px4Mode.ACRO: CustomMode(MainMode.ACRO),
    Px4Mode.OFFBOARD: CustomMode(MainMode.OFFBOARD),
    Px4Mode.STABILIZED: CustomMode(MainMode.STABILIZED),
    Px4Mode.TAKEOFF: CustomMode(MainMode.AUTO, AutoSubMode.TAKEOFF),
    Px4Mode.HOLD: CustomMode(MainMode.AUTO, AutoSubMode.LOITER),
    Px4Mode.MISSION: CustomMode(MainMode.AUTO, AutoSubMode.MISSION),
    Px4Mode.RTL: CustomMode(MainMode.AUTO, AutoSubMode.RTL),
    Px4Mode.LAND: CustomMode(MainMode.AUTO, AutoSubMode.LAND),
}
_BY_MAIN_SUB: dict[tuple[int, int], Px4Mode] = {(int(c.main), int(c.sub)): m for m, c in CUSTOM_MODES.items()}


def mode_of(main: int, sub: int) -> Px4Mode | None:
    """The mode a (main, sub) pair names, None if none. The sub byte counts only under AUTO."""
    if main != MainMode.AUTO:
        sub = AutoSubMode.NONE
    return _BY_MAIN_SUB.get((int(main), int(sub)))


class MavCmd(IntEnum):
    """The MAV_CMD values the two sides exchange (pymavlink's common dialect)."""

    NAV_TAKEOFF = M.MAV_CMD_NAV_TAKEOFF
    NAV_LAND = M.MAV_CMD_NAV_LAND
    DO_SET_MODE = M.MAV_CMD_DO_SET_MODE
    COMPONENT_ARM_DISARM = M.MAV_CMD_COMPONENT_ARM_DISARM
    REQUEST_AUTOPILOT_CAPABILITIES = M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
    GET_MESSAGE_INTERVAL = M.MAV_CMD_GET_MESSAGE_INTERVAL
    SET_MESSAGE_INTERVAL = M.MAV_CMD_SET_MESSAGE_INTERVAL
    REQUEST_MESSAGE = M.MAV_CMD_REQUEST_MESSAGE
    NAV_RETURN_TO_LAUNCH = M.MAV_CMD_NAV_RETURN_TO_LAUNCH
    DO_REPOSITION = M.MAV_CMD_DO_REPOSITION
    DO_CHANGE_SPEED = M.MAV_CMD_DO_CHANGE_SPEED
    MISSION_START = M.MAV_CMD_MISSION_START


class MavResult(IntEnum):
    """MAV_RESULT, the COMMAND_ACK.result values."""

    ACCEPTED = M.MAV_RESULT_ACCEPTED
    TEMPORARILY_REJECTED = M.MAV_RESULT_TEMPORARILY_REJECTED
    DENIED = M.MAV_RESULT_DENIED
    UNSUPPORTED = M.MAV_RESULT_UNSUPPORTED
    FAILED = M.MAV_RESULT_FAILED
    IN_PROGRESS = M.MAV_RESULT_IN_PROGRESS
    CANCELLED = 6  # MAV_RESULT_CANCELLED: in common.xml, not in pymavlink 2.4.50's enum


class Severity(IntEnum):
    """MAV_SEVERITY of STATUSTEXT (PX4's mavlink_log levels)."""

    EMERGENCY = M.MAV_SEVERITY_EMERGENCY
    ALERT = M.MAV_SEVERITY_ALERT
    CRITICAL = M.MAV_SEVERITY_CRITICAL
    ERROR = M.MAV_SEVERITY_ERROR
    WARNING = M.MAV_SEVERITY_WARNING
    NOTICE = M.MAV_SEVERITY_NOTICE
    INFO = M.MAV_SEVERITY_INFO
    DEBUG = M.MAV_SEVERITY_DEBUG


class ModeFlag(IntFlag):
    """HEARTBEAT.base_mode bits (MAV_MODE_FLAG)."""

    CUSTOM_MODE_ENABLED = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    TEST_ENABLED = M.MAV_MODE_FLAG_TEST_ENABLED
    AUTO_ENABLED = M.MAV_MODE_FLAG_AUTO_ENABLED
    GUIDED_ENABLED = M.MAV_MODE_FLAG_GUIDED_ENABLED
    STABILIZE_ENABLED = M.MAV_MODE_FLAG_STABILIZE_ENABLED
    HIL_ENABLED = M.MAV_MODE_FLAG_HIL_ENABLED
    MANUAL_INPUT_ENABLED = M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
    SAFETY_ARMED = M.MAV_MODE_FLAG_SAFETY_ARMED


class PositionTargetIgnore(IntFlag):
    """SET_POSITION_TARGET_LOCAL_NED.type_mask (POSITION_TARGET_TYPEMASK): a set bit = field unused.

    Bit k (k = 0..8) covers field k of (x, y, z, vx, vy, vz, afx, afy, afz).
    """

    X = M.POSITION_TARGET_TYPEMASK_X_IGNORE
    Y = M.POSITION_TARGET_TYPEMASK_Y_IGNORE
    Z = M.POSITION_TARGET_TYPEMASK_Z_IGNORE
    VX = M.POSITION_TARGET_TYPEMASK_VX_IGNORE
    VY = M.POSITION_TARGET_TYPEMASK_VY_IGNORE
    VZ = M.POSITION_TARGET_TYPEMASK_VZ_IGNORE
    AX = M.POSITION_TARGET_TYPEMASK_AX_IGNORE
    AY = M.POSITION_TARGET_TYPEMASK_AY_IGNORE
    AZ = M.POSITION_TARGET_TYPEMASK_AZ_IGNORE
    FORCE_SET = M.POSITION_TARGET_TYPEMASK_FORCE_SET  # afx..afz are a force, not an acceleration
    YAW = M.POSITION_TARGET_TYPEMASK_YAW_IGNORE
    YAW_RATE = M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
    POSITION = X | Y | Z
    VELOCITY = VX | VY | VZ
    ACCELERATION = AX | AY | AZ


class AttitudeTargetIgnore(IntFlag):
    """SET_ATTITUDE_TARGET.type_mask (ATTITUDE_TARGET_TYPEMASK): a set bit = field unused,
    except THRUST_BODY_SET, which selects the thrust_body field instead of the normalized thrust."""

    ROLL_RATE = M.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
    PITCH_RATE = M.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE
    YAW_RATE = M.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE
    THRUST_BODY_SET = 32  # ATTITUDE_TARGET_TYPEMASK_THRUST_BODY_SET: in common.xml, not in pymavlink 2.4.50
    THROTTLE = M.ATTITUDE_TARGET_TYPEMASK_THROTTLE_IGNORE
    ATTITUDE = M.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE
    BODY_RATES = ROLL_RATE | PITCH_RATE | YAW_RATE


class MavFrame(IntEnum):
    """MAV_FRAME values of the setpoints and ODOMETRY."""

    LOCAL_NED = M.MAV_FRAME_LOCAL_NED
    BODY_NED = M.MAV_FRAME_BODY_NED
    BODY_FRD = M.MAV_FRAME_BODY_FRD


class ParamType(IntEnum):
    """MAV_PARAM_TYPE of the parameters PX4 has (it uses only these two)."""

    INT32 = M.MAV_PARAM_TYPE_INT32
    REAL32 = M.MAV_PARAM_TYPE_REAL32


class ParamError(IntEnum):
    """MAV_PARAM_ERROR of PARAM_ERROR (PX4 main's mavlink: common.xml newer than pymavlink 2.4.50's,
    which lacks the type errors)."""

    DOES_NOT_EXIST = M.MAV_PARAM_ERROR_DOES_NOT_EXIST
    READ_ONLY = M.MAV_PARAM_ERROR_READ_ONLY
    TYPE_UNSUPPORTED = 6
    TYPE_MISMATCH = 7
    READ_FAIL = 8
