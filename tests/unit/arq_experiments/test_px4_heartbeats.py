"""Finding PX4's HEARTBEATs in the telemetry bytes by frame headers alone (the PX4 lockstep world's mode view)."""
from pymavlink.dialects.v20 import common as M

from arq_experiments.px4_lockstep import heartbeats


def _mav(v1: bool = False, key: bytes | None = None):
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    if v1:
        mav.WIRE_PROTOCOL_VERSION = "1.0"
    if key is not None:
        mav.signing.secret_key = key
        mav.signing.sign_outgoing = True
        mav.signing.link_id = 1
        mav.signing.timestamp = 1
    return mav


def test_heartbeats_among_other_messages_v2_v1_signed_and_truncated():
    offboard = 6 << 16  # PX4 OFFBOARD: main 6
    land = (4 << 16) | (6 << 24)  # AUTO.LAND
    data = (M.MAVLink_attitude_message(1, 0.1, 0.2, 0.3, 0, 0, 0).pack(_mav())
            + M.MAVLink_heartbeat_message(2, 12, 129, offboard, 4, 3).pack(_mav())
            + M.MAVLink_heartbeat_message(2, 12, 129, land, 4, 3).pack(_mav(key=b"k" * 32))
            + M.MAVLink_heartbeat_message(2, 12, 1, 3 << 16, 3, 3).pack(_mav(v1=True))
            + M.MAVLink_heartbeat_message(0, 0, 0, 0, 0, 0).pack(_mav())  # payload truncated to 1 byte
            + M.MAVLink_local_position_ned_message(5, 1, 2, 3, 0, 0, 0).pack(_mav()))
    assert heartbeats(data) == [(1, 1, offboard, 129), (1, 1, land, 129), (1, 1, 3 << 16, 1), (1, 1, 0, 0)]
    assert heartbeats(b"\x00garbage" + data[:5]) == []  # junk and a cut frame: nothing, no exception
