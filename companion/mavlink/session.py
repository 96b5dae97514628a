"""The offboard session with PX4, without a transport: messages in, messages out, time passed in.

`OffboardSession` is what sits between the MAVLink bytes and CompanionCore, shared by the real-time
shell (companion/runtime.py over pymavlink sockets/serial) and the lockstep runner
(arq_experiments/runner.py over in-memory bytes), so both exercise the same protocol code:

- folds incoming messages into TelemetryState (pose, attitude, IMU, mode, armed, landed),
  remembers when the autopilot was last heard (link-loss detection);
- turns CoreOutputs into SET_ATTITUDE_TARGET / SET_POSITION_TARGET_LOCAL_NED and the core's requests
  into COMMAND_LONGs (DO_SET_MODE with PX4's main/sub encoding, ARM_DISARM);
- tracks each command until its COMMAND_ACK: retries after `command_timeout_s` (3 attempts, as
  MAVSDK does), and records a refusal (DENIED, FAILED, ...) or a missing ACK in `failures`;
- emits the companion's 1 Hz heartbeat and the SET_MESSAGE_INTERVAL requests for the streams.
`mav` is a pymavlink MAVLink object used only to *build* messages.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

from arq_contracts.px4 import MavCmd, MavResult
from companion.config import CompanionConfig
from companion.mavlink import codec
from arq_contracts.types import CoreInputs, CoreOutputs, HallLinkCounts, ImuSample, Request, StampedHallFrame

if TYPE_CHECKING:
    from pymavlink.dialects.v20 import common as mavlink2

MAV_RESULT = {int(r): r.name for r in MavResult}
_REQUEST_MODE = {Request.OFFBOARD: "OFFBOARD", Request.LAND: "LAND", Request.HOLD: "HOLD"}
MAX_ATTEMPTS = 3


@dataclass
class _Pending:
    label: str
    msg: object
    t_sent_s: float
    attempts: int


class OffboardSession:
    def __init__(self, mav, config: CompanionConfig):
        self.mav = mav
        self.cfg = config
        self.tel = codec.TelemetryState()
        self.ts = config.link.target_system
        self.tc = config.link.target_component
        self.pending: dict[int, _Pending] = {}
        self.failures: list[str] = []
        self.acked: list[tuple[str, str]] = []
        self._t_heartbeat = -1e9
        self._imu: list[ImuSample] = []
        self.autopilot_seen = False

    # ---- incoming -------------------------------------------------------------------------------
    def receive(self, t_s: float, msg: mavlink2.MAVLink_message) -> None:
        kind = msg.get_type()
        if kind == "BAD_DATA":
            return
        if msg.get_srcSystem() != self.ts:
            return  # another vehicle or a ground station
        if kind == "HEARTBEAT":
            if not codec.is_autopilot_heartbeat(msg):
                return
            self.autopilot_seen = True
        imu = self.tel.update(t_s, msg)
        if imu is not None:
            self._imu.append(imu)
        if kind == "COMMAND_ACK":
            self._on_ack(t_s, msg)

    def _on_ack(self, t_s: float, msg) -> None:
        p = self.pending.get(msg.command)
        if p is None:
            return
        result = MAV_RESULT.get(msg.result, str(msg.result))
        if result == "IN_PROGRESS":
            return
        del self.pending[msg.command]
        self.acked.append((p.label, result))
        if result != "ACCEPTED":
            self.failures.append(f"autopilot refused {p.label} (MAV_RESULT_{result})")
            return
        # PX4 acknowledges a mode switch or an arming once it is done (MAVSDK treats the ACK as
        # success): reflect it now rather than at the next 1 Hz heartbeat, which confirms or corrects it.
        if p.label.startswith("mode "):
            self.tel.mode = p.label[5:]
        elif p.label in ("arm", "disarm"):
            self.tel.armed = p.label == "arm"
        if self.tel.t_status_s is not None:
            self.tel.t_status_s = t_s

    def inputs(self, hall: tuple[StampedHallFrame, ...] = (), hall_link: HallLinkCounts | None = None) -> CoreInputs:
        """CoreInputs from everything received since the previous call (IMU samples drained)."""
        imu, self._imu = tuple(self._imu), []
        return CoreInputs(hall=tuple(hall), imu=imu, vehicle=self.tel.vehicle(), status=self.tel.status(),
                          hall_link=hall_link)

    def link_lost(self, t_s: float) -> bool:
        """True once the autopilot has been silent for link_loss_s (False before it was ever heard)."""
        last = self.tel.t_last_s
        return last is not None and t_s - last > self.cfg.link.link_loss_s

    # ---- outgoing -------------------------------------------------------------------------------
    def stream_requests(self) -> list:
        rate = self.cfg.link.telemetry_hz
        msgs = [codec.encode_message_interval(self.mav, mid, rate, self.ts, self.tc) for mid in codec.STREAM_IDS.values()]
        msgs += [codec.encode_message_interval(self.mav, mid, 10.0, self.ts, self.tc)
                 for mid in codec.SLOW_STREAM_IDS.values()]
        return msgs

    def command(self, t_s: float, label: str, msg: mavlink2.MAVLink_command_long_message
                ) -> mavlink2.MAVLink_command_long_message:
        """Track a COMMAND_LONG until acknowledged (a newer one with the same id replaces it).

        The core re-requests an action it still wants; a re-request of the same, still unacknowledged
        command continues its attempt count (else the core's own retries would reset the limit
        forever and a silent autopilot would never be reported).
        """
        prev = self.pending.get(msg.command)
        attempts = prev.attempts + 1 if prev is not None and prev.label == label else 1
        msg.confirmation = min(attempts - 1, 255)
        self.pending[msg.command] = _Pending(label, msg, t_s, attempts)
        if attempts > MAX_ATTEMPTS:
            del self.pending[msg.command]
            self.failures.append(f"autopilot did not acknowledge {label} ({MAX_ATTEMPTS} attempts)")
        return msg

    def request_message(self, t_s: float, req: Request) -> mavlink2.MAVLink_command_long_message:
        if req in _REQUEST_MODE:
            mode = _REQUEST_MODE[req]
            return self.command(t_s, f"mode {mode}", codec.encode_set_mode(self.mav, mode, self.ts, self.tc))
        if req is Request.NAV_LAND:
            # land where it is: NaN yaw/position = PX4's (and MAVSDK action.land()'s) "current"
            nan = float("nan")
            return self.command(t_s, "nav_land", self.mav.command_long_encode(
                self.ts, self.tc, MavCmd.NAV_LAND, 0, 0.0, 0.0, 0.0, nan, nan, nan, nan))
        arm = req is Request.ARM
        return self.command(t_s, "arm" if arm else "disarm", codec.encode_arm(self.mav, arm, self.ts, self.tc))

    def apply(self, t_s: float, out: CoreOutputs, stream: bool = True) -> list:
        """Messages for one core output: the setpoint (unless `stream` is off) and its requests."""
        msgs = []
        if stream and out.attitude is not None:
            msgs.append(codec.encode_attitude_target(self.mav, out.attitude, self.cfg.vehicle.max_total_thrust_N,
                                                     self.ts, self.tc))
        elif stream and out.position is not None:
            msgs.append(codec.encode_position_target(self.mav, out.position, self.ts, self.tc))
        for req in out.requests:
            msgs.append(self.request_message(t_s, req))
        return msgs

    def due(self, t_s: float) -> list:
        """Heartbeat (1 Hz) and command retries that are due at t_s."""
        msgs = []
        if t_s - self._t_heartbeat >= 1.0:
            self._t_heartbeat = t_s
            msgs.append(codec.encode_heartbeat(self.mav))
        for cmd_id, p in list(self.pending.items()):
            if t_s - p.t_sent_s >= self.cfg.link.command_timeout_s:
                if p.attempts >= MAX_ATTEMPTS:
                    del self.pending[cmd_id]
                    self.failures.append(f"autopilot did not acknowledge {p.label} ({MAX_ATTEMPTS} attempts)")
                    continue
                p.attempts += 1
                p.t_sent_s = t_s
                p.msg.confirmation = p.attempts - 1
                msgs.append(p.msg)
        return msgs
