"""Motion capture for PX4's EKF2: truth sampled at the mocap rate with noise, delivered after a latency.

Pure (time passed in, seeded randomness). The paper's robots flew on a 200 Hz motion-capture system
(Section V-A); a real pipeline (cameras, host, radio/serial to the Pixhawk) adds several ms, so a
sample captured at t_c reaches PX4 at the first bridge step >= t_c + latency_s. PX4 stamps it on
arrival, so EKF2_EV_DELAY must be the mean delivery delay (`mean_delay_s`, set by px4_params).

The same samples can instead leave as the motion-capture UDP stream (`encode_pose`, the format of
arq_contracts.mocap_wire) for the companion to forward to PX4, as on the robot (docs/px4.md).
"""
from __future__ import annotations

import math
import socket
import struct
from collections import deque
from dataclasses import dataclass
from collections.abc import Sequence

import numpy as np

from arq_contracts import mocap_wire as mw
from arq_contracts.quat import qmul, qnormalize


@dataclass(frozen=True)
class MocapStreamConfig:
    rate_hz: float = 200.0
    latency_s: float = 0.005
    pos_noise_m: float = 0.001
    att_noise_rad: float = math.radians(0.2)
    vel_noise_m_s: float = 0.01
    send_velocity: bool = True

    def mean_delay_s(self, bridge_step_s: float) -> float:
        """Mean capture-to-delivery delay when samples leave on a bridge_step_s grid."""
        period = 1.0 / self.rate_hz
        # captures at k*period, delivered at the next multiple of bridge_step_s after capture + latency
        n = 1000
        delays = [math.ceil((k * period + self.latency_s) / bridge_step_s - 1e-9) * bridge_step_s - k * period
                  for k in range(n)]
        return sum(delays) / n


@dataclass(frozen=True)
class MocapSample:
    t_capture_s: float
    pos_nwu_m: tuple[float, float, float]
    vel_nwu_m_s: tuple[float, float, float] | None
    q_wxyz: tuple[float, float, float, float]  # body FLU -> world NWU


class MocapStream:
    """`capture(t, pos, vel, q)` when a mocap frame is taken; `due(t)` -> the samples to send now."""

    def __init__(self, config: MocapStreamConfig = MocapStreamConfig(), rng: np.random.Generator | None = None):
        self.cfg = config
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.period_s = 1.0 / config.rate_hz
        self._queue: deque[MocapSample] = deque()
        self.sent = 0

    def capture(self, t_s: float, pos_nwu_m: Sequence[float], vel_nwu_m_s: Sequence[float],
                q_wxyz: Sequence[float]) -> MocapSample:
        c = self.cfg
        n = self.rng.normal(0.0, 1.0, 9).tolist()
        pos = tuple(float(pos_nwu_m[i]) + c.pos_noise_m * n[i] for i in range(3))
        vel = tuple(float(vel_nwu_m_s[i]) + c.vel_noise_m_s * n[3 + i] for i in range(3)) if c.send_velocity else None
        dq = (1.0, 0.5 * c.att_noise_rad * n[6], 0.5 * c.att_noise_rad * n[7], 0.5 * c.att_noise_rad * n[8])
        q = qnormalize(qmul(tuple(float(v) for v in q_wxyz), dq))
        s = MocapSample(float(t_s), pos, vel, q)
        self._queue.append(s)
        return s

    def due(self, t_s: float) -> list[MocapSample]:
        out = []
        while self._queue and self._queue[0].t_capture_s + self.cfg.latency_s <= t_s + 1e-9:
            out.append(self._queue.popleft())
        self.sent += len(out)
        return out


def encode_pose(sample: MocapSample, seq: int) -> bytes:
    """One pose of the motion-capture UDP stream (arq_contracts.mocap_wire; docs/px4.md)."""
    vel = sample.vel_nwu_m_s
    flags = (mw.FLAG_VELOCITY if vel is not None else 0) | mw.FLAG_SIM_CLOCK  # our capture time is sim time
    v = vel if vel is not None else (math.nan, math.nan, math.nan)
    return struct.pack(mw.POSE_FORMAT, mw.MAGIC, mw.VERSION, flags, seq % mw.SEQ_MODULO,
                       max(0, int(round(sample.t_capture_s * 1e6))), *sample.pos_nwu_m, *sample.q_wxyz, *v)


class MocapUdpPublisher:
    """Sends each pose as one datagram to `addr` (the companion's `--mocap udpin://...`); never blocks."""

    def __init__(self, addr: tuple[str, int]):
        self.addr = (str(addr[0]), int(addr[1]))
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.sent = 0
        self.dropped = 0

    def send(self, datagram: bytes) -> None:
        try:
            self.sock.sendto(datagram, self.addr)
            self.sent += 1
        except OSError:  # nobody listening yet (ICMP refused) or a full buffer: as a real mocap host, drop it
            self.dropped += 1

    def close(self) -> None:
        self.sock.close()
