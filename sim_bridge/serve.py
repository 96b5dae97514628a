"""`arq-sim serve`: the World in real time, PX4's MAVLink on UDP, the Nano's bytes on a pty.

The imperative shell around sim_bridge.world.World (all protocol logic lives in the socket-free
Px4Endpoint). Like PX4 SITL, each link binds a local UDP port (default 14580 for the companion,
18570 for the ground station) and sends to the configured remote address (default 14540 / 14550)
until a client speaks: then it answers the sender of the first valid MAVLink message (its partner;
PartnerLatch says who may change it), never the sender of garbage.

Pacing (`Pacer`): the sim clock follows time.monotonic(); physics steps are run as their wall time
comes, catching up if the process was late, by at most MAX_CATCH_UP_S (beyond that the sim clock
slips: it is logged and counted). UDP input is read between steps, at most `RxBudget` per link and
step (the rest waits in the socket buffer, which drops what does not fit, as PX4's receiver thread
leaves it), handled at the current sim time and stamped with the sim time due when it was read, on
which setpoint freshness is judged: a catch-up burst cannot invent a gap in the client's stream.
`PacingStats` records how far behind wall time each step ran (benchmarks/serve_timing.py,
benchmarks/serve_flood.py); falling behind is logged as a warning, at most every BEHIND_WARN_PERIOD_S.
"""
from __future__ import annotations

import argparse
import csv
import math
import logging
import os
import select
import socket
import sys
import time
from collections import deque
from dataclasses import dataclass, field
from urllib.parse import urlparse
from collections.abc import Sequence

from arq_contracts.cli_checks import read_regular_file
from arq_contracts.errors import UserError

from .world import TRUTH_COLUMNS, World, WorldConfig
from .world_option import load_walls  # noqa: F401  (the walls file loader; kept importable from here)

log = logging.getLogger(__name__)

TRUTH_LOG_HZ = 100.0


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


#: Input handled per link and physics step (1 ms). PX4 reads its socket in a thread of its own, one
#: datagram of at most 8000 bytes per loop, and what it does not read waits in the kernel's buffer,
#: which drops what does not fit. The emulator runs in one thread, so it gives input a bounded share
#: of every step instead: 4 datagrams and 512 bytes per ms (4k datagrams/s, 512 kB/s: five times a
#: 921600-baud serial link; at ~35 us per parsed setpoint ~0.15 ms of a step) so a flood cannot stop
#: the clock.
RX_DATAGRAMS_PER_STEP = 4
RX_BYTES_PER_STEP = 512
#: Once that allowance is used up, up to this many more datagrams per step are read (~2.5 us each,
#: not parsed): the partner's are kept for the next steps (at most RX_BACKLOG_MAX: 16 ms of
#: allowance), a stranger's are dropped and counted. So a stranger's flood of up to ~64k datagrams/s
#: cannot crowd the partner's setpoints out of the kernel's buffer; a faster one overflows it, and the
#: kernel drops the partner's too (as a flood from the partner's own address does, in PX4 as here).
RX_DRAIN_PER_STEP = 64
RX_BACKLOG_MAX = 64
#: PX4 (POSIX) reads into `uint8_t buf[1600 * 5]`: the rest of a longer datagram is cut off.
RX_DATAGRAM_MAX_BYTES = 8000
#: The simulation catches up at most this far behind the wall clock; beyond, its clock slips (the
#: excess is dropped: logged and counted). It also bounds how far ahead of the simulation an arrival
#: stamp can be (Pacer.arrival_s), so the offboard-loss failsafe fires at most this late in sim time.
MAX_CATCH_UP_S = 1.0
#: Behind the wall clock by more than this [s], serve warns, at most once every BEHIND_WARN_PERIOD_S.
BEHIND_WARN_S = 0.1
BEHIND_WARN_PERIOD_S = 5.0
#: Linux SO_RXQ_OVFL (<asm-generic/socket.h>, not in Python's socket module): each datagram read
#: then carries the socket's count of datagrams the kernel dropped because its buffer was full.
_SO_RXQ_OVFL = 40


@dataclass
class RxBudget:
    """How much input one link may hand the endpoint before the next physics step (socket-free).

    Refilled every step to `datagrams_per_step` datagrams and `bytes_per_step` bytes. A datagram
    longer than the bytes left is still read whole (UDP cannot be read in parts); its excess is a
    debt the next steps repay, so a flood of long datagrams is bounded to bytes_per_step on average.
    """

    datagrams_per_step: int = RX_DATAGRAMS_PER_STEP
    bytes_per_step: int = RX_BYTES_PER_STEP
    drain_per_step: int = RX_DRAIN_PER_STEP
    datagrams_left: int = RX_DATAGRAMS_PER_STEP
    bytes_left: int = RX_BYTES_PER_STEP
    drain_left: int = RX_DRAIN_PER_STEP  # datagrams that may still be read past the allowance (UdpLink)
    used_up: int = 0  # steps whose allowance ran out (input throttled; the rest waited)

    def allows(self) -> bool:
        return self.datagrams_left > 0 and self.bytes_left > 0

    def spend(self, n_bytes: int) -> None:
        self.datagrams_left -= 1
        self.bytes_left -= n_bytes
        if not self.allows():
            self.used_up += 1

    def refill(self) -> None:
        self.datagrams_left = self.datagrams_per_step
        self.drain_left = self.drain_per_step
        self.bytes_left = min(self.bytes_left + self.bytes_per_step, self.bytes_per_step)


@dataclass
class Pacer:
    """serve's clock policy (socket-free, wall time passed in): the sim time due at a wall time, how
    far the simulation is behind, when it stops catching up, and the sim time input arrived at.

    `origin_s`: the wall time at which sim time 0 was due; a slip moves it later.
    """

    origin_s: float
    max_catch_up_s: float = MAX_CATCH_UP_S
    slipped_s: float = 0.0
    slips: int = 0

    def due_s(self, wall_s: float) -> float:
        """The sim time due at wall time `wall_s`."""
        return wall_s - self.origin_s

    def lag_s(self, wall_s: float, sim_s: float) -> float:
        """How far the simulation at `sim_s` is behind the wall clock [s] (negative: ahead)."""
        return self.due_s(wall_s) - sim_s

    def slip(self, wall_s: float, sim_s: float) -> float:
        """More than max_catch_up_s behind: move the origin so the simulation is exactly that far
        behind, and return by how much [s] (0.0: no slip)."""
        excess = self.lag_s(wall_s, sim_s) - self.max_catch_up_s
        if excess <= 0.0:
            return 0.0
        self.origin_s += excess
        self.slipped_s += excess
        self.slips += 1
        return excess

    def arrival_s(self, wall_s: float, sim_s: float) -> float:
        """The sim time a datagram read at wall time `wall_s` arrived at, while the simulation is at
        `sim_s`: the sim time due then. Behind the wall clock, that is ahead of `sim_s`: input read
        during a catch-up burst keeps the spacing it had on the wall clock. Never before `sim_s` (the
        bytes are handled now), never more than max_catch_up_s after it."""
        return min(max(sim_s, self.due_s(wall_s)), sim_s + self.max_catch_up_s)


@dataclass
class PacingStats:
    """Lag of each physics step behind wall time [s], how many steps ran, input and slip counts."""

    lags_s: list[float] = field(default_factory=list)
    steps: int = 0
    max_lag_s: float = 0.0
    rx_datagrams: int = 0
    busy_s: float = 0.0  # wall time spent computing steps (World.step + I/O around it)
    wall_s: float = 0.0
    cpu_s: float = 0.0  # CPU time of the process during run() (what the pace costs, whatever the load)
    sim_s: float = 0.0  # sim time advanced during run()
    min_rtf: float = math.inf  # lowest real-time factor over a 1 s wall-clock window
    slipped_s: float = 0.0  # lag beyond MAX_CATCH_UP_S dropped (the sim clock slipped)
    slips: int = 0
    behind_warnings: int = 0
    rx_throttled_steps: int = 0  # steps whose input allowance ran out (RxBudget.used_up, all links)
    rx_kernel_dropped: int = 0  # datagrams the kernel dropped, socket buffer full (Linux SO_RXQ_OVFL)
    rx_truncated: int = 0  # datagrams longer than RX_DATAGRAM_MAX_BYTES, cut as PX4 cuts them
    rx_overload_dropped: int = 0  # read past the allowance and dropped (UdpLink.recv_batch)

    @property
    def rtf(self) -> float:
        """Real-time factor over the whole run: sim time advanced / wall time."""
        return self.sim_s / self.wall_s if self.wall_s > 0 else 0.0

    def percentiles_ms(self, qs: Sequence[float] = (50, 90, 99, 99.9)) -> dict[float, float]:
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
                f"({1e6 * self.busy_s / max(self.steps, 1):.0f} us per step), CPU {self.cpu_s / max(self.sim_s, 1e-9):.2f} s "
                f"per simulated s, real-time factor {self.rtf:.2f} "
                f"(lowest over 1 s {self.min_rtf if math.isfinite(self.min_rtf) else self.rtf:.2f}), "
                f"clock slipped {self.slipped_s:.2f} s in {self.slips} slips, input throttled in "
                f"{self.rx_throttled_steps} steps, datagrams dropped: {self.rx_kernel_dropped} by the kernel, "
                f"{self.rx_overload_dropped} past the allowance; {self.rx_truncated} truncated")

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
        self.kernel_dropped = 0  # the kernel's count of datagrams it dropped (buffer full), as last seen
        self.truncated = 0
        self.backlog: deque[tuple[bytes, Addr]] = deque()  # the partner's datagrams read past the allowance
        self.overload_dropped = 0  # strangers' datagrams read past the allowance and dropped
        self._ancbufsize = 0
        if sys.platform.startswith("linux"):
            try:
                self.sock.setsockopt(socket.SOL_SOCKET, _SO_RXQ_OVFL, 1)
                self._ancbufsize = socket.CMSG_SPACE(4)
            except OSError:
                pass

    @property
    def remote(self) -> Addr:
        return self.latch.remote

    def send(self, data: bytes) -> None:
        try:
            self.sock.sendto(data, self.latch.remote)
        except OSError:
            pass  # nobody listening (ICMP port unreachable) or buffer full: PX4 drops too

    def _recv_one(self) -> tuple[bytes, Addr] | None:
        """One datagram and its sender; None if none is waiting. b"" for a socket error."""
        try:
            data, anc, flags, addr = self.sock.recvmsg(RX_DATAGRAM_MAX_BYTES, self._ancbufsize)
        except (BlockingIOError, InterruptedError):
            return None
        except OSError:  # e.g. ECONNREFUSED surfaced from an earlier send
            return b"", ("", 0)
        for level, kind, cdata in anc:
            if level == socket.SOL_SOCKET and kind == _SO_RXQ_OVFL and len(cdata) >= 4:
                self.kernel_dropped = int.from_bytes(cdata[:4], sys.byteorder)
        if flags & socket.MSG_TRUNC:
            self.truncated += 1
        return data, addr[:2]

    def recv_batch(self, budget: RxBudget) -> list[tuple[bytes, Addr]]:
        """The datagrams to handle now, with their senders, as far as `budget` allows: the partner's
        backlog first, then the socket's. Past the allowance, up to budget.drain_left more are read:
        the partner's join the backlog, a stranger's are dropped (before any partner latched, nothing
        is read past the allowance). Reading never re-targets the link (see PartnerLatch)."""
        out = []
        backlog = self.backlog
        while backlog and budget.allows():
            d = backlog.popleft()
            budget.spend(len(d[0]))
            out.append(d)
        while budget.allows():
            d = self._recv_one()
            if d is None:
                return out
            budget.spend(len(d[0]))  # a socket error costs a datagram of budget too
            if d[0]:
                out.append(d)
        partner = self.latch.partner
        # a full backlog means the partner itself floods: reading on would only move the drops here
        while partner is not None and budget.drain_left > 0 and len(backlog) < RX_BACKLOG_MAX:
            d = self._recv_one()
            if d is None:
                break
            budget.drain_left -= 1
            if d[1] == partner:
                backlog.append(d)
            elif d[0]:
                self.overload_dropped += 1
        return out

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
        self.pacer = Pacer(clock() - world.t_s)
        self.budgets = {lid: RxBudget() for lid in links}
        self._behind_warned_wall_s = -math.inf
        self._behind = False
        self._rtf_anchor: tuple[float, float] | None = None  # (wall, sim) at the start of the 1 s window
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
        """Read and handle the input waiting, within each link's budget for this step."""
        now_s = self.clock()
        arrival_s = self.pacer.arrival_s(now_s, self.world.t_s)
        for lid, link in self.links.items():
            for data, addr in link.recv_batch(self.budgets[lid]):
                self.stats.rx_datagrams += 1
                if not link.latch.admit(addr, now_s):
                    self._note(lid, link.latch.dropped_note(addr))
                    continue
                n_valid = self.world.mavlink_in(data, lid, arrival_s)
                self._note(lid, link.latch.handled(addr, n_valid, now_s))

    def _wait(self, timeout_s: float) -> None:
        """Until input on a link that may still read this step, or `timeout_s` [s] (the next step)."""
        ready = [lid for lid, link in self.links.items() if self.budgets[lid].allows()]
        if any(getattr(self.links[lid], "backlog", None) for lid in ready):
            self._pump_in()  # input already read (UdpLink.backlog) waits for no socket
            return
        socks = [self.links[lid].sock for lid in ready]
        if not socks:
            time.sleep(timeout_s)
            return
        r, _, _ = select.select(socks, [], [], timeout_s)
        if r:
            self._pump_in()

    def _watch_pace(self, wall_s: float) -> None:
        """Warn (rate-limited) while behind the wall clock; the lowest real-time factor over 1 s windows."""
        w, p, st = self.world, self.pacer, self.stats
        if self._rtf_anchor is None:
            self._rtf_anchor = (wall_s, w.t_s)
        elif wall_s - self._rtf_anchor[0] >= 1.0:
            rtf = (w.t_s - self._rtf_anchor[1]) / (wall_s - self._rtf_anchor[0])
            st.min_rtf = min(st.min_rtf, rtf)
            self._rtf_anchor = (wall_s, w.t_s)
        lag = p.lag_s(wall_s, w.t_s)
        if lag > BEHIND_WARN_S and wall_s - self._behind_warned_wall_s >= BEHIND_WARN_PERIOD_S:
            self._behind_warned_wall_s = wall_s
            self._behind = True
            st.behind_warnings += 1
            self._sync_rx_stats()
            log.warning("[%9.3f] serve: %.2f s behind real time (lowest real-time factor over 1 s so far %.2f); "
                        "clock slipped %.2f s in all (catch-up limit %.1f s); input throttled in %d steps, "
                        "datagrams dropped: %d by the kernel, %d past the allowance", w.t_s, lag,
                        st.min_rtf if math.isfinite(st.min_rtf) else 0.0, p.slipped_s, p.max_catch_up_s,
                        st.rx_throttled_steps, st.rx_kernel_dropped, st.rx_overload_dropped)
        elif self._behind and lag < 0.5 * BEHIND_WARN_S:
            self._behind = False
            log.info("[%9.3f] serve: back in real time (clock slipped %.2f s in all)", w.t_s, p.slipped_s)

    def _sync_rx_stats(self) -> None:
        st = self.stats
        st.rx_throttled_steps = sum(b.used_up for b in self.budgets.values())
        st.rx_kernel_dropped = sum(getattr(l, "kernel_dropped", 0) for l in self.links.values())
        st.rx_truncated = sum(getattr(l, "truncated", 0) for l in self.links.values())
        st.rx_overload_dropped = sum(getattr(l, "overload_dropped", 0) for l in self.links.values())
        st.slipped_s, st.slips = self.pacer.slipped_s, self.pacer.slips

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
        wall0, sim0, cpu0 = self.clock(), w.t_s, time.process_time()
        p = self.pacer
        p.origin_s = wall0 - sim0
        last_print = 0.0
        # try/finally: SIGINT (KeyboardInterrupt) must not lose the last log lines or the stats
        try:
            while not self._stop and (duration_s is None or w.t_s < duration_s - 1e-9):
                wall = self.clock()
                now = p.due_s(wall)
                next_step = w.t_s + dt  # the sim time whose state is due next
                if now < next_step:
                    self._wait(max(0.0, next_step - now))  # input or the next step, whichever comes first
                    continue
                self._watch_pace(wall)
                # run every step whose time has come (catch up), reading input in between
                n = 0
                while w.t_s + dt <= p.due_s(self.clock()) + 1e-9 and n < 50:
                    c0 = self.clock()
                    p.slip(c0, w.t_s)  # every step: a run of slow steps cannot fall further behind
                    self._pump_in()
                    w.step()
                    for b in self.budgets.values():
                        b.refill()
                    c1 = self.clock()
                    self.stats.record(p.lag_s(c1, w.t_s))
                    if self._truth_writer is not None and w.k % self._truth_every == 0:
                        t_s, *rest = w.truth_row()  # time to the microsecond: .6g is 10 ms after 1000 s
                        self._truth_writer.writerow([f"{t_s:.6f}", *(f"{v:.6g}" for v in rest)])
                    self._pump_out()
                    self.stats.busy_s += self.clock() - c0
                    n += 1
                    if duration_s is not None and w.t_s >= duration_s - 1e-9:
                        break
                if now - last_print > 0.2:
                    self._print_logs()
                    last_print = now
        finally:
            self.stats.wall_s += self.clock() - wall0
            self.stats.sim_s += w.t_s - sim0
            self.stats.cpu_s += time.process_time() - cpu0
            self._sync_rx_stats()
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
    from .geo import DEFAULT_ORIGIN
    from .gnss import GnssConfig

    world = World(WorldConfig(robot=args.robot, walls=tuple(walls), seed=args.seed, links=link_profiles, signing_key=key,
                              hall_idle_s=0.002, origin=getattr(args, "origin", None) or DEFAULT_ORIGIN,
                              gnss=GnssConfig(enabled=getattr(args, "gnss", "on") == "on")))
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
             + ", ".join(x.describe() for x in w.walls)]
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
