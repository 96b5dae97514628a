"""Where the companion's controller and recovery supervisor take their state from (`[estimation]`).

`StateSource.AUTOPILOT` (the default): the autopilot's estimate, VehicleState from LOCAL_POSITION_NED
and ATTITUDE_QUATERNION, untouched. `StateSource.MOCAP`: many labs feed the motion-capture pose to the
companion's controller directly (the paper: "reads estimated current states (p, v, psi)", "relies on
motion capture for state estimation"), so `MocapStateSelector` builds the VehicleState from

- position: the newest fresh pose of the companion's motion-capture input (companion/mocap.py);
- velocity: the pose's own velocity where the stream carries one (the simulator's stream does:
  its truth + 1 cm/s noise, the velocity a mocap host's own filter would give), else (or with
  `mocap_velocity = "difference"`) the difference of successive poses over their capture times,
  low-passed first-order at `mocap_vel_cutoff_hz` (20 Hz: a 1 mm-noise pose differenced at 200 Hz
  has ~0.28 m/s of noise, ~0.14 m/s after the filter, for 8 ms of lag);
- yaw: the pose's; tilt (roll, pitch) and body rates: the autopilot's, which its IMU measures
  (q = Rz(yaw_mocap - yaw_autopilot) * q_autopilot keeps the autopilot's tilt exactly);
- t_s: the older of the pose's arrival and the autopilot state's (so a silent autopilot still trips
  the core's stale-pose rule), t_autopilot_s: the autopilot's.

Stale mocap: while no pose has arrived for `mocap_stale_s` (EKF2's EV_MAX_INTERVAL, 0.2 s), the
autopilot's estimate is used unchanged, with a warning on each switch. That is the safe choice: it
keeps the vehicle under control on an estimate that is still being propagated (the relay's own
stale rule, EKF2_NOAID_TOUT, still withholds it once PX4 has dead-reckoned too long), where holding
the last pose would fly a frozen state. The Hall and IMU impact detectors run unchanged; they read
the same VehicleState as the controller (companion/core.py), so with "mocap" their world-frame
directions use the mocap yaw and their speed the mocap velocity.

Pure: time is passed in.
"""
from __future__ import annotations

import math
from enum import Enum
from collections.abc import Sequence

from arq_contracts.quat import qmul, qnormalize
from arq_contracts.types import VehicleState
from companion.config import EstimationConfig
from companion.mocap import MocapPose
from companion.rotation import yaw_of


class StateSource(str, Enum):
    AUTOPILOT = "autopilot"
    MOCAP = "mocap"


def with_yaw(q_wxyz: Sequence[float], yaw_rad: float) -> tuple[float, float, float, float]:
    """q with its (ZYX) yaw replaced by yaw_rad and its tilt kept: Rz(yaw_rad - yaw(q)) * q."""
    half = 0.5 * (yaw_rad - yaw_of(q_wxyz))
    return qnormalize(qmul((math.cos(half), 0.0, 0.0, math.sin(half)), tuple(q_wxyz)))


class MocapStateSelector:
    """`select(t_s, poses, autopilot)` -> (the VehicleState for the core, warnings), once per cycle.

    poses: the fresh poses the motion-capture relay forwarded this cycle (oldest first); autopilot:
    the autopilot's VehicleState of this cycle (None: none). See the module docstring.
    """

    def __init__(self, cfg: EstimationConfig):
        self.cfg = cfg
        self.pose: MocapPose | None = None  # the newest fresh pose
        self.vel_nwu_m_s: tuple[float, float, float] | None = None  # its velocity (stream or filtered difference)
        self._diff_vel: tuple[float, float, float] | None = None
        self.attitude: VehicleState | None = None  # the newest autopilot state (tilt, body rates)
        self.on_mocap = False  # the last selection used the motion capture
        self.fallbacks = 0  # switches to the autopilot's estimate after the mocap was used

    def _observe(self, p: MocapPose) -> None:
        prev = self.pose
        self.pose = p
        t_now = p.t_capture_s if p.t_capture_s is not None else p.t_s
        if prev is not None:
            t_prev = prev.t_capture_s if prev.t_capture_s is not None else prev.t_s
            dt = t_now - t_prev
            if dt > 0.0:
                raw = tuple((a - b) / dt for a, b in zip(p.pos_nwu_m, prev.pos_nwu_m))
                if self._diff_vel is None or dt > self.cfg.mocap_stale_s:
                    self._diff_vel = raw  # the first difference, or the first after a gap: no history to filter
                else:
                    alpha = dt / (dt + 1.0 / (2.0 * math.pi * self.cfg.mocap_vel_cutoff_hz))
                    self._diff_vel = tuple(v + alpha * (r - v) for v, r in zip(self._diff_vel, raw))
        if self.cfg.mocap_velocity == "stream" and p.vel_nwu_m_s is not None:
            self.vel_nwu_m_s = tuple(p.vel_nwu_m_s)
        else:
            self.vel_nwu_m_s = self._diff_vel

    def select(self, t_s: float, poses: Sequence[MocapPose],
               autopilot: VehicleState | None) -> tuple[VehicleState | None, list[str]]:
        for p in poses:
            self._observe(p)
        if autopilot is not None:
            self.attitude = autopilot
        warnings: list[str] = []
        p, att = self.pose, self.attitude
        fresh = (p is not None and att is not None and self.vel_nwu_m_s is not None
                 and t_s - p.t_s <= self.cfg.mocap_stale_s)
        if fresh != self.on_mocap:
            if fresh:
                warnings.append("state from motion capture (position, velocity, yaw; tilt and rates from the autopilot)"
                                + (" again" if self.fallbacks else ""))
            else:
                self.fallbacks += 1
                age = "no pose yet" if p is None else f"no pose for {t_s - p.t_s:.2f} s"
                warnings.append(f"motion capture stale ({age}): flying on the autopilot's estimate")
            self.on_mocap = fresh
        if not fresh:
            return autopilot, warnings
        return VehicleState(
            t_s=min(p.t_s, att.t_s),
            pos_nwu_m=tuple(float(c) for c in p.pos_nwu_m),
            vel_nwu_m_s=tuple(float(c) for c in self.vel_nwu_m_s),
            q_wxyz=with_yaw(att.q_wxyz, yaw_of(p.q_wxyz)),
            omega_flu_rad_s=att.omega_flu_rad_s,
            t_autopilot_s=att.t_autopilot_s,
        ), warnings
