"""The emulated PX4's MAVLink side: a socket-free endpoint (bytes in, bytes out, time passed in).

`Px4Endpoint.receive(t_s, data, link_id)` parses what a client sent on one link (a UDP datagram, or
any slice of a byte stream: partial packets are kept until the rest arrives);
`Px4Endpoint.poll(t_s)` returns `[(link_id, bytes), ...]` to send: command ACKs, requested messages
and the periodic streams due by t_s. `sim_bridge/serve.py` wraps it with UDP sockets and the wall
clock; `sim_bridge/lockstep.py` uses it in memory with the same bytes.

Semantics copied from PX4 (docs/mavlink.md has the tables). One module per job:

- `endpoint`   the facade: links, the message-id -> handler table, poll, strict mode;
- `links`      one channel: parser/encoder with MAVLink 2 signing, counters, the target-id rule;
- `streams`    PX4's stream sets and rates, SET_MESSAGE_INTERVAL, the due-time grid;
- `commands`   COMMAND_LONG / COMMAND_INT: one handler per MAV_CMD, COMMAND_ACK, STATUSTEXT reasons;
- `setpoints`  SET_POSITION_TARGET_LOCAL_NED / SET_ATTITUDE_TARGET with PX4's type_mask rules;
- `parameters` the parameter table and the PARAM_* protocol;
- `telemetry`  one builder per message sent.

PX4's ids, modes and bit tables come from arq_contracts.px4; the autopilot works in NWU/FLU and
every conversion to NED/FRD goes through the simulator's own sim_bridge.ned.
"""
from .endpoint import EndpointLog, Px4Endpoint
from .links import COMPONENT_ID, SYSTEM_ID, Link, LinkStats
from .streams import MAX_STREAM_RATE_HZ, NORMAL_RATES_HZ, ONBOARD_RATES_HZ, PROFILES

__all__ = [
    "EndpointLog", "Px4Endpoint", "COMPONENT_ID", "SYSTEM_ID", "Link", "LinkStats", "MAX_STREAM_RATE_HZ",
    "NORMAL_RATES_HZ", "ONBOARD_RATES_HZ", "PROFILES",
]
