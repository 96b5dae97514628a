"""`parse_datagram(mav, data)`: what `mav.parse_buffer(data)` returns, about 2x faster for whole packets.

pymavlink's parser is byte-stream generic: parse_buffer feeds parse_char, which re-slices its buffer
and re-reads the header for every packet, and `decode` re-derives each message type's layout per
message. The companion's telemetry arrives as datagrams of whole, unsigned MAVLink 2 packets (three
to five per 4 ms control cycle, ~50 us of the cycle's budget through pymavlink). This fast path
handles exactly that case: per packet, it checks the frame and the CRC (with pymavlink's own
checksum and CRC_EXTRA table) and unpacks the payload with the message class's own struct, field
order and constructor, so the message objects are those pymavlink would build (fields, header,
`_msgbuf`, `_payload`, `_crc`, the MAVLink object's counters). Anything else (a partial packet held
over, MAVLink 1, signing or any incompat flag, an unknown id, a bad CRC, a message with
char fields, registered callbacks) is left to pymavlink's parser from that byte on: the same result,
at pymavlink's speed. tests/unit/companion/mavlink/test_fastparse.py checks it against
`parse_buffer` on clean, corrupted, truncated and mixed streams.
"""
from __future__ import annotations

from pymavlink.dialects.v20 import common as M

_V2 = M.PROTOCOL_MARKER_V2
_HEADER = M.HEADER_LEN_V2  # 10 bytes: magic, len, incompat, compat, seq, sysid, compid, msgid (3)
_OVERHEAD = _HEADER + 2  # + CRC; unsigned packets only
_crc = M.x25crc


class _Layout:
    """One message type's decoding, derived once: its class, CRC_EXTRA, payload struct and field order."""

    __slots__ = ("cls", "crc_extra", "unpack", "size", "orders", "arrays")

    def __init__(self, cls) -> None:
        self.cls = cls
        self.crc_extra = cls.crc_extra
        self.unpack = cls.unpacker.unpack
        self.size = cls.unpacker.size
        self.orders = tuple(cls.orders)
        lengths = cls.lengths
        # with arrays, pymavlink's decode takes field i from the wire's struct items [tip, tip + L)
        self.arrays = None if sum(lengths) == len(lengths) else tuple(
            (sum(lengths[:o]), lengths[o]) for o in cls.orders)

    def fields(self, t: tuple) -> list:
        if self.arrays is None:
            return [t[k] for k in self.orders]
        return [t[tip] if n == 1 else list(t[tip:tip + n]) for tip, n in self.arrays]


def _layouts() -> dict[int, _Layout]:
    """The message types the fast path decodes: all but those with char fields (pymavlink strips them)."""
    return {mid: _Layout(cls) for mid, cls in M.mavlink_map.items()
            if not any(c in b"cs" for c in bytes(cls.native_format))}


_LAYOUTS = _layouts()


def parse_datagram(mav: M.MAVLink, data: bytes) -> list:
    """Every message in `data` (BAD_DATA included), as `mav.parse_buffer(data) or []` returns them."""
    if mav.buf_len() or mav.signing.secret_key is not None or mav.callback is not None or M.MAVLINK_IGNORE_CRC:
        return mav.parse_buffer(data) or []
    out: list = []
    n = len(data)
    i = 0
    layouts = _LAYOUTS
    while n - i >= _OVERHEAD and data[i] == _V2 and data[i + 2] == 0:
        mlen = data[i + 1]
        end = i + _OVERHEAD + mlen
        if end > n:
            break
        msg_id = data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16)
        lay = layouts.get(msg_id)
        if lay is None:
            break
        msgbuf = bytearray(data[i:end])
        crc = msgbuf[-2] | (msgbuf[-1] << 8)
        crcbuf = msgbuf[1:-2]
        crcbuf.append(lay.crc_extra)
        if _crc(crcbuf).crc != crc:
            break
        payload = msgbuf[_HEADER:-2]
        if mlen < lay.size:  # MAVLink 2 drops trailing zero bytes of the payload
            payload.extend(bytes(lay.size - mlen))
        t = lay.unpack(payload[:lay.size])
        m = lay.cls(*lay.fields(t))
        m._msgbuf = msgbuf
        m._payload = msgbuf[6:-2]  # sic: pymavlink's decode slices from 6 for MAVLink 2 as well
        m._crc = crc
        m._header = M.MAVLink_header(msg_id, 0, data[i + 3], mlen, data[i + 4], data[i + 5], data[i + 6])
        out.append(m)
        i = end
    if out:
        mav.total_bytes_received += i
        mav.total_packets_received += len(out)
        mav.expected_length = _OVERHEAD
        mav.have_prefix_error = False
    if i < n:
        out.extend(mav.parse_buffer(data[i:]) or ())
    return out
