"""One MAVLink channel of the emulated PX4: parser and encoder (with MAVLink 2 signing), counters,
its stream schedule, and the target-id rule every handler applies."""
from __future__ import annotations

from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink2

from arq_contracts.px4 import PX4_COMPONENT_ID, PX4_SYSTEM_ID

from .streams import StreamSchedule

M = mavlink2
SYSTEM_ID = PX4_SYSTEM_ID
COMPONENT_ID = PX4_COMPONENT_ID
SIGNING_KEY_BYTES = 32  # MAVLink 2: a 32-byte secret


class _Sink:
    """File-like object pymavlink's MAVLink.send() writes into."""

    def __init__(self) -> None:
        self.buf = bytearray()

    def write(self, data: bytes) -> None:
        self.buf += data


@dataclass
class LinkStats:
    rx_messages: int = 0
    rx_bad: int = 0  # bad CRC / garbage / unsigned-when-signing / unknown message chunks
    rx_unknown: int = 0
    setpoints_rejected: int = 0
    setpoints_accepted: int = 0
    ignored_other_target: int = 0
    tx_messages: int = 0
    tx_by_id: dict[int, int] = field(default_factory=dict)


class Link:
    """One MAVLink channel (companion or ground station): parser, encoder, stream schedule."""

    def __init__(self, link_id: str, profile: str, signing_key: bytes | None, link_index: int):
        self.id = link_id
        self.sink = _Sink()
        self.mav = M.MAVLink(self.sink, srcSystem=SYSTEM_ID, srcComponent=COMPONENT_ID)
        self.mav.robust_parsing = True
        if signing_key is not None:
            s = self.mav.signing
            s.secret_key = signing_key
            s.sign_outgoing = True
            s.link_id = link_index
            s.allow_unsigned_callback = None  # PX4 with MAV_SIGN_CFG: unsigned input is dropped
        self.streams = StreamSchedule(profile)
        self.stats = LinkStats()
        self.last_rx_s: float | None = None
        self.peer: tuple[int, int] | None = None
        self.lost_reported = False

    def send(self, msg: M.MAVLink_message) -> None:
        self.mav.send(msg)
        self.stats.tx_messages += 1
        mid = msg.get_msgId()
        self.stats.tx_by_id[mid] = self.stats.tx_by_id.get(mid, 0) + 1

    def take(self) -> bytes:
        """The bytes sent since the last call."""
        out = bytes(self.sink.buf)
        self.sink.buf.clear()
        return out


def for_us(target_system: int, target_component: int | None = None) -> bool:
    """PX4's rule: a message for system 0 (broadcast) or ours, component 0 or ours (if it has one)."""
    if target_system not in (0, SYSTEM_ID):
        return False
    return target_component is None or target_component in (0, COMPONENT_ID)
