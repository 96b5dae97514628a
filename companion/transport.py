"""The companion's two wires as interfaces, so one control cycle runs over any of them.

As cflib's drivers share one interface behind their URIs, every way of reaching the autopilot and
the Nano implements the same two small protocols; `CompanionCycle` (companion/cycle.py) knows only
these:

- `MavlinkPort`: MAVLink messages in and out. Implemented by `MavlinkTransport`
  (companion/mavlink/link.py: pymavlink over UDP, TCP or serial, the .tlog, signing: a PX4 on a
  Pixhawk, PX4 SITL on UDP 14540+i, `arq-sim serve`) and by the harness's in-memory wire to the
  emulated PX4 (arq_experiments/runner.py: `LockstepMavlink`). The port is message-level, not
  byte-level, because pymavlink's parser carries the link state that must stay with the link:
  MAVLink 2 signing, sequence numbers, the UDP peer a `udpin` link latched.
- `HallPort`: the Nano's Hall frames in, each stamped with the companion's clock when its bytes
  arrived (the detector's latency is measured from that stamp, so stamping belongs to whoever reads
  the bytes). Implemented by `HallLink` (companion/hall/link.py: any pyserial URL, a reader thread)
  and by `HallBytesPort` (the same decoder over any in-memory byte source: the emulated Nano in
  lockstep, and the real-PX4 lockstep runner, which keeps our Nano emulator beside PX4's MAVLink).

Both are non-blocking: `recv` and `poll` return what is there now, possibly nothing. Timing, waiting
and pacing belong to the shell that owns the clock (companion/runtime.py, the lockstep runners).
"""
from __future__ import annotations

from typing import Protocol, runtime_checkable, TYPE_CHECKING

from arq_contracts.types import StampedHallFrame
from companion.hall.link import LinkStats

if TYPE_CHECKING:
    from pymavlink.dialects.v20 import common as mavlink2


@runtime_checkable
class MavlinkPort(Protocol):
    """The MAVLink side of the companion (see module docstring)."""

    # The pymavlink MAVLink object whose sequence numbers and signing the sent messages get; the
    # OffboardSession builds its messages with it.
    mav: object

    def recv(self) -> list:
        """Every valid message that arrived since the last call, oldest first (BAD_DATA dropped); never blocks."""
        ...

    def send(self, msg: mavlink2.MAVLink_message) -> None:
        """Send one message built with `mav`; a link that cannot send now drops it (link loss is detected on input)."""
        ...

    def close(self) -> None:
        ...


@runtime_checkable
class HallPort(Protocol):
    """The Nano side of the companion (see module docstring)."""

    # Decoder and link counters (frames_ok, bad_frames, bytes_skipped, gaps, ...): the input to a
    # Hall link health judgement.
    stats: LinkStats

    def poll(self) -> list[StampedHallFrame]:
        """Every frame decoded since the last call, oldest first, stamped on arrival; never blocks."""
        ...
