"""MAVLink URLs, opening errors, a heartbeat timeout, and the .tlog read back by pymavlink."""
import socket
import time

import pytest

from companion.cli import main
from arq_contracts.errors import UserError
from companion.logs import TlogWriter
from companion.mavlink.link import MavlinkTransport, parse_url


@pytest.mark.parametrize("url,device,baud", [
    ("udpin://0.0.0.0:14540", "udpin:0.0.0.0:14540", 57600),
    ("udp://:14540", "udpin:0.0.0.0:14540", 57600),
    ("udpout://127.0.0.1:14580", "udpout:127.0.0.1:14580", 57600),
    ("tcp://127.0.0.1:5760", "tcp:127.0.0.1:5760", 57600),
    ("serial:/dev/ttyS1:921600", "/dev/ttyS1", 921600),
    ("serial:///dev/ttyACM0:57600", "/dev/ttyACM0", 57600),
])
def test_parse_url(url, device, baud):
    u = parse_url(url)
    assert u.device == device and u.baud == baud


@pytest.mark.parametrize("url", ["", "http://x:1", "udpin://nohostport", "udpin://h:99999", "serial:ttyS1",
                                 "serial:/dev/ttyS1:0"])
def test_bad_urls_name_the_option(url):
    with pytest.raises(UserError, match="--mavlink"):
        parse_url(url)


def test_missing_serial_port():
    with pytest.raises(UserError, match="does not exist"):
        MavlinkTransport("serial:/dev/arq-no-such-port:921600", 1, 191)


def test_port_in_use_is_a_user_error():
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    try:
        with pytest.raises(UserError, match="cannot open"):
            MavlinkTransport(f"udpin://127.0.0.1:{port}", 1, 191)
    finally:
        s.close()


def test_autopilot_never_answers_times_out_with_one_line(capsys):
    rc = main(["link-check", "--mavlink", "udpin://127.0.0.1:0", "--timeout", "0.3"])
    err = capsys.readouterr().err
    assert rc == 2 and "no autopilot heartbeat" in err and err.count("\n") == 1


def test_tlog_is_readable_by_pymavlink(tmp_path):
    from pymavlink import mavutil

    path = tmp_path / "x.tlog"
    log = TlogWriter(path)
    tr = MavlinkTransport("udpout://127.0.0.1:9", 1, 191, tlog=log)  # discard port: nothing listens
    for _ in range(3):
        tr.send(tr.mav.heartbeat_encode(18, 8, 0, 0, 4))
    tr.close()
    log.close()
    mlog = mavutil.mavlink_connection(str(path))
    types = []
    while (m := mlog.recv_match()) is not None:
        types.append(m.get_type())
        assert abs(m._timestamp - time.time()) < 60
    assert types == ["HEARTBEAT"] * 3


def test_signed_messages_are_accepted_only_with_the_same_key():
    from pymavlink import mavutil

    key = bytes(range(32))
    rx_port = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx_port.bind(("127.0.0.1", 0))
    port = rx_port.getsockname()[1]
    rx_port.close()
    good = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=1, source_component=1)
    good.setup_signing(key, sign_outgoing=False, allow_unsigned_callback=lambda *a: False)
    tx = MavlinkTransport(f"udpout://127.0.0.1:{port}", 1, 191, signing_key=key)
    try:
        got = None
        deadline = time.monotonic() + 3.0
        while got is None and time.monotonic() < deadline:
            tx.send(tx.mav.heartbeat_encode(18, 8, 0, 0, 4))
            got = good.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)
        assert got is not None and got.get_signed()
    finally:
        tx.close()
        good.close()
    # a receiver with another key rejects the same packets
    other = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=1, source_component=1)
    other.setup_signing(bytes(32), sign_outgoing=False, allow_unsigned_callback=lambda *a: False)
    tx = MavlinkTransport(f"udpout://127.0.0.1:{port}", 1, 191, signing_key=key)
    try:
        for _ in range(5):
            tx.send(tx.mav.heartbeat_encode(18, 8, 0, 0, 4))
            assert other.recv_match(type="HEARTBEAT", blocking=True, timeout=0.1) is None
    finally:
        tx.close()
        other.close()


def test_param_warnings_name_the_unsafe_autopilot_parameters():
    from companion.mavlink.link import param_warnings

    safe = {"COM_OF_LOSS_T": 1.0, "COM_OBL_RC_ACT": 4.0, "COM_OBL_ACT": None, "COM_DISARM_LAND": 2.0}
    assert param_warnings(safe) == []
    assert param_warnings({**safe, "COM_OBL_RC_ACT": 5.0}) == []
    w = param_warnings({**safe, "COM_OF_LOSS_T": 1e38})
    assert len(w) == 1 and w[0].startswith("COM_OF_LOSS_T = 1e+38 s")
    w = param_warnings({**safe, "COM_OBL_RC_ACT": 3.0})
    assert len(w) == 1 and "(Return)" in w[0] and "Land (4) or Hold (5)" in w[0]
    assert "(Terminate)" in param_warnings({**safe, "COM_OBL_RC_ACT": 6.0})[0]
    # PX4 <= 1.13: COM_OBL_ACT 0 Land, 1 Hold, 2 Return
    old = {"COM_OF_LOSS_T": 1.0, "COM_OBL_RC_ACT": None, "COM_OBL_ACT": 1.0, "COM_DISARM_LAND": 2.0}
    assert param_warnings(old) == [] and "(Return)" in param_warnings({**old, "COM_OBL_ACT": 2.0})[0]
    assert "unknown" in param_warnings({**old, "COM_OBL_ACT": None})[0]
    assert "does not disarm" in param_warnings({**safe, "COM_DISARM_LAND": -1.0})[0]
    assert param_warnings(dict.fromkeys(safe)) == []  # nothing reported: nothing to say


def test_integer_parameters_decode_from_px4_bytewise_and_from_a_c_cast():
    import struct

    from pymavlink.dialects.v20 import common as M

    from companion.mavlink.link import decode_param_value

    mav = M.MAVLink(None)
    bytewise = struct.unpack("<f", struct.pack("<i", 4))[0]  # what PX4 puts in the float field for int 4
    assert decode_param_value(mav.param_value_encode(b"COM_OBL_RC_ACT", bytewise, M.MAV_PARAM_TYPE_INT32, 1, 0)) == 4.0
    assert decode_param_value(mav.param_value_encode(b"COM_OBL_ACT", 1.0, M.MAV_PARAM_TYPE_INT32, 1, 0)) == 1.0
    assert decode_param_value(mav.param_value_encode(b"COM_OF_LOSS_T", 0.5, M.MAV_PARAM_TYPE_REAL32, 1, 0)) == 0.5


def test_udpin_answers_only_the_autopilot_once_it_spoke():
    # pymavlink's udpin answers every address that ever sent a datagram, for ever: a stranger's garbage
    # made the companion send its setpoints there too. Once the autopilot's HEARTBEAT arrived, only the
    # autopilot is answered, and a stranger's flood neither reaches the partner's place nor stalls its telemetry.
    from pymavlink.dialects.v20 import common as M

    tr = MavlinkTransport("udpin://127.0.0.1:0", 1, 191)
    here = tr.conn.port.getsockname()
    px4 = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    stranger = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for s in (px4, stranger):
        s.bind(("127.0.0.1", 0))
        s.settimeout(0.2)
    px4_mav = M.MAVLink(None, 1, 1)
    hb = px4_mav.heartbeat_encode(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_PX4, 0, 0, M.MAV_STATE_STANDBY).pack(px4_mav)
    gcs_mav = M.MAVLink(None, 255, 190)
    try:
        stranger.sendto(b"\xfd\x09garbage", here)  # before the autopilot: pymavlink's behaviour (answered)
        for _ in range(3):  # PX4 sends one a second; the parser may spend the first resynchronizing after the garbage
            px4.sendto(hb, here)
        assert tr.wait_autopilot(2.0).get_srcSystem() == 1
        assert tr.udp.partner == px4.getsockname()
        for _ in range(60):  # garbage and valid messages from a stranger (what fits the kernel's buffer), then the autopilot
            stranger.sendto(b"\x00" * 20, here)
            stranger.sendto(gcs_mav.heartbeat_encode(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0).pack(gcs_mav), here)
        px4.sendto(px4_mav.attitude_encode(5, 0.1, 0.2, 0.3, 0, 0, 0).pack(px4_mav), here)
        got = []
        deadline = time.monotonic() + 2.0
        while not got and time.monotonic() < deadline:
            got = [m for m in tr.recv() if m.get_type() == "ATTITUDE"]
        assert got and got[0].roll == pytest.approx(0.1)
        assert tr.udp.dropped == 120
        while True:  # what the stranger got before the latch
            try:
                stranger.recv(2048)
            except socket.timeout:
                break
        tr.send(tr.mav.heartbeat_encode(M.MAV_TYPE_ONBOARD_CONTROLLER, M.MAV_AUTOPILOT_INVALID, 0, 0, 4))
        assert px4.recv(2048)  # the autopilot gets it
        with pytest.raises(socket.timeout):
            stranger.recv(2048)  # the stranger does not
    finally:
        tr.close()
        px4.close()
        stranger.close()
