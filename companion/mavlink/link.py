"""MAVLink transport to PX4 over pymavlink: connect by URL, wait for the autopilot, send, receive, log.

URLs (the `--mavlink` option):
  udpin://HOST:PORT        listen (PX4 SITL and `arq-sim serve` send to 127.0.0.1:14540)
  udp://HOST:PORT          same as udpin (MAVSDK's old spelling)
  udpout://HOST:PORT       send to HOST:PORT first
  tcp://HOST:PORT          TCP client
  serial:/dev/ttyS1:921600 serial port and baud (a TELEM port of the Pixhawk); serial:///dev/x:B too
Bad URLs, ports that cannot be opened and an autopilot that never answers raise UserError naming
the cause. The protocol logic (streams, commands, heartbeat) is in session.py; this module only
moves bytes and writes the .tlog. `cli_link_check` is `arq-companion link-check`, which also reads
the autopilot parameters that decide what happens when the companion stops (`param_warnings`).
"""
from __future__ import annotations

import logging
import os
import re
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING

from arq_contracts.errors import UserError

if TYPE_CHECKING:
    import argparse
    from pymavlink.dialects.v20 import common as mavlink2

log = logging.getLogger(__name__)
_HOSTPORT = re.compile(r"^\[?([A-Za-z0-9_.:-]*?)\]?:(\d{1,5})$")


@dataclass(frozen=True)
class LinkUrl:
    kind: str  # udpin | udpout | tcp | serial
    device: str  # pymavlink device string
    baud: int = 57600

    def __str__(self) -> str:
        return self.device


def parse_url(url: str, option: str = "--mavlink") -> LinkUrl:
    """Parse a MAVLink URL (see module docstring) or raise UserError naming `option`."""
    if not isinstance(url, str) or not url:
        raise UserError(f"{option}: empty URL")
    m = re.match(r"^(udpin|udpout|udp|tcp)://(.*)$", url)
    if m:
        scheme, rest = m.groups()
        hp = _HOSTPORT.match(rest)
        if not hp or not 0 <= int(hp.group(2)) <= 65535:
            raise UserError(f"{option}: expected {scheme}://HOST:PORT, got {url!r}")
        host = hp.group(1) or ("0.0.0.0" if scheme in ("udpin", "udp") else "127.0.0.1")
        kind = {"udp": "udpin"}.get(scheme, scheme)
        return LinkUrl(kind, f"{kind}:{host}:{int(hp.group(2))}")
    m = re.match(r"^serial:(?://)?(/[^:]+)(?::(\d+))?$", url)
    if m:
        baud = int(m.group(2) or 57600)
        if not 50 <= baud <= 12_000_000:
            raise UserError(f"{option}: serial baud rate {baud} is out of range")
        return LinkUrl("serial", m.group(1), baud)
    raise UserError(f"{option}: unsupported URL {url!r} (use udpin://HOST:PORT, udpout://HOST:PORT, "
                    "tcp://HOST:PORT or serial:/dev/ttyX:BAUD)")


def _select_mavlink2() -> None:
    """PX4 speaks MAVLink 2 (signing needs it). pymavlink's only switch is the MAVLINK20 environment
    variable, read when a dialect is selected; select the common dialect in v2 here, when a link is
    opened, instead of as a side effect of importing this module."""
    from pymavlink import mavutil

    if "MAVLINK20" not in os.environ or mavutil.current_dialect != "common" or mavutil.mavlink.WIRE_PROTOCOL_VERSION != "2.0":
        os.environ["MAVLINK20"] = "1"
        mavutil.set_dialect("common")


#: datagrams from other senders read and dropped per recv of one partner datagram: a stranger's flood
#: cannot stall the autopilot's telemetry behind it, nor make one recv endless
STRANGER_READS_MAX = 256


class UdpinPartner:
    """pymavlink's `udpin` link, held to one peer: the autopilot.

    pymavlink answers every address that ever sent it a datagram, for ever (its `clients` set), so any
    datagram, garbage included, from any local process makes the companion send its setpoints there
    too, and a sender spraying from many ports multiplies every send. Here, as PX4 does with its
    partner, the sender of the first autopilot HEARTBEAT becomes the partner (`latch`); from then on
    only the partner is answered and other senders' datagrams are read and dropped unparsed (counted,
    logged once per address). Before a partner exists pymavlink's behaviour is kept (answer every
    sender), as the autopilot's first packets must get through. Installed over the connection's
    `recv`, the hook pymavlink's own `recv_msg` reads datagrams through.
    """

    MAX_LOGGED = 16

    def __init__(self, conn) -> None:
        self.conn = conn
        self.partner: tuple[str, int] | None = None
        self.last_from: tuple[str, int] | None = None  # the sender of the datagram read last
        self.dropped = 0
        self._logged: set[tuple[str, int]] = set()
        conn.recv = self.recv

    def recv(self, n: int | None = None) -> bytes:
        import errno
        import socket

        from pymavlink.mavutil import UDP_MAX_PACKET_LEN

        for _ in range(STRANGER_READS_MAX + 1):
            try:
                data, addr = self.conn.port.recvfrom(UDP_MAX_PACKET_LEN)
            except socket.error as e:
                if e.errno in (errno.EAGAIN, errno.EWOULDBLOCK, errno.ECONNREFUSED):
                    return b""
                raise
            addr = addr[:2]
            if self.partner is None or addr == self.partner:
                self.last_from = addr
                if self.partner is None:  # pymavlink's own bookkeeping until the autopilot is known
                    self.conn.clients.add(addr)
                    self.conn.clients_last_alive[addr] = time.time()
                return data
            self.dropped += 1
            if addr not in self._logged and len(self._logged) < self.MAX_LOGGED:
                self._logged.add(addr)
                log.warning("mavlink: dropped a datagram from %s:%d, not the autopilot at %s:%d",
                            *addr, *self.partner)
        return b""

    def latch(self) -> None:
        """The sender of the datagram read last is the partner: answer only it from now on."""
        if self.partner is None and self.last_from is not None:
            self.partner = self.last_from
            self.conn.clients = {self.partner}
            self.conn.clients_last_alive = {self.partner: time.time()}


class MavlinkTransport:
    """A pymavlink connection plus the .tlog of both directions (a companion.transport.MavlinkPort)."""

    def __init__(self, url: str, source_system: int, source_component: int, tlog=None,
                 signing_key: bytes | None = None):
        from pymavlink import mavutil

        _select_mavlink2()
        self.url = parse_url(url)
        self.tlog = tlog
        try:
            if self.url.kind == "serial":
                if not os.path.exists(self.url.device):
                    raise UserError(f"--mavlink: serial port {self.url.device} does not exist")
                self.conn = mavutil.mavlink_connection(self.url.device, baud=self.url.baud, source_system=source_system,
                                                       source_component=source_component, autoreconnect=False)
            else:
                self.conn = mavutil.mavlink_connection(self.url.device, source_system=source_system,
                                                       source_component=source_component)
        except UserError:
            raise
        except Exception as exc:  # socket.gaierror, OSError (port in use, refused), SerialException
            raise UserError(f"--mavlink: cannot open {url}: {exc}") from None
        self.mav = self.conn.mav
        self.udp = UdpinPartner(self.conn) if self.url.kind == "udpin" else None
        if signing_key:
            self.conn.setup_signing(signing_key, sign_outgoing=True)

    def send(self, msg: mavlink2.MAVLink_message) -> None:
        try:
            self.mav.send(msg)
        except OSError:
            return  # udpin before the autopilot's first packet has no peer; tcp peer gone: link loss handles it
        if self.tlog is not None:
            self.tlog.write(time.time(), msg.get_msgbuf())

    def recv(self, max_msgs: int = 200) -> list:
        """Every message waiting now (non-blocking)."""
        from companion.mavlink.codec import is_autopilot_heartbeat

        out = []
        for _ in range(max_msgs):
            try:
                msg = self.conn.recv_msg()
            except (OSError, ConnectionError):
                break
            if msg is None:
                break
            if msg.get_type() == "BAD_DATA":
                continue
            if self.udp is not None and self.udp.partner is None and is_autopilot_heartbeat(msg):
                self.udp.latch()  # pymavlink has just parsed it: the datagram read last is its sender's
            if self.tlog is not None:
                self.tlog.write(time.time(), msg.get_msgbuf())
            out.append(msg)
        return out

    def wait_autopilot(self, timeout_s: float, target_system: int | None = None) -> mavlink2.MAVLink_message:
        """Block until an autopilot HEARTBEAT arrives (from target_system if given); UserError on timeout."""
        from companion.mavlink.codec import is_autopilot_heartbeat

        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for msg in self.recv():
                if is_autopilot_heartbeat(msg) and (target_system is None or msg.get_srcSystem() == target_system):
                    return msg
            time.sleep(0.01)
        raise UserError(f"--mavlink: no autopilot heartbeat on {self.url} within {timeout_s:g} s "
                        "(is PX4/arq-sim running and sending to this address?)")

    def close(self) -> None:
        try:
            self.conn.close()
        except Exception as exc:  # a socket or serial port already gone: nothing left to release
            log.debug("mavlink %s: close: %s", self.url, exc)

    def __enter__(self) -> "MavlinkTransport":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


# ---- arq-companion link-check --------------------------------------------------------------------
#: PX4 parameters that decide what the vehicle does when the companion stops (read by link-check).
#: COM_OBL_RC_ACT is PX4 main's offboard-loss action; COM_OBL_ACT the one of PX4 <= 1.13.
SAFETY_PARAMS = ("COM_OF_LOSS_T", "COM_OBL_RC_ACT", "COM_OBL_ACT", "COM_DISARM_LAND")
#: the longest COM_OF_LOSS_T link-check accepts [s]: PX4's default is 1 s, as the companion's own
#: link_loss_s; beyond 2 s a dead companion's last setpoint is flown for metres (2 m/s at the wall)
MAX_OF_LOSS_T_S = 2.0
_OBL_RC_ACT = {0: "Position", 1: "Altitude", 2: "Manual", 3: "Return", 4: "Land", 5: "Hold", 6: "Terminate",
               7: "Disarm"}
_OBL_ACT = {0: "Land", 1: "Hold", 2: "Return"}  # PX4 <= 1.13


def decode_param_value(msg: mavlink2.MAVLink_param_value_message) -> float:
    """PARAM_VALUE's value: PX4 sends integer parameters byte-wise in the float field
    (MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE), others (the emulator) as a C cast; a C-cast
    integer is integral, a byte-wise small one a denormal, so the two are told apart by the value."""
    import math
    import struct

    from pymavlink.dialects.v20 import common as M

    v = float(msg.param_value)
    ints = {M.MAV_PARAM_TYPE_INT32: "<i", M.MAV_PARAM_TYPE_UINT32: "<I", M.MAV_PARAM_TYPE_INT16: "<i",
            M.MAV_PARAM_TYPE_UINT16: "<I", M.MAV_PARAM_TYPE_INT8: "<i", M.MAV_PARAM_TYPE_UINT8: "<I"}
    fmt = ints.get(msg.param_type)
    if fmt is not None and math.isfinite(v) and v != round(v):
        return float(struct.unpack(fmt, struct.pack("<f", v))[0])
    return v


def param_warnings(params: dict[str, float | None]) -> list[str]:
    """Warnings about autopilot parameters that make a companion failure unsafe (None: not reported)."""
    import math

    out = []
    t = params.get("COM_OF_LOSS_T")
    if t is not None and not (math.isfinite(t) and t <= MAX_OF_LOSS_T_S):
        out.append(f"COM_OF_LOSS_T = {t:g} s: after the companion stops, PX4 flies its last setpoint this long "
                   f"before the offboard-loss failsafe (PX4's default 1 s; set <= {MAX_OF_LOSS_T_S:g} s)")
    act = params.get("COM_OBL_RC_ACT")
    if act is not None and act not in (4, 5):
        name = _OBL_RC_ACT.get(int(act), "unknown") if math.isfinite(act) else "unknown"
        out.append(f"COM_OBL_RC_ACT = {act:g} ({name}): offboard loss should give Land (4) or Hold (5)")
    old = params.get("COM_OBL_ACT")
    if act is None and old is not None and old not in (0, 1):
        name = _OBL_ACT.get(int(old), "unknown") if math.isfinite(old) else "unknown"
        out.append(f"COM_OBL_ACT = {old:g} ({name}): offboard loss should give Land (0) or Hold (1) "
                   "(PX4 <= 1.13; PX4 main names it COM_OBL_RC_ACT, 4 Land, 5 Hold)")
    if act is None and old is None and t is not None:
        out.append("neither COM_OBL_RC_ACT nor COM_OBL_ACT reported: the offboard-loss action is unknown")
    d = params.get("COM_DISARM_LAND")
    if d is not None and not (math.isfinite(d) and d > 0):
        out.append(f"COM_DISARM_LAND = {d:g}: PX4 does not disarm after landing (the companion then asks "
                   "for DISARM itself, on the ground only)")
    return out


def cli_link_check(args: argparse.Namespace) -> int:
    """Heartbeat, mode, armed state, health bits, measured stream rates and the autopilot's failsafe
    parameters; exit 0 if the link is usable (parameter warnings are printed, not an error)."""
    from arq_contracts.cli import print_json
    from companion.config import default_config
    from companion.mavlink import codec
    from companion.mavlink.session import OffboardSession

    if not args.timeout > 0:
        raise UserError(f"--timeout must be > 0, got {args.timeout}")
    cfg = default_config()
    tr = MavlinkTransport(args.mavlink, cfg.link.system_id, cfg.link.component_id)
    try:
        hb = tr.wait_autopilot(args.timeout)
        sess = OffboardSession(tr.mav, cfg)
        sess.ts, sess.tc = hb.get_srcSystem(), hb.get_srcComponent()
        for m in sess.stream_requests():
            tr.send(m)
        params: dict[str, float | None] = dict.fromkeys(SAFETY_PARAMS)
        counts: dict[str, int] = {}
        sys_status = None
        t0 = time.monotonic()
        window = min(2.0, args.timeout)
        t_ask = -1.0
        while time.monotonic() - t0 < window:
            now = time.monotonic()
            for m in sess.due(now):
                tr.send(m)
            if now - t_ask >= window / 3:  # asked up to three times (UDP may drop one)
                t_ask = now
                for name in (n for n, v in params.items() if v is None):
                    tr.send(tr.mav.param_request_read_encode(sess.ts, sess.tc, name.encode(), -1))
            for msg in tr.recv():
                if msg.get_srcSystem() != sess.ts:
                    continue
                counts[msg.get_type()] = counts.get(msg.get_type(), 0) + 1
                sess.receive(now, msg)
                if msg.get_type() == "SYS_STATUS":
                    sys_status = msg
                elif msg.get_type() == "PARAM_VALUE":
                    pid = msg.param_id if isinstance(msg.param_id, str) else msg.param_id.decode(errors="replace")
                    pid = pid.rstrip("\x00")
                    if pid in params:
                        params[pid] = decode_param_value(msg)
            time.sleep(0.005)
        rates = {k: round(counts.get(k, 0) / window, 1) for k in ("HEARTBEAT", *codec.STREAM_IDS, "SYS_STATUS")}
        st = sess.tel.status()
        health_ok = None
        if sys_status is not None:
            need = 0x1 | 0x2  # gyro, accel
            health_ok = bool((sys_status.onboard_control_sensors_health & need) == need)
        ok = all(rates[k] > 0 for k in codec.STREAM_IDS)
        warnings = param_warnings(params)
        report = {
            "url": args.mavlink,
            "autopilot": {"system_id": hb.get_srcSystem(), "component_id": hb.get_srcComponent(),
                          "type": int(hb.type), "autopilot": int(hb.autopilot),
                          "mode": st.mode if st else codec.mode_name(hb.custom_mode),
                          "armed": bool(st.armed) if st else False},
            "rates_hz": rates,
            "sensors_healthy": health_ok,
            "params": params,
            "param_warnings": warnings,
            "ok": ok,
        }
    finally:
        tr.close()
    if args.json:
        print_json(report)
    else:
        ap = report["autopilot"]
        print(f"autopilot {ap['system_id']}/{ap['component_id']} type {ap['type']} autopilot {ap['autopilot']}: "
              f"mode {ap['mode']}, {'armed' if ap['armed'] else 'disarmed'}")
        for k, v in rates.items():
            print(f"  {k:22s} {v:7.1f} Hz")
        print(f"  sensors healthy: {health_ok}")
        for name, v in params.items():
            print(f"  {name:22s} {'not reported' if v is None else format(v, 'g')}")
        for w in warnings:
            print(f"  warning: {w}")
        print("link OK" if ok else "link NOT OK: pose/attitude/IMU streams missing")
    return 0 if ok else 1
