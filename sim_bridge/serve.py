"""`arq-sim serve`: the World in real time, PX4's MAVLink on UDP, the Nano's bytes on a pty.

The imperative shell around sim_bridge.world.World (all protocol logic lives in the socket-free
Px4Endpoint). Like PX4 SITL, each link binds a local UDP port (default 14580 for the companion,
18570 for the ground station) and sends to the configured remote address (default 14540 / 14550)
until a client speaks: then it answers the sender of the first valid MAVLink message (its partner;
PartnerLatch says who may change it), never the sender of garbage.

Pacing: the sim clock follows time.monotonic(); physics steps are run as their wall time comes
(catching up if the process was late), UDP input is read between steps and handled at the current
sim time. `pacing_stats` records how far behind wall time each step ran (benchmarks/serve_timing.py).
"""
from __future__ import annotations

import argparse
import csv
import math
import logging
import os
import select
import socket
import time
from dataclasses import dataclass, field
from urllib.parse import urlparse

from arq_contracts.cli_checks import parse_toml_bytes, read_regular_file
from arq_contracts.errors import UserError

from .world import TRUTH_COLUMNS, World, WorldConfig

log = logging.getLogger(__name__)

TRUTH_LOG_HZ = 100.0
_WALL_KEYS = {"normal_nwu", "offset_m", "k_c_N_m", "c_a", "mu", "exponent", "name"}


def parse_udp_url(url: str, what: str, allow_port_0: bool = False) -> tuple[str, int]:
    """'udp://host:port' (also udpout:// / udpin://) -> (host, port). UserError naming `what` otherwise.

    Port 0 ("any free port") only where we bind (allow_port_0); nothing can be sent to port 0.
    """
    u = urlparse(url)
    try:
        port = u.port
    except ValueError:  # urllib: "Port out of range 0-65535" or not a number
        raise UserError(f"{what}: the port must be a number in [{0 if allow_port_0 else 1}, 65535], got {url!r}")
    if u.scheme not in ("udp", "udpout", "udpin") or not u.hostname or port is None:
        raise UserError(f"{what} must look like udp://HOST:PORT, got {url!r}")
    if port == 0 and not allow_port_0:
        raise UserError(f"{what}: the port must be a number in [1, 65535], got {url!r}")
    try:
        host = socket.gethostbyname(u.hostname)
    except (OSError, UnicodeError) as exc:
        raise UserError(f"{what}: cannot resolve host {u.hostname!r} ({exc})")
    return host, int(port)


def load_walls(path: str):
    """Walls from a TOML file: optional `floor = true|false` and [[wall]] tables (docs/mavlink.md)."""
    from .dynamics import Wall, floor

    what = f"--walls file {path!r}"
    try:
        doc = parse_toml_bytes(read_regular_file(path, what), what)
    except FileNotFoundError:
        raise UserError(f"{what} not found")
    except OSError as exc:
        raise UserError(f"{what}: {exc.strerror or exc}")
    unknown = set(doc) - {"floor", "wall"}
    if unknown:
        raise UserError(f"--walls file {path!r}: unknown key(s) {sorted(unknown)} (expected 'floor', [[wall]])")
    walls = []
    if doc.get("floor", True) is True:
        walls.append(floor())
    elif doc.get("floor") is not False:
        raise UserError(f"--walls file {path!r}: 'floor' must be true or false")
    entries = doc.get("wall", [])
    if not isinstance(entries, list):
        raise UserError(f"--walls file {path!r}: 'wall' must be an array of tables ([[wall]])")
    for i, w in enumerate(entries):
        if not isinstance(w, dict):
            raise UserError(f"--walls file {path!r}: wall[{i}] must be a table ([[wall]]), got {w!r}")
        bad = set(w) - _WALL_KEYS
        if bad:
            raise UserError(f"--walls file {path!r}: wall[{i}] has unknown key(s) {sorted(bad)}")
        for key in ("normal_nwu", "offset_m"):
            if key not in w:
                raise UserError(f"--walls file {path!r}: wall[{i}] needs '{key}'")
        kw = dict(w)
        kw.setdefault("name", f"wall{i}")
        try:
            kw["normal_nwu"] = tuple(float(x) for x in kw["normal_nwu"])
            walls.append(Wall(**kw))
        except UserError as exc:
            raise UserError(f"--walls file {path!r}: wall[{i}]: {exc}")
        except (TypeError, ValueError) as exc:
            raise UserError(f"--walls file {path!r}: wall[{i}]: {exc}")
    return walls


def load_signing_key(path: str) -> bytes:
    try:
        raw = read_regular_file(path, f"--signing-key {path!r}", max_bytes=4096)
    except OSError as exc:
        raise UserError(f"--signing-key {path!r}: {exc.strerror or exc}")
    if len(raw) == 32:
        return raw
    text = raw.strip()
    try:
        key = bytes.fromhex(text.decode("ascii"))
    except (ValueError, UnicodeDecodeError):
        key = b""
    if len(key) != 32:
        raise UserError(f"--signing-key {path!r} must hold 32 raw bytes or 64 hex characters")
    return key


@dataclass
class PacingStats:
    """Lag of each physics step behind wall time [s] and how many steps ran."""

    lags_s: list[float] = field(default_factory=list)
    steps: int = 0
    max_lag_s: float = 0.0
    rx_datagrams: int = 0
    busy_s: float = 0.0  # wall time spent computing steps (World.step + I/O around it)
    wall_s: float = 0.0

    def percentiles_ms(self, qs=(50, 90, 99, 99.9)) -> dict[float, float]:
        lags = sorted(self.lags_s)
        if not lags:
            return {q: 0.0 for q in qs}
        return {q: lags[min(len(lags) - 1, int(q / 100.0 * (len(lags) - 1)))] * 1e3 for q in qs}

    def summary(self) -> str:
        """One line: steps, how late steps ran behind the wall clock (percentiles, max)."""
        p = self.percentiles_ms()
        late = sum(1 for x in self.lags_s if x > 0.002)
        return (f"{self.steps} steps, lag behind wall clock p50 {p[50]:.2f} p90 {p[90]:.2f} p99 {p[99]:.2f} "
                f"p99.9 {p[99.9]:.2f} max {self.max_lag_s * 1e3:.2f} ms, {late} steps > 2 ms late, "
                f"{self.rx_datagrams} datagrams in, busy {100 * self.busy_s / max(self.wall_s, 1e-9):.0f} % of wall time "
                f"({1e6 * self.busy_s / max(self.steps, 1):.0f} us per step)")

    def record(self, lag_s: float) -> None:
        self.steps += 1
        if lag_s > self.max_lag_s:
            self.max_lag_s = lag_s
        if len(self.lags_s) < 2_000_000:
            self.lags_s.append(lag_s)


#: A latched partner silent this long [s] may be replaced by the next valid (with signing:
#: authenticated) sender. PX4's mavlink_receiver keeps its first UDP partner for good (a client
#: restarted on a new port is locked out until PX4 restarts), and the emulator does what PX4 does:
#: infinite by default; a finite value is for tests of the mechanism only.
PARTNER_TIMEOUT_S = math.inf
#: Strangers remembered per link (for their counts and the one log line each); a flood of spoofed
#: source ports cannot grow memory past this.
MAX_STRANGERS = 256

Addr = tuple[str, int]


def _udp(addr: Addr) -> str:
    return f"udp://{addr[0]}:{addr[1]}"


@dataclass
class PartnerLatch:
    """Who a link answers (socket-free, clock passed in: the policy of UdpLink, unit-testable).

    Before any client spoke, replies go to the configured remote (PX4 SITL's -o port). The sender of
    the first datagram holding a valid MAVLink message (with signing: an authenticated one, since the
    endpoint drops the others) becomes the partner; a datagram without one (garbage, truncated,
    unsigned) never re-targets the link. A valid message from another address (a stranger) is handled
    without signing, as PX4 handles it, and logged; with signing, strangers' datagrams are dropped
    unread. A stranger becomes the partner only once the partner was silent for `timeout_s` (never, by
    default, as in PX4).
    """

    remote: Addr
    signing: bool = False
    timeout_s: float = PARTNER_TIMEOUT_S
    partner: Addr | None = None
    partner_seen_s: float = -math.inf
    strangers: dict[Addr, int] = field(default_factory=dict)  # address -> datagrams handled or dropped
    strangers_dropped: int = 0
    strangers_untracked: int = 0  # datagrams from strangers beyond MAX_STRANGERS

    def _open(self, now_s: float) -> bool:
        """No partner yet, or the partner went silent: the next valid sender may latch."""
        return self.partner is None or now_s - self.partner_seen_s > self.timeout_s

    def admit(self, addr: Addr, now_s: float) -> bool:
        """Hand this datagram to the MAVLink endpoint? (False: a stranger on a signed link, dropped.)"""
        if addr == self.partner or self._open(now_s) or not self.signing:
            return True
        self.strangers_dropped += 1
        return False

    def _new_stranger(self, addr: Addr) -> bool:
        if addr in self.strangers:
            self.strangers[addr] += 1
            return False
        if len(self.strangers) < MAX_STRANGERS:
            self.strangers[addr] = 1
            return True
        self.strangers_untracked += 1
        return self.strangers_untracked == 1  # beyond the bound, one more line and then silence

    def dropped_note(self, addr: Addr) -> str | None:
        """A log line the first time a stranger's datagram is dropped (signed link)."""
        if self._new_stranger(addr):
            return f"dropped datagrams from {_udp(addr)}, not the partner {_udp(self.partner)} (signing on)"
        return None

    def handled(self, addr: Addr, n_valid: int, now_s: float) -> str | None:
        """Record that a datagram from `addr` held `n_valid` valid messages; a log line on a change."""
        if n_valid <= 0:
            return None
        if addr == self.partner:
            self.partner_seen_s = now_s
            return None
        if self._open(now_s):
            old, silent_s = self.partner, now_s - self.partner_seen_s
            self.partner, self.remote, self.partner_seen_s = addr, addr, now_s
            self.strangers.pop(addr, None)
            if old is None:
                return f"partner {_udp(addr)}"
            return f"partner {_udp(addr)} (replaces {_udp(old)}, silent for {silent_s:.1f} s)"
        if self._new_stranger(addr):
            return (f"valid MAVLink from {_udp(addr)}, not the partner {_udp(self.partner)}: handled, "
                    "replies still go to the partner")
        return None


class UdpLink:
    """One PX4-style UDP link: a bound socket whose replies go where its PartnerLatch says."""

    def __init__(self, link_id: str, bind: Addr, remote: Addr, what: str, signing: bool = False):
        self.id = link_id
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind(bind)
        except OSError as exc:
            self.sock.close()
            raise UserError(f"{what} {bind[0]}:{bind[1]}: cannot bind ({exc.strerror or exc}); port in use?")
        self.sock.setblocking(False)
        self.latch = PartnerLatch(remote, signing=signing)
        self.local = self.sock.getsockname()

    @property
    def remote(self) -> Addr:
        return self.latch.remote

    def send(self, data: bytes) -> None:
        try:
            self.sock.sendto(data, self.latch.remote)
        except OSError:
            pass  # nobody listening (ICMP port unreachable) or buffer full: PX4 drops too

    def recv_all(self) -> list[tuple[bytes, Addr]]:
        """Every datagram waiting, with its sender. Reading never re-targets the link (see PartnerLatch)."""
        out = []
        while True:
            try:
                data, addr = self.sock.recvfrom(65535)
            except (BlockingIOError, InterruptedError):
                return out
            except OSError:  # e.g. ECONNREFUSED surfaced from an earlier send
                continue
            out.append((data, addr[:2]))

    def close(self) -> None:
        self.sock.close()


class Server:
    """The running emulator. `run(duration_s)` paces World steps to the wall clock."""

    def __init__(self, world: World, links: dict[str, UdpLink], hall_port=None, truth_log_path: str | None = None,
                 clock=time.monotonic):
        self.world = world
        self.links = links
        self.hall_port = hall_port
        self.clock = clock
        self.stats = PacingStats()
        self._log_seen = 0
        self._ev_seen = 0
        self._truth_file = None
        self._truth_writer = None
        self._truth_every = max(1, round(world.cfg.physics_hz / TRUTH_LOG_HZ))
        if truth_log_path:
            try:
                self._truth_file = open(truth_log_path, "w", newline="")
            except OSError as exc:
                raise UserError(f"--truth-log {truth_log_path!r}: {exc.strerror or exc}")
            self._truth_writer = csv.writer(self._truth_file)
            self._truth_writer.writerow(TRUTH_COLUMNS)
        self._stop = False

    def stop(self) -> None:
        self._stop = True

    def _pump_in(self) -> None:
        now_s = self.clock()
        for lid, link in self.links.items():
            for data, addr in link.recv_all():
                self.stats.rx_datagrams += 1
                if not link.latch.admit(addr, now_s):
                    self._note(lid, link.latch.dropped_note(addr))
                    continue
                n_valid = self.world.mavlink_in(data, lid)
                self._note(lid, link.latch.handled(addr, n_valid, now_s))

    def _note(self, link_id: str, text: str | None) -> None:
        if text:
            log.info("[%9.3f] mavlink/%s: %s", self.world.t_s, link_id, text)

    def _pump_out(self) -> None:
        for lid, link in self.links.items():
            data = self.world.take_mavlink(lid)
            if data:
                link.send(data)
        if self.hall_port is not None:
            hb = self.world.take_hall()
            if hb:
                self.hall_port.write(hb)

    def _print_logs(self) -> None:
        """The endpoint's and the emulated PX4's new log lines as log records (PX4 warnings as warnings)."""
        elog = self.world.endpoint.log
        if self._log_seen > len(elog):
            self._log_seen = 0
        for e in elog[self._log_seen:]:
            log.info("[%9.3f] mavlink/%s: %s", e.t_s, e.link_id, e.text)
        self._log_seen = len(elog)
        evs = self.world.autopilot.commander.events
        if self._ev_seen > len(evs):
            self._ev_seen = 0
        for e in evs[self._ev_seen:]:
            log.log(logging.WARNING if e.severity <= 4 else logging.INFO, "[%9.3f] px4: %s", e.t_s, e.text)
        self._ev_seen = len(evs)

    def run(self, duration_s: float | None = None) -> None:
        w = self.world
        dt = w.dt_s
        t0 = self.clock() - w.t_s
        socks = [l.sock for l in self.links.values()]
        last_print = 0.0
        # try/finally: SIGINT (KeyboardInterrupt) must not lose the last log lines or the stats
        try:
            while not self._stop and (duration_s is None or w.t_s < duration_s - 1e-9):
                now = self.clock() - t0
                next_step = w.t_s + dt  # wall time at which the state at w.t_s + dt is due
                if now < next_step:
                    # wait for input or the next step, whichever comes first
                    r, _, _ = select.select(socks, [], [], max(0.0, next_step - now))
                    if r:
                        self._pump_in()
                    continue
                # run every step whose time has come (catch up), reading input in between
                n = 0
                while w.t_s + dt <= (self.clock() - t0) + 1e-9 and n < 50:
                    c0 = self.clock()
                    self._pump_in()
                    w.step()
                    c1 = self.clock()
                    self.stats.record(c1 - t0 - w.t_s)
                    if self._truth_writer is not None and w.k % self._truth_every == 0:
                        self._truth_writer.writerow([f"{v:.6g}" for v in w.truth_row()])
                    self._pump_out()
                    self.stats.busy_s += self.clock() - c0
                    n += 1
                    if duration_s is not None and w.t_s >= duration_s - 1e-9:
                        break
                if now - last_print > 0.2:
                    self._print_logs()
                    last_print = now
        finally:
            self.stats.wall_s = self.clock() - t0
            self._print_logs()

    def close(self) -> None:
        for link in self.links.values():
            link.close()
        if self.hall_port is not None:
            self.hall_port.close()
        if self._truth_file is not None:
            self._truth_file.close()


def build_server(args: argparse.Namespace) -> Server:
    """Validate the arguments, open sockets and the pty. UserError (one line) on bad input."""
    from .world_option import resolve_world

    walls = resolve_world(args.world, args.walls, args.wall_x)
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise UserError(f"--duration must be a number > 0, got {args.duration!r}")
    key = load_signing_key(args.signing_key) if args.signing_key else None
    comp_remote = parse_udp_url(args.mavlink, "--mavlink")
    comp_bind = parse_udp_url(args.mavlink_bind, "--mavlink-bind", allow_port_0=True)
    gcs = None if str(args.gcs).lower() == "none" else (parse_udp_url(args.gcs_bind, "--gcs-bind", allow_port_0=True),
                                                        parse_udp_url(args.gcs, "--gcs"))
    if args.hall_link and args.robot == "arq":
        parent = os.path.dirname(os.path.abspath(args.hall_link))
        if not os.path.isdir(parent):
            raise UserError(f"--hall-link {args.hall_link!r}: directory {parent!r} does not exist")
        if os.path.exists(args.hall_link) and not os.path.islink(args.hall_link):
            raise UserError(f"--hall-link {args.hall_link!r} exists and is not a symlink")
    link_profiles = {"companion": "onboard"}
    if gcs is not None:
        link_profiles["gcs"] = "normal"
    # real time has CPU to spare: hand Hall frames to the pty every 2 ms even while the arms are still
    world = World(WorldConfig(robot=args.robot, walls=tuple(walls), seed=args.seed, links=link_profiles, signing_key=key,
                              hall_idle_s=0.002))
    if key is not None:
        # signing timestamps count 10 us since 2015-01-01 UTC, as PX4's do: pymavlink (and PX4) drop a
        # new stream more than 60 s older than their own clock, so the emulator must not start at 1
        ts0 = int((time.time() - 1420070400) * 100_000)
        for lk in world.endpoint.links.values():
            lk.mav.signing.timestamp = ts0
    links: dict[str, UdpLink] = {}
    hall_port = None
    try:
        signing = key is not None
        links["companion"] = UdpLink("companion", comp_bind, comp_remote, "--mavlink-bind", signing=signing)
        if gcs is not None:
            links["gcs"] = UdpLink("gcs", gcs[0], gcs[1], "--gcs-bind", signing=signing)
        if world.hall is not None:
            from .hall_emulator import PtyHallPort

            try:
                hall_port = PtyHallPort(link_path=args.hall_link)
            except (OSError, FileExistsError) as exc:
                raise UserError(f"--hall-link {args.hall_link!r}: {exc}")
        world.warm_up()
        return Server(world, links, hall_port, args.truth_log)
    except BaseException:
        for l in links.values():
            l.close()
        if hall_port is not None:
            hall_port.close()
        raise


def cli_serve(args: argparse.Namespace) -> int:
    import signal

    if getattr(args, "autopilot", "emulated") == "px4":
        from .px4sitl.serve import cli_serve_px4

        return cli_serve_px4(args)
    if getattr(args, "mocap_out", None):
        raise UserError("--mocap-out needs --autopilot px4 (the emulated PX4 takes its motion capture internally)")
    server = build_server(args)
    w = server.world
    lines = [f"arq-sim serve: robot {args.robot}, physics {w.cfg.physics_hz} Hz, walls: "
             + ", ".join(f"{x.name} n={tuple(round(c, 3) for c in x.normal_nwu)} d={x.offset_m:g} m" for x in w.walls)]
    for lid, link in server.links.items():
        lines.append(f"  MAVLink {lid}: local udp://{link.local[0]}:{link.local[1]} -> udp://{link.remote[0]}:{link.remote[1]}")
    if server.hall_port is not None:
        lines.append(f"  Hall (emulated Nano) pty: {server.hall_port.path}"
                     + (f" (link {args.hall_link})" if args.hall_link else ""))
    else:
        lines.append("  Hall: none (the rigid robot has no Hall sensors)" + (" - --hall-link ignored" if args.hall_link else ""))
    if args.truth_log:
        lines.append(f"  ground truth log: {args.truth_log}")
    print("\n".join(lines), flush=True)

    def _term(signum, frame):
        server.stop()

    signal.signal(signal.SIGTERM, _term)
    try:
        server.run(args.duration)
    except KeyboardInterrupt:
        pass
    finally:
        server.close()
    print(f"arq-sim serve: stopped at t={w.t_s:.3f} s, {server.stats.summary()}", flush=True)
    return 0
