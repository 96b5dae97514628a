"""Motion capture through the companion, as on the robot: poses in, ODOMETRY (VISION) out to PX4.

On the paper's robots (and in most labs, the job of MAVROS's mocap plugin) the motion-capture pose
reaches PX4 through the companion computer. `MocapRelay` does that here:

- a `MocapSource` delivers poses, each stamped with the companion's clock on arrival:
  `UdpMocapSource` (the simulator's documented UDP stream, arq_contracts.mocap_wire, docs/px4.md),
  `MotionCaptureSource` (Vicon, OptiTrack, Qualisys, VRPN, ... through the `motioncapture` package,
  the optional `mocap` extra, imported only when used) and `BytesMocapSource` (any in-memory
  datagram source: the real-PX4 lockstep harness);
- every fresh pose is forwarded at once as ODOMETRY (estimator_type VISION, LOCAL_NED pose and
  velocity), which EKF2 fuses with EKF2_EV_CTRL; PX4 stamps it on arrival (no TIMESYNC), so
  EKF2_EV_DELAY is the mocap's capture-to-PX4 delay;
- late or missing poses are handled as PX4 handles EV loss, and said so (a warning on each change,
  and the `mocap_age_s` column of signals.csv):
    * a pose more than `max_excess_delay_s` older than the newest of the same burst, or delivered
      that much later than the fastest delivery seen (when the source's clock runs at ours), or
      not newer than the last one forwarded, is dropped: PX4 would stamp it on arrival and fuse it
      at the wrong time;
    * no pose for `max_interval_s` (EKF2's EV_MAX_INTERVAL, 0.2 s): EKF2 does not (re)start vision
      fusion across such a gap; for `lost_s` (0.4 s) it stops vision fusion and dead-reckons on its
      IMU; for `dead_reckoning_s` (EKF2_NOAID_TOUT, 5 s) PX4's local position becomes invalid, and
      the companion treats its own pose as stale from then on (`pose_stale`; the core's stale-pose
      rule then acts, as without motion capture).
Pure apart from the sources' sockets and threads: time is passed in.
"""
from __future__ import annotations

import dataclasses
import math
import re
import socket
import struct
import threading
from dataclasses import dataclass
from enum import Enum
from typing import Callable, Protocol, TYPE_CHECKING
from urllib.parse import parse_qsl, urlsplit

from arq_contracts import mocap_wire as mw
from arq_contracts.errors import UserError
from companion.mavlink.frames import nwu_to_ned, q_nwu_flu_to_ned_frd

if TYPE_CHECKING:
    from pymavlink.dialects.v20 import common as mavlink2

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]
NAN = float("nan")


@dataclass(frozen=True)
class MocapPose:
    t_s: float  # companion clock, on arrival
    pos_nwu_m: Vec3
    q_wxyz: Quat  # body FLU -> lab NWU
    vel_nwu_m_s: Vec3 | None = None
    t_capture_s: float | None = None  # the source's own clock at capture (None: the source has none)
    seq: int | None = None
    #: t_capture_s runs at the companion clock's rate, so its delay can be judged (False: a
    #: simulation clock, which may run slower than the wall clock under load)
    clock_comparable: bool = True


class MocapState(str, Enum):
    NONE = "none"  # no pose yet
    OK = "ok"
    INTERMITTENT = "intermittent"  # no pose for max_interval_s: EKF2 would not start vision fusion
    LOST = "lost"  # no pose for lost_s: EKF2 has stopped vision fusion, dead-reckons on its IMU
    DEAD = "dead"  # no pose for dead_reckoning_s: PX4's local position is invalid; the pose is stale


@dataclass(frozen=True)
class MocapConfig:
    max_interval_s: float = 0.2  # PX4 EKF2 EV_MAX_INTERVAL
    lost_s: float = 0.4  # 2 x EV_MAX_INTERVAL: EKF2 stops EV fusion ("vision data stopped")
    dead_reckoning_s: float = 5.0  # EKF2_NOAID_TOUT
    max_excess_delay_s: float = 0.02  # later than the fastest delivery by more than this: dropped
    pos_std_m: float = 0.001  # ODOMETRY variances (EKF2_EV_NOISE_MD 0 uses them, floored by EKF2_EV*_NOISE)
    att_std_rad: float = math.radians(0.2)
    vel_std_m_s: float = 0.01


# ---- the UDP stream's decoder (the companion's own implementation of arq_contracts.mocap_wire) ------
def decode_pose(data: bytes, t_s: float) -> MocapPose | None:
    """One datagram -> MocapPose stamped t_s, or None if it is not a valid pose."""
    if len(data) != mw.POSE_LEN:
        return None
    magic, version, flags, seq, t_us, *v = struct.unpack(mw.POSE_FORMAT, data)
    if magic != mw.MAGIC or version != mw.VERSION:
        return None
    pos, q, vel = tuple(v[0:3]), tuple(v[3:7]), tuple(v[7:10])
    if not all(math.isfinite(c) for c in pos + q):
        return None
    n = math.sqrt(sum(c * c for c in q))
    if not 0.9 <= n <= 1.1:
        return None
    q = tuple(c / n for c in q)
    has_vel = bool(flags & mw.FLAG_VELOCITY) and all(math.isfinite(c) for c in vel)
    return MocapPose(float(t_s), pos, q, vel if has_vel else None, t_us * 1e-6, int(seq),
                     clock_comparable=not flags & mw.FLAG_SIM_CLOCK)


# ---- sources ------------------------------------------------------------------------------------
class MocapSource(Protocol):
    """Poses that arrived since the last call, oldest first, stamped on arrival; never blocks."""

    bad: int  # datagrams or frames that were not a valid pose

    def poll(self) -> list[MocapPose]:
        ...

    def close(self) -> None:
        ...


class BytesMocapSource:
    """The UDP stream's datagrams from any in-memory source (`take()` -> datagrams), stamped by `clock()`.
    same_clock: `clock` is the stream's own clock (the lockstep harness's simulated time), so the
    delays can be judged even when the stream says its clock is a simulation's."""

    def __init__(self, take: Callable[[], list[bytes]], clock: Callable[[], float], same_clock: bool = False):
        self._take = take
        self._clock = clock
        self.same_clock = same_clock
        self.bad = 0

    def poll(self) -> list[MocapPose]:
        t = self._clock()
        out = []
        for d in self._take():
            p = decode_pose(d, t)
            if p is None:
                self.bad += 1
            else:
                out.append(dataclasses.replace(p, clock_comparable=True) if self.same_clock else p)
        return out

    def close(self) -> None:
        pass


class UdpMocapSource:
    """The simulator's motion-capture UDP stream: `udpin://HOST:PORT` (listen)."""

    def __init__(self, host: str, port: int, clock: Callable[[], float]):
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self.sock.bind((host, port))
        except OSError as exc:
            self.sock.close()
            raise UserError(f"--mocap: cannot listen on udp {host}:{port} ({exc.strerror or exc})") from None
        self.sock.setblocking(False)
        self._clock = clock
        self.bad = 0

    def poll(self) -> list[MocapPose]:
        datagrams = []
        while True:
            try:
                datagrams.append(self.sock.recv(2048))
            except (BlockingIOError, InterruptedError):
                break
            except OSError:
                break
        t = self._clock()
        out = []
        for d in datagrams:
            p = decode_pose(d, t)
            if p is None:
                self.bad += 1
            else:
                out.append(p)
        return out

    def close(self) -> None:
        self.sock.close()


class MotionCaptureSource:
    """A real motion-capture system through the `motioncapture` package (pip install 'arq-stack[mocap]').

    A reader thread waits for each frame (`waitForNextFrame`) and keeps the named rigid body's pose,
    stamped with the companion's clock on arrival (the package gives no capture time, so a late
    frame cannot be told from a fresh one here; only missing frames are). The lab frame must be
    the project's: x forward (north), y left (west), z up -- calibrate the mocap's ground plane so.
    motioncapture gives no velocity: ODOMETRY then carries pose only (EKF2 fuses position and yaw).
    """

    def __init__(self, kind: str, body: str, options: dict[str, str], clock: Callable[[], float]):
        try:
            import motioncapture
        except ImportError:
            raise UserError("--mocap motioncapture://...: the motioncapture package is not installed "
                            "(pip install 'arq-stack[mocap]')") from None
        try:
            self.mc = motioncapture.connect(kind, dict(options))
        except RuntimeError as exc:
            raise UserError(f"--mocap: motioncapture cannot connect to {kind!r}: {exc}") from None
        self.body = body
        self._clock = clock
        self._lock = threading.Lock()
        self._poses: list[MocapPose] = []
        self._stop = threading.Event()
        self.bad = 0
        self._thread = threading.Thread(target=self._run, name="mocap", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                self.mc.waitForNextFrame()
                rb = self.mc.rigidBodies.get(self.body)
            except RuntimeError:
                self.bad += 1
                continue
            if rb is None:
                self.bad += 1
                continue
            p, r = rb.position, rb.rotation
            q = (float(r.w), float(r.x), float(r.y), float(r.z))
            n = math.sqrt(sum(c * c for c in q))
            pos = (float(p[0]), float(p[1]), float(p[2]))
            if not (math.isfinite(n) and 0.9 <= n <= 1.1 and all(math.isfinite(c) for c in pos)):
                self.bad += 1  # the system lost the body (NaN pose)
                continue
            with self._lock:
                self._poses.append(MocapPose(self._clock(), pos, tuple(c / n for c in q)))

    def poll(self) -> list[MocapPose]:
        with self._lock:
            out, self._poses = self._poses, []
        return out

    def close(self) -> None:
        self._stop.set()


def open_source(url: str, clock: Callable[[], float]) -> MocapSource:
    """`udpin://HOST:PORT` (the simulator's stream) or `motioncapture://TYPE/BODY?option=value&...`
    (TYPE vicon, optitrack, qualisys, vrpn, mock, ...: the motioncapture package; options as its
    connect() takes them, e.g. hostname=192.168.1.10)."""
    m = re.fullmatch(r"udpin://([^:/]*):(\d+)", url or "")
    if m:
        port = int(m.group(2))
        if not 1 <= port <= 65535:
            raise UserError(f"--mocap: port must be in 1-65535, got {port}")
        return UdpMocapSource(m.group(1) or "0.0.0.0", port, clock)
    if (url or "").startswith("motioncapture://"):
        u = urlsplit(url)
        body = u.path.strip("/")
        if not u.hostname or not body:
            raise UserError(f"--mocap: expected motioncapture://TYPE/BODY[?option=value], got {url!r}")
        return MotionCaptureSource(u.hostname, body, dict(parse_qsl(u.query)), clock)
    raise UserError(f"--mocap: unsupported URL {url!r} (use udpin://HOST:PORT or motioncapture://TYPE/BODY)")


# ---- the relay ----------------------------------------------------------------------------------
def encode_odometry(mav: mavlink2.MAVLink, pose: MocapPose, cfg: MocapConfig) -> mavlink2.MAVLink_odometry_message:
    """ODOMETRY (VISION) for EKF2: pose and velocity in LOCAL_NED, variances from cfg."""
    from pymavlink.dialects.v20 import common as M

    p = nwu_to_ned(pose.pos_nwu_m)
    q = q_nwu_flu_to_ned_frd(pose.q_wxyz)
    v = nwu_to_ned(pose.vel_nwu_m_s) if pose.vel_nwu_m_s is not None else (NAN, NAN, NAN)
    pose_cov = [0.0] * 21
    for i in (0, 6, 11):
        pose_cov[i] = cfg.pos_std_m ** 2
    for i in (15, 18, 20):
        pose_cov[i] = cfg.att_std_rad ** 2
    vel_cov = [0.0] * 21
    for i in (0, 6, 11):
        vel_cov[i] = cfg.vel_std_m_s ** 2 if pose.vel_nwu_m_s is not None else NAN
    return mav.odometry_encode(int(round(pose.t_s * 1e6)), M.MAV_FRAME_LOCAL_NED, M.MAV_FRAME_LOCAL_NED,
                               float(p[0]), float(p[1]), float(p[2]), [float(c) for c in q],
                               float(v[0]), float(v[1]), float(v[2]), NAN, NAN, NAN, pose_cov, vel_cov, 0,
                               M.MAV_ESTIMATOR_TYPE_VISION, 100)


class MocapRelay:
    """Each cycle: `step(t_s, mav)` -> (ODOMETRY messages to send, warnings); `age_s(t_s)`, `pose_stale`;
    `fresh`: the poses that step forwarded (the state source `[estimation].state_source = "mocap"` reads them)."""

    def __init__(self, source: MocapSource, cfg: MocapConfig = MocapConfig()):
        self.source = source
        self.cfg = cfg
        self.state = MocapState.NONE
        self.t_last_s: float | None = None  # arrival of the last forwarded pose
        self.forwarded = 0
        self.dropped_late = 0
        self.dropped_old = 0
        self._min_delay_s: float | None = None  # fastest arrival - capture seen (the clocks' offset + latency)
        self._last_seq: int | None = None
        self._t_warn_late = -math.inf
        self.fresh: list[MocapPose] = []  # the poses the last step forwarded (oldest first)

    def age_s(self, t_s: float) -> float | None:
        return None if self.t_last_s is None else t_s - self.t_last_s

    @property
    def pose_stale(self) -> bool:
        return self.state is MocapState.DEAD

    def _fresh(self, p: MocapPose, newest_capture_s: float | None, warnings: list[str]) -> bool:
        if p.seq is not None and self._last_seq is not None:
            if (p.seq - self._last_seq) % mw.SEQ_MODULO >= mw.SEQ_MODULO // 2 or p.seq == self._last_seq:
                self.dropped_old += 1  # a duplicate or out of order: EKF2 needs time order
                return False
        if p.t_capture_s is not None:
            # late: older than the newest pose of the same burst, or (on a clock that runs at ours)
            # delivered later than the fastest delivery seen
            excess = newest_capture_s - p.t_capture_s if newest_capture_s is not None else 0.0
            if p.clock_comparable:
                d = p.t_s - p.t_capture_s
                if self._min_delay_s is None or d < self._min_delay_s:
                    self._min_delay_s = d
                excess = max(excess, d - self._min_delay_s)
            if excess > self.cfg.max_excess_delay_s:
                self.dropped_late += 1
                if p.t_s - self._t_warn_late >= 1.0:
                    self._t_warn_late = p.t_s
                    warnings.append(f"motion capture: pose {1e3 * excess:.0f} ms late dropped ({self.dropped_late} so far;"
                                    f" PX4 stamps poses on arrival and would fuse it at the wrong time)")
                return False
        if p.seq is not None:
            self._last_seq = p.seq
        return True

    def step(self, t_s: float, mav: mavlink2.MAVLink) -> tuple[list, list[str]]:
        warnings: list[str] = []
        msgs = []
        poses = self.source.poll()
        caps = [p.t_capture_s for p in poses if p.t_capture_s is not None]
        newest = max(caps) if caps else None
        self.fresh = []
        for p in poses:
            if self._fresh(p, newest, warnings):
                self.fresh.append(p)
                msgs.append(encode_odometry(mav, p, self.cfg))
                self.forwarded += 1
                self.t_last_s = p.t_s
        self._update_state(t_s, warnings)
        return msgs, warnings

    def _update_state(self, t_s: float, warnings: list[str]) -> None:
        age = self.age_s(t_s)
        if age is None:
            return
        c = self.cfg
        new = (MocapState.DEAD if age > c.dead_reckoning_s else MocapState.LOST if age > c.lost_s
               else MocapState.INTERMITTENT if age > c.max_interval_s else MocapState.OK)
        old, self.state = self.state, new
        if new is old:
            return
        if new is MocapState.OK:
            if old is not MocapState.NONE:
                warnings.append(f"motion capture resumed (was {old.value}): PX4's EKF2 restarts vision fusion")
        elif new is MocapState.INTERMITTENT:
            warnings.append(f"motion capture: no pose for {c.max_interval_s:g} s (PX4's EKF2 does not start "
                            "vision fusion across such a gap)")
        elif new is MocapState.LOST:
            warnings.append(f"motion capture lost for {c.lost_s:g} s: PX4's EKF2 stops vision fusion and "
                            f"dead-reckons on its IMU (EKF2_NOAID_TOUT {c.dead_reckoning_s:g} s)")
        else:
            warnings.append(f"motion capture lost for {c.dead_reckoning_s:g} s: PX4's local position is no longer "
                            "valid; the companion's pose is stale")

    def close(self) -> None:
        self.source.close()
