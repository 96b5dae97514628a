"""Serial link to the Nano: pyserial `serial_for_url` + a reader thread + the pure codec.

link = HallLink(url, baud=BAUD); link.start(); link.poll() -> list[StampedHallFrame]; link.stats; link.stop()

- `url` is anything pyserial opens: a device (/dev/ttyUSB0, /dev/arq-nano), a pty path, loop://,
  socket://host:port, rfc2217://...
- The reader thread blocks in `read`, never the caller: `poll()` only drains a queue. Frames are
  stamped with the injectable monotonic clock when their bytes arrive (one stamp per read chunk).
- Unplug/replug: on any read/open error the port is closed, reopened with exponential backoff
  (backoff_initial_s doubling to backoff_max_s), and the outage is recorded as a `LinkGap`
  (stats.gaps, stats.last_gap_s); partial bytes from before the outage are discarded.
- The queue is bounded (max_queue frames); if the caller stops polling, the oldest frames are
  dropped and counted (stats.frames_dropped) rather than growing without limit.

`HallBytesPort(read, clock)` is the same decoding over an in-memory byte source (the emulated Nano in
lockstep): `read()` returns the bytes that arrived since the last call, and `poll()` decodes them on
the caller's thread, stamped with `clock()`. Both implement companion.transport.HallPort.
"""
from __future__ import annotations

import collections
import logging
import threading
import time
from dataclasses import dataclass, field
from typing import Callable

from arq_contracts.errors import UserError
from companion.hall.codec import BAUD, FrameDecoder
from arq_contracts.types import StampedHallFrame


log = logging.getLogger(__name__)

@dataclass(frozen=True)
class LinkGap:
    """An outage of the link: lost at t_lost_s, back at t_back_s (the link's clock) [s]."""

    t_lost_s: float
    t_back_s: float
    reason: str

    @property
    def duration_s(self) -> float:
        return self.t_back_s - self.t_lost_s


@dataclass
class LinkStats:
    """Counters of a HallLink (read them any time; updated by the reader thread)."""

    connected: bool = False
    bytes_read: int = 0
    frames_ok: int = 0
    bad_frames: int = 0
    bytes_skipped: int = 0
    frames_dropped: int = 0  # queue overflow (caller not polling)
    connects: int = 0
    reconnects: int = 0
    open_failures: int = 0
    last_error: str = ""
    gaps: list[LinkGap] = field(default_factory=list)

    @property
    def last_gap_s(self) -> float | None:
        return self.gaps[-1].duration_s if self.gaps else None


def _default_opener(url: str, baud: int, timeout_s: float):
    import serial

    port = serial.serial_for_url(url, baudrate=baud, timeout=timeout_s)
    # USB-serial bridges (FTDI, CH340) hold received bytes up to 16 ms by default, three times the
    # 5 ms detection budget; ASYNC_LOW_LATENCY asks the driver to push them at once. ptys, loop://
    # and socket:// have no such flag, so a refusal is expected there and harmless.
    if hasattr(port, "set_low_latency_mode"):
        try:
            port.set_low_latency_mode(True)
        except (ValueError, OSError):
            pass
    return port


class HallLink:
    """Reader of the Nano's frames over any pyserial URL (see module docstring)."""

    def __init__(self, url: str, baud: int = BAUD, clock: Callable[[], float] = time.monotonic,
                 read_timeout_s: float = 0.01, backoff_initial_s: float = 0.05, backoff_max_s: float = 1.0,
                 max_queue: int = 100_000, opener: Callable | None = None) -> None:
        if not isinstance(url, str) or not url.strip():
            raise UserError(f"--hall URL must be a non-empty string, got {url!r}")
        self.url = url
        self.baud = int(baud)
        self.clock = clock
        self.read_timeout_s = read_timeout_s
        self.backoff_initial_s = backoff_initial_s
        self.backoff_max_s = backoff_max_s
        self._opener = opener or _default_opener
        self._queue: collections.deque[StampedHallFrame] = collections.deque()
        self._max_queue = int(max_queue)
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self._port = None
        self.stats = LinkStats()
        self._dec_totals = [0, 0, 0]  # frames_ok, bad_frames, bytes_skipped of finished decoders

    # --- public ---------------------------------------------------------------------------------
    def start(self, require_connection: bool = False) -> "HallLink":
        """Start the reader thread. With require_connection, the first open happens here and a
        failure raises UserError naming the URL (for command-line tools)."""
        if self._thread is not None:
            return self
        if require_connection:
            try:
                self._port = self._open()
            except Exception as exc:  # pyserial raises ValueError, SerialException, OSError
                raise UserError(f"cannot open --hall {self.url!r}: {exc}") from None
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name=f"HallLink({self.url})", daemon=True)
        self._thread.start()
        return self

    def poll(self) -> list[StampedHallFrame]:
        """Every frame received since the last poll, oldest first. Never blocks on I/O."""
        out = []
        q = self._queue
        while q:
            try:
                out.append(q.popleft())
            except IndexError:
                break
        return out

    def stop(self, timeout_s: float = 2.0) -> None:
        """Stop the reader and close the port."""
        self._stop.set()
        port = self._port
        if port is not None:
            try:
                port.cancel_read()
            except Exception as exc:  # a port that is already gone: closing it below is what matters
                log.debug("hall link %s: cancel_read: %s", self.url, exc)
        if self._thread is not None:
            self._thread.join(timeout_s)
            self._thread = None
        self._close()

    def __enter__(self) -> "HallLink":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    # --- reader thread --------------------------------------------------------------------------
    def _open(self):
        port = self._opener(self.url, self.baud, self.read_timeout_s)
        try:
            port.reset_input_buffer()  # bytes queued while nobody listened are stale
        except Exception as exc:  # not every pyserial URL handler supports it (socket://, pty quirks)
            log.debug("hall link %s: reset_input_buffer: %s", self.url, exc)
        self.stats.connects += 1
        self.stats.connected = True
        return port

    def _close(self) -> None:
        port, self._port = self._port, None
        self.stats.connected = False
        if port is not None:
            try:
                port.close()
            except Exception as exc:  # closing a vanished device (USB unplugged) cannot fail usefully
                log.debug("hall link %s: close: %s", self.url, exc)

    def _run(self) -> None:
        decoder = FrameDecoder()
        backoff = self.backoff_initial_s
        t_lost: float | None = None
        reason = ""
        while not self._stop.is_set():
            if self._port is None:
                try:
                    self._port = self._open()
                except Exception as exc:
                    self.stats.open_failures += 1
                    self.stats.last_error = f"open: {exc}"
                    if t_lost is None:
                        t_lost, reason = self.clock(), f"open: {exc}"
                    self._stop.wait(backoff)
                    backoff = min(backoff * 2.0, self.backoff_max_s)
                    continue
                backoff = self.backoff_initial_s
                decoder = FrameDecoder()  # partial bytes from before the outage are garbage
                if t_lost is not None:
                    self.stats.reconnects += 1
                    self.stats.gaps.append(LinkGap(t_lost, self.clock(), reason))
                    t_lost = None
            try:
                port = self._port
                n = port.in_waiting
                data = port.read(n if n > 0 else 1)
            except Exception as exc:  # unplugged, pty closed, socket reset
                if self._stop.is_set():
                    break
                self.stats.last_error = f"read: {exc}"
                t_lost, reason = self.clock(), f"read: {exc}"
                self._fold(decoder)
                decoder = FrameDecoder()
                self._close()
                continue
            if not data:
                continue
            t = self.clock()
            self.stats.bytes_read += len(data)
            frames = decoder.feed(data)
            q = self._queue
            for f in frames:
                q.append(StampedHallFrame(t, f))
            over = len(q) - self._max_queue
            while over > 0:
                try:
                    q.popleft()
                except IndexError:
                    break
                over -= 1
                self.stats.frames_dropped += 1
            # Counters after the queue: a reader of stats.frames_ok can then poll() every counted frame.
            self.stats.frames_ok = self._dec_totals[0] + decoder.frames_ok
            self.stats.bad_frames = self._dec_totals[1] + decoder.bad_frames
            self.stats.bytes_skipped = self._dec_totals[2] + decoder.bytes_skipped
        self._fold(decoder)

    def _fold(self, decoder: FrameDecoder) -> None:
        decoder.flush()
        self._dec_totals[0] += decoder.frames_ok
        self._dec_totals[1] += decoder.bad_frames
        self._dec_totals[2] += decoder.bytes_skipped
        self.stats.frames_ok, self.stats.bad_frames, self.stats.bytes_skipped = self._dec_totals


class HallBytesPort:
    """Hall frames from an in-memory byte source, decoded when polled (see module docstring)."""

    def __init__(self, read: Callable[[], bytes], clock: Callable[[], float]) -> None:
        self._read = read
        self._clock = clock
        self._decoder = FrameDecoder()
        self.stats = LinkStats(connected=True)

    def poll(self) -> list[StampedHallFrame]:
        data = self._read()
        if not data:
            return []
        t = self._clock()
        dec = self._decoder
        frames = [StampedHallFrame(t, f) for f in dec.feed(data)]
        st = self.stats
        st.bytes_read += len(data)
        st.frames_ok, st.bad_frames, st.bytes_skipped = dec.frames_ok, dec.bad_frames, dec.bytes_skipped
        return frames
