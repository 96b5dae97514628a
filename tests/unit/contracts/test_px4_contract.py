"""arq_contracts.px4 against PX4's and MAVLink's documented numbers (px4_custom_mode.h, common.xml)."""
import struct

import pytest
from pymavlink.dialects.v20 import common as M

from arq_contracts.px4 import (CUSTOM_MODES, AttitudeTargetIgnore, AutoSubMode, CustomMode, MainMode, MavCmd,
                               MavResult, PositionTargetIgnore, Px4Mode, mode_of)

# px4_custom_mode.h: main modes MANUAL=1 ... OFFBOARD=6, STABILIZED=7; AUTO sub modes READY=1 ... LAND=6
HAND_MADE = {
    "MANUAL": (1, 0), "ALTCTL": (2, 0), "POSCTL": (3, 0), "ACRO": (5, 0), "OFFBOARD": (6, 0), "STABILIZED": (7, 0),
    "TAKEOFF": (4, 2), "HOLD": (4, 3), "MISSION": (4, 4), "RTL": (4, 5), "LAND": (4, 6),
}


@pytest.mark.parametrize("name,main_sub", sorted(HAND_MADE.items()))
def test_custom_mode_is_the_c_unions_bytes(name, main_sub):
    main, sub = main_sub
    c = Px4Mode(name).custom
    assert (c.main, c.sub) == (main, sub)
    # union px4_custom_mode { struct { uint16_t reserved; uint8_t main_mode; uint8_t sub_mode; }; uint32_t data; }
    (word,) = struct.unpack("<I", struct.pack("<HBB", 0, main, sub))
    assert c.word == word
    assert CustomMode.unpack(word) == (main, sub) and mode_of(main, sub) == name


def test_known_words_and_the_sub_mode_rule():
    assert Px4Mode.HOLD.custom.word == 0x03040000 and Px4Mode.OFFBOARD.custom.word == 0x00060000
    assert set(CUSTOM_MODES) == set(Px4Mode)
    assert mode_of(6, 9) == Px4Mode.OFFBOARD  # the sub byte counts only under AUTO
    assert mode_of(MainMode.AUTO, AutoSubMode.NONE) is None and mode_of(4, 7) is None and mode_of(9, 0) is None
    assert Px4Mode.HOLD == "HOLD" and f"{Px4Mode.LAND}" == "LAND"


def test_type_masks_are_mavlinks_and_mavsdks():
    P = PositionTargetIgnore
    # bit k ignores field k of SET_POSITION_TARGET_LOCAL_NED's x, y, z, vx, vy, vz, afx, afy, afz
    fields = [f for f in M.MAVLink_set_position_target_local_ned_message.fieldnames if f in
              ("x", "y", "z", "vx", "vy", "vz", "afx", "afy", "afz")]
    bits = [P.X, P.Y, P.Z, P.VX, P.VY, P.VZ, P.AX, P.AY, P.AZ]
    assert fields == ["x", "y", "z", "vx", "vy", "vz", "afx", "afy", "afz"] and bits == [1 << k for k in range(9)]
    # MAVSDK's masks (offboard_impl.cpp): position only, velocity only, position + velocity
    assert P.VELOCITY | P.ACCELERATION | P.YAW_RATE == 0x09F8
    assert P.POSITION | P.ACCELERATION | P.YAW_RATE == 0x09C7
    assert P.ACCELERATION | P.YAW_RATE == 0x09C0
    assert (P.FORCE_SET, P.YAW, P.YAW_RATE) == (512, 1024, 2048)
    A = AttitudeTargetIgnore
    assert (A.BODY_RATES, A.THRUST_BODY_SET, A.THROTTLE, A.ATTITUDE) == (7, 32, 64, 128)


def test_command_and_result_numbers_are_common_xmls():
    assert (MavCmd.NAV_TAKEOFF, MavCmd.NAV_LAND, MavCmd.DO_SET_MODE, MavCmd.COMPONENT_ARM_DISARM) == (22, 21, 176, 400)
    assert (MavCmd.SET_MESSAGE_INTERVAL, MavCmd.REQUEST_MESSAGE) == (511, 512)
    assert [r.name for r in MavResult] == ["ACCEPTED", "TEMPORARILY_REJECTED", "DENIED", "UNSUPPORTED", "FAILED",
                                           "IN_PROGRESS", "CANCELLED"]
    assert list(MavResult) == list(range(7))
