"""The emulated autopilot's state estimators: which one, and the IMU-propagated one (after PX4's EKF2).

`EstimatorKind.MOCAP` (the default until issue 10's ablation) is sensors.MocapEstimator: motion capture sampled at 200 Hz and
held, body rates from the gyro. Attitude and velocity never pass through the accelerometer, so its
16 g clipping corrupts nothing.

`EstimatorKind.EKF` (the default) is `Ekf2LikeEstimator`, the structure PX4's EKF2 has when it is fed motion capture
as external vision (EKF2_EV_CTRL 15: position, velocity, yaw; no GNSS, baro or magnetometer):

- an output predictor integrates every (clipped) gyro and accelerometer sample at the IMU rate into
  attitude, velocity and position: that is what the controllers and the telemetry read;
- a 15-state error-state Kalman filter (attitude error in the world frame, velocity, position, gyro
  and accelerometer bias) runs `horizon_s` behind, on the same IMU samples, predicted every
  `predict_period_s`; motion capture frames, stamped on arrival minus EKF2_EV_DELAY, are fused there
  when the horizon passes them;
- each aid source (velocity, horizontal position, height, yaw) is gated by its innovation test ratio
  nu^2 / (gate^2 (H P H^T + R)) < 1 and, after `fusion_timeout_s` of rejections, reset to the
  measurement (at most `resets_available` times, EKF2's counter); an accelerometer axis that clipped
  gets the process noise BADACC_BIAS_PNOISE instead of EKF2_ACC_NOISE, and its bias is not learnt;
- the output predictor follows the filter with EKF2's complementary-filter corrections (attitude
  through a delta-angle correction, velocity and position with time constants EKF2_TAU_VEL/POS), and
  every reset is applied to its history as EKF2 does.

So after an impact that clips the accelerometer, the estimated velocity is off by the velocity change
the clipped samples missed, the mocap velocity and then position are rejected by their gates, and
the estimate comes back only with the reset about `horizon_s + fusion_timeout_s` later: measured on
PX4 SITL (docs/px4.md s.7, "The emulator checked against PX4"), this is what real EKF2 does in our collision trials.
Not modelled: EKF2's gravity-vector fusion (EKF2_IMU_CTRL bit 2), yaw resets, the vertical
"alternative" output filter, the sensor-offset corrections (the IMU sits at the centre of mass).

Pure: time is passed in, randomness comes from the caller's generator. Frames: world NWU, body FLU.
"""
from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from enum import Enum
from collections.abc import Sequence

import numpy as np

from arq_contracts.errors import UserError
from arq_contracts.types import GRAVITY_M_S2, ImuSample

from . import _ekf_kernels as _ek
from . import qmath as qm
from .sensors import Estimate, ImuConfig, MocapConfig, MocapEstimator


class EstimatorKind(str, Enum):
    """Which estimator the emulated autopilot runs (the value is its config/CLI name)."""

    MOCAP = "mocap"  # motion capture sampled and held (sensors.MocapEstimator)
    EKF = "ekf"  # IMU-propagated, mocap fused at a delayed horizon with gating and resets (Ekf2LikeEstimator)


@dataclass(frozen=True)
class EkfConfig:
    """Ekf2LikeEstimator's settings. Each value is PX4's (main, 2026-03-02, the build in ../shared/px4-sitl:
    its parameter defaults or EKF2 source constants), ours for PX4 (docs/deploy/px4-params.txt), or measured."""

    #: EKF2_PREDICT_US = 10000: the filter's prediction period [s]
    predict_period_s: float = 0.01
    #: delayed-horizon lag [s]: measured on PX4 SITL (ULog estimator_states, timestamp - timestamp_sample,
    #: median 0.152 s) with EKF2_DELAY_MAX at its default 200 ms
    horizon_s: float = 0.152
    #: motion capture capture-to-autopilot latency [s]: >= 5 ms (issue 9; sim_bridge/px4sitl's bridge uses 5 ms)
    ev_latency_s: float = 0.005
    #: EKF2_EV_DELAY [s]: the latency plus the mean 1 ms wait for the 500 Hz tick (as the px4 bridge sets
    #: 6.5 ms for its 4 ms grid)
    ev_delay_s: float = 0.006
    gyro_noise_rad_s: float = 0.015  # EKF2_GYR_NOISE
    accel_noise_m_s2: float = 0.35  # EKF2_ACC_NOISE
    #: BADACC_BIAS_PNOISE (EKF2 common.h): accelerometer process noise on an axis that clipped
    accel_clip_noise_m_s2: float = 4.9
    gyro_bias_noise_rad_s2: float = 0.001  # EKF2_GYR_B_NOISE
    accel_bias_noise_m_s3: float = 0.003  # EKF2_ACC_B_NOISE
    #: EV noise floors as our PX4 parameter file sets them (EKF2_EVP_NOISE, EKF2_EVV_NOISE, EKF2_EVA_NOISE;
    #: EKF2_EV_NOISE_MD 0: the larger of these and the mocap's reported 1 mm, 1 cm/s, 0.2 deg)
    ev_pos_noise_m: float = 0.01
    ev_vel_noise_m_s: float = 0.01
    ev_yaw_noise_rad: float = 0.05
    ev_pos_gate_sd: float = 5.0  # EKF2_EVP_GATE
    ev_vel_gate_sd: float = 3.0  # EKF2_EVV_GATE
    ev_yaw_gate_sd: float = 2.6  # EKF2_HDG_GATE
    #: EKF2's no_aid_timeout_max (1 s): a source rejected this long is reset to the measurement
    fusion_timeout_s: float = 1.0
    #: EKF2's _nb_ev_vel_reset_available: resets per source before it stops fusing
    resets_available: int = 5
    #: EKF2_NOAID_TOUT = 5 s: without any horizontal aiding this long the local position is invalid
    noaid_timeout_s: float = 5.0
    vel_tau_s: float = 0.25  # EKF2_TAU_VEL
    pos_tau_s: float = 0.25  # EKF2_TAU_POS
    init_att_sd_rad: float = 0.1  # EKF2_ANGERR_INIT
    init_gyro_bias_sd_rad_s: float = 0.1  # EKF2_GBIAS_INIT
    init_accel_bias_sd_m_s2: float = 0.2  # EKF2_ABIAS_INIT
    accel_bias_lim_m_s2: float = 0.4  # EKF2_ABL_LIM
    #: accelerometer bias learning is inhibited above these manoeuvre levels (EKF2_ABL_ACCLIM, _GYRLIM, _TAU)
    abl_acc_lim_m_s2: float = 25.0
    abl_gyr_lim_rad_s: float = 3.0
    abl_tau_s: float = 0.5

    def __post_init__(self) -> None:
        for name in ("predict_period_s", "gyro_noise_rad_s", "accel_noise_m_s2", "accel_clip_noise_m_s2",
                     "ev_pos_noise_m", "ev_vel_noise_m_s", "ev_yaw_noise_rad", "ev_pos_gate_sd", "ev_vel_gate_sd",
                     "ev_yaw_gate_sd", "fusion_timeout_s", "noaid_timeout_s", "vel_tau_s", "pos_tau_s",
                     "init_att_sd_rad", "init_gyro_bias_sd_rad_s", "init_accel_bias_sd_m_s2", "accel_bias_lim_m_s2",
                     "abl_tau_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise UserError(f"estimator.ekf.{name} must be a finite number > 0, got {v!r}")
        for name in ("horizon_s", "ev_latency_s", "ev_delay_s", "gyro_bias_noise_rad_s2", "accel_bias_noise_m_s3",
                     "abl_acc_lim_m_s2", "abl_gyr_lim_rad_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise UserError(f"estimator.ekf.{name} must be a finite number >= 0, got {v!r}")
        if not (isinstance(self.resets_available, int) and self.resets_available >= 0):
            raise UserError(f"estimator.ekf.resets_available must be an integer >= 0, got {self.resets_available!r}")


@dataclass(frozen=True)
class EstimatorConfig:
    """The emulated autopilot's estimator (a WorldConfig field).

    The default is the IMU-propagated EKF: measured against real PX4 SITL on the same trials (docs/px4.md s.7,
    "The emulator checked against PX4") it reproduces PX4's post-impact recovery, which the mocap-held one does not; the
    pip-only default must not be the optimistic one (issue 9). EstimatorKind.MOCAP is the emulator before."""

    kind: EstimatorKind = EstimatorKind.EKF
    ekf: EkfConfig = field(default_factory=EkfConfig)
    #: low-pass cutoff [Hz] of the body rates the controllers get (PX4's IMU_GYRO_CUTOFF, default 40 Hz;
    #: a second-order Butterworth as PX4's); None: the raw gyro, as the emulator had it
    gyro_cutoff_hz: float | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.kind, EstimatorKind):
            try:
                object.__setattr__(self, "kind", EstimatorKind(self.kind))
            except ValueError:
                raise UserError(f"estimator kind must be one of {', '.join(k.value for k in EstimatorKind)}, "
                                f"got {self.kind!r}") from None
        c = self.gyro_cutoff_hz
        if c is not None and not (isinstance(c, (int, float)) and math.isfinite(c) and c > 0):
            raise UserError(f"estimator gyro_cutoff_hz must be a number > 0 or None, got {c!r}")


def make_estimator(cfg: EstimatorConfig, mocap: MocapConfig, imu: ImuConfig,
                   rng: np.random.Generator) -> MocapEstimator | Ekf2LikeEstimator | RateFiltered:
    """The estimator `cfg` asks for (both kinds draw the mocap noise from `rng` the same way)."""
    est = MocapEstimator(mocap, rng) if cfg.kind == EstimatorKind.MOCAP else Ekf2LikeEstimator(cfg.ekf, mocap, imu, rng)
    return est if cfg.gyro_cutoff_hz is None else RateFiltered(est, cfg.gyro_cutoff_hz)


class LowPass2p:
    """Second-order Butterworth low-pass on 3-vectors (bilinear transform, PX4's LowPassFilter2p form);
    the coefficients follow the sample interval, which is the caller's control period."""

    def __init__(self, cutoff_hz: float):
        self.cutoff_hz = float(cutoff_hz)
        self._dt = -1.0
        self._c = (1.0, 0.0, 0.0, 0.0, 0.0)
        self._d1 = [0.0, 0.0, 0.0]
        self._d2 = [0.0, 0.0, 0.0]
        self._primed = False

    def _coefficients(self, dt_s: float) -> None:
        fr = 1.0 / (dt_s * self.cutoff_hz)
        ohm = math.tan(math.pi / fr)
        c = 1.0 + 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm
        b0 = ohm * ohm / c
        self._c = (b0, 2.0 * b0, b0, 2.0 * (ohm * ohm - 1.0) / c, (1.0 - 2.0 * math.cos(math.pi / 4.0) * ohm + ohm * ohm) / c)
        self._dt = dt_s

    def apply(self, x: qm.Vec, dt_s: float) -> qm.Vec:
        if dt_s <= 0.0 or self.cutoff_hz >= 0.5 / dt_s:  # no sample interval yet, or at/above Nyquist: pass through
            return x
        if dt_s != self._dt:
            self._coefficients(dt_s)
        b0, b1, b2, a1, a2 = self._c
        if not self._primed:  # start at steady state on the first input (no step from zero)
            for i in range(3):
                self._d1[i] = self._d2[i] = x[i] / (1.0 + a1 + a2)
            self._primed = True
        out = []
        for i in range(3):
            d0 = x[i] - self._d1[i] * a1 - self._d2[i] * a2
            out.append(d0 * b0 + self._d1[i] * b1 + self._d2[i] * b2)
            self._d2[i], self._d1[i] = self._d1[i], d0
        return (out[0], out[1], out[2])


class RateFiltered:
    """An estimator whose body rates pass a LowPass2p (PX4's vehicle_angular_velocity filter)."""

    def __init__(self, inner, cutoff_hz: float):
        self.inner = inner
        self.lp = LowPass2p(cutoff_hz)
        self._t: float | None = None

    def __getattr__(self, name):  # the inner estimator's diagnostics (events, resets, ...)
        return getattr(self.inner, name)

    def update(self, t_s: float, pos_nwu_m: Sequence[float], vel_nwu_m_s: Sequence[float], q_wxyz: Sequence[float],
               imu: ImuSample) -> Estimate:
        e = self.inner.update(t_s, pos_nwu_m, vel_nwu_m_s, q_wxyz, imu)
        dt = 0.0 if self._t is None else t_s - self._t
        self._t = t_s
        return Estimate(e.t_s, e.pos_nwu_m, e.vel_nwu_m_s, e.acc_nwu_m_s2, e.q_wxyz, self.lp.apply(e.omega_flu_rad_s, dt),
                        e.valid)


# --- the IMU-propagated estimator ---------------------------------------------------------------------

_G_NWU = np.array([0.0, 0.0, -GRAVITY_M_S2])
# error-state layout
_TH, _V, _P, _BG, _BA = slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12), slice(12, 15)
_N = 15
_EYE = np.eye(_N)


def _skew(v) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def _q_from_rotvec(r) -> qm.Q:
    """The unit quaternion of the rotation vector r [rad] (exact, small-angle safe)."""
    a = math.sqrt(r[0] * r[0] + r[1] * r[1] + r[2] * r[2])
    if a < 1e-9:
        return qm.qnormalize((1.0, 0.5 * r[0], 0.5 * r[1], 0.5 * r[2]))
    s = math.sin(0.5 * a) / a
    return (math.cos(0.5 * a), r[0] * s, r[1] * s, r[2] * s)


def _rot(q) -> np.ndarray:
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def _wrap_pi(a: float) -> float:
    return (a + math.pi) % (2.0 * math.pi) - math.pi


@dataclass
class _Source:
    """One aid source's fusion bookkeeping (EKF2's estimator_aid_src_* status)."""

    name: str
    last_fuse_t_s: float
    resets_left: int
    active: bool = True
    rejected: int = 0  # samples rejected by the gate, total
    test_ratio: float = 0.0  # last sample's largest per-axis test ratio


@dataclass(frozen=True)
class EstimatorEvent:
    """A reset or a stop of an aid source: t_s (the filter's delayed time), what, and the size of the step."""

    t_s: float
    source: str
    kind: str  # "reset" | "stopped" | "restarted"
    step: float  # |measurement - estimate| at the reset [m, m/s or rad]


class Ekf2LikeEstimator:
    """See the module docstring. `update(t, truth pos, vel, q, imu)` at every IMU sample (the control tick)."""

    def __init__(self, cfg: EkfConfig = EkfConfig(), mocap: MocapConfig = MocapConfig(), imu: ImuConfig = ImuConfig(),
                 rng: np.random.Generator | None = None):
        self.cfg = cfg
        self.mocap = mocap
        self._accel_range = float(imu.accel_range_m_s2)
        self.rng = rng if rng is not None else np.random.default_rng(1)
        self._period_s = 1.0 / mocap.rate_hz
        self._next_capture_s = 0.0
        self._block: list[list[float]] = []
        self._k = 0
        self._in_flight: deque = deque()  # (arrival_s, pos, vel, q) captured, not yet delivered
        self._ev: deque = deque()  # (t_sample_s, pos, vel, yaw) delivered, waiting for the horizon
        self._imu: deque = deque()  # (t_s, gyro, accel, clip(3 bools)) not yet consumed by the filter
        self._out: deque = deque()  # (t_s, q, v, p) output predictor history, for the corrections
        self.initialized = False
        self.events: list[EstimatorEvent] = []
        self.sources: dict[str, _Source] = {}
        self._last_t: float | None = None
        self._dt_imu = 0.002
        self._acc_w = (0.0, 0.0, 0.0)

    @property
    def accel_bias_flu_m_s2(self) -> tuple[float, float, float] | None:
        """The filter's accelerometer-bias estimate (body FLU, m/s^2; None before it is initialized)."""
        return tuple(self._ba) if self.initialized else None  # type: ignore[return-value]

    # --- mocap ---------------------------------------------------------------------------------
    def _noise(self) -> list[float]:
        """Nine standard normals per frame, in blocks, exactly as MocapEstimator draws them."""
        if self._k >= len(self._block):
            self._block = self.rng.normal(0.0, 1.0, (256, 9)).tolist()
            self._k = 0
        row = self._block[self._k]
        self._k += 1
        return row

    def _capture(self, t_s: float, pos, vel, q) -> tuple:
        c = self.mocap
        n = self._noise()
        p = tuple(float(pos[i]) + c.pos_noise_m * n[i] for i in range(3))
        v = tuple(float(vel[i]) + c.vel_noise_m_s * n[3 + i] for i in range(3))
        dq = (1.0, 0.5 * c.att_noise_rad * n[6], 0.5 * c.att_noise_rad * n[7], 0.5 * c.att_noise_rad * n[8])
        qq = qm.qnormalize(qm.qmul(tuple(float(x) for x in q), dq))
        self._next_capture_s = (math.floor(t_s / self._period_s + 1e-6) + 1) * self._period_s
        return p, v, qq

    # --- the cycle -----------------------------------------------------------------------------
    def update(self, t_s: float, pos_nwu_m: Sequence[float], vel_nwu_m_s: Sequence[float], q_wxyz: Sequence[float],
               imu: ImuSample) -> Estimate:
        cfg = self.cfg
        if t_s + 1e-9 >= self._next_capture_s:
            frame = self._capture(t_s, pos_nwu_m, vel_nwu_m_s, q_wxyz)
            if not self.initialized:
                self._initialize(t_s, frame)
            self._in_flight.append((t_s + cfg.ev_latency_s, *frame))
        while self._in_flight and self._in_flight[0][0] <= t_s + 1e-9:  # delivered: stamped on arrival - EV delay
            _, p, v, q = self._in_flight.popleft()
            self._ev.append((t_s - cfg.ev_delay_s, p, v, qm.yaw_of(q)))
        gyro = tuple(float(x) for x in imu.gyro_flu_rad_s)
        accel = tuple(float(x) for x in imu.accel_flu_m_s2)
        r = self._accel_range * (1.0 - 1e-9)
        clip = (abs(accel[0]) >= r, abs(accel[1]) >= r, abs(accel[2]) >= r)
        dt = 0.0 if self._last_t is None else t_s - self._last_t
        self._last_t = t_s
        if dt > 0.0:
            self._dt_imu = dt
        self._predict_output(t_s, dt, gyro, accel)
        self._imu.append((t_s, gyro, accel, clip))
        self._run_filter(t_s)
        bg = self._bg
        omega = (gyro[0] - bg[0], gyro[1] - bg[1], gyro[2] - bg[2])
        valid = t_s - max(self.sources["vel"].last_fuse_t_s, self.sources["pos"].last_fuse_t_s) <= cfg.noaid_timeout_s + cfg.horizon_s
        return Estimate(t_s, self._p_o, self._v_o, self._acc_w, self._q_o, omega, valid)

    def _initialize(self, t_s: float, frame: tuple) -> None:
        """Start from the first mocap frame (the robot rests on the ground while PX4 boots and aligns)."""
        cfg = self.cfg
        p, v, q = frame
        # the filter's state, plain floats (the per-sample path); P is the 15 x 15 error covariance
        self._q, self._v, self._p = q, list(v), list(p)
        self._bg = [0.0, 0.0, 0.0]
        self._ba = [0.0, 0.0, 0.0]
        self._q_o, self._v_o, self._p_o = q, tuple(v), tuple(p)
        # output history: (t, q, v - shift, p - shift); a correction of the whole history is a change of the
        # shift (EKF2 adds it to every entry), so an entry's value is its stored one plus the current shift
        self._shift_v = [0.0, 0.0, 0.0]
        self._shift_p = [0.0, 0.0, 0.0]
        self._out.append((t_s, q, tuple(v), tuple(p)))
        var = np.zeros(_N)
        var[_TH] = cfg.init_att_sd_rad ** 2
        var[_V] = cfg.ev_vel_noise_m_s ** 2
        var[_P] = cfg.ev_pos_noise_m ** 2
        var[_BG] = cfg.init_gyro_bias_sd_rad_s ** 2
        var[_BA] = cfg.init_accel_bias_sd_m_s2 ** 2
        self.P = np.diag(var)
        self._t_f = t_s  # the filter's (delayed) time
        self._acc_dt = 0.0  # IMU time accumulated since the last covariance prediction
        self._acc_f = [0.0, 0.0, 0.0]
        self._acc_clip = [False, False, False]
        self._inhibit = np.zeros(_N)  # 1: the state's gain is zeroed (EKF2's inhibited accelerometer-bias axes)
        self._ba_var_saved = [0.0, 0.0, 0.0]  # an inhibited axis's variance, reinstated on release
        self._dt_filter = cfg.predict_period_s
        self._ang_rate_filt = 0.0
        self._accel_mag_filt = 0.0
        self._delta_ang_corr = (0.0, 0.0, 0.0)
        self._vel_err_int = [0.0, 0.0, 0.0]
        self._pos_err_int = [0.0, 0.0, 0.0]
        self.sources = {n: _Source(n, t_s, cfg.resets_available) for n in ("vel", "pos", "hgt", "yaw")}
        self.initialized = True

    # --- output predictor (current time) -------------------------------------------------------
    def _predict_output(self, t_s: float, dt: float, gyro, accel) -> None:
        if dt <= 0.0:
            return
        bg, ba, corr = self._bg, self._ba, self._delta_ang_corr
        da = ((gyro[0] - bg[0]) * dt + corr[0], (gyro[1] - bg[1]) * dt + corr[1], (gyro[2] - bg[2]) * dt + corr[2])
        q = qm.qnormalize(qm.qmul(self._q_o, _q_from_rotvec(da)))
        f = qm.qrotate(q, (accel[0] - ba[0], accel[1] - ba[1], accel[2] - ba[2]))
        acc = (f[0], f[1], f[2] - GRAVITY_M_S2)
        v0 = self._v_o
        v = (v0[0] + acc[0] * dt, v0[1] + acc[1] * dt, v0[2] + acc[2] * dt)
        p0 = self._p_o
        p = (p0[0] + 0.5 * (v0[0] + v[0]) * dt, p0[1] + 0.5 * (v0[1] + v[1]) * dt, p0[2] + 0.5 * (v0[2] + v[2]) * dt)
        self._q_o, self._v_o, self._p_o, self._acc_w = q, v, p, acc
        sv, sp = self._shift_v, self._shift_p
        self._out.append((t_s, q, (v[0] - sv[0], v[1] - sv[1], v[2] - sv[2]), (p[0] - sp[0], p[1] - sp[1], p[2] - sp[2])))

    def _shift_output(self, dv, dp) -> None:
        """Add dv, dp to the whole output history and to the current output (EKF2's buffer corrections)."""
        sv, sp = self._shift_v, self._shift_p
        for i in range(3):
            sv[i] += dv[i]
            sp[i] += dp[i]
        vo, po = self._v_o, self._p_o
        self._v_o = (vo[0] + dv[0], vo[1] + dv[1], vo[2] + dv[2])
        self._p_o = (po[0] + dp[0], po[1] + dp[1], po[2] + dp[2])

    # --- the filter (delayed horizon) ----------------------------------------------------------
    def _run_filter(self, t_s: float) -> None:
        cfg = self.cfg
        horizon_t = t_s - cfg.horizon_s
        while self._imu and self._imu[0][0] <= horizon_t + 1e-9:
            t_k, gyro, accel, clip = self._imu.popleft()
            dt = t_k - self._t_f
            if dt <= 0.0:
                continue
            self._t_f = t_k
            self._predict_state(dt, gyro, accel, clip)
            if self._acc_dt >= cfg.predict_period_s - 1e-9:
                self._predict_covariance()
                self._fuse_ev()
                self._correct_output()

    def _predict_state(self, dt: float, gyro, accel, clip) -> None:
        bg, ba = self._bg, self._ba
        w0, w1, w2 = gyro[0] - bg[0], gyro[1] - bg[1], gyro[2] - bg[2]
        a = (accel[0] - ba[0], accel[1] - ba[1], accel[2] - ba[2])
        q = qm.qnormalize(qm.qmul(self._q, _q_from_rotvec((w0 * dt, w1 * dt, w2 * dt))))
        self._q = q
        f = qm.qrotate(q, a)
        v, p = self._v, self._p
        for i in range(3):
            v_new = v[i] + (f[i] - (GRAVITY_M_S2 if i == 2 else 0.0)) * dt
            p[i] += 0.5 * (v[i] + v_new) * dt
            v[i] = v_new
            self._acc_f[i] += a[i] * dt
            self._acc_clip[i] = self._acc_clip[i] or clip[i]
        self._acc_dt += dt
        # EKF2's manoeuvre level for accelerometer-bias learning: a peak hold decaying with EKF2_ABL_TAU
        beta = 1.0 - min(1.0, dt / self.cfg.abl_tau_s)
        self._ang_rate_filt = max(math.sqrt(w0 * w0 + w1 * w1 + w2 * w2), beta * self._ang_rate_filt)
        self._accel_mag_filt = max(math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]), beta * self._accel_mag_filt)

    def _predict_covariance(self) -> None:
        """P <- F P F^T + Q over the accumulated interval, with EKF2's noise scaling (per-step
        standard deviations dt * noise, as PX4's d_vel_var / d_ang_var)."""
        cfg = self.cfg
        dt = self._acc_dt
        R = _rot(self._q)
        f_mean_w = R @ (np.asarray(self._acc_f) / dt)
        acc_var = np.array([(dt * (cfg.accel_clip_noise_m_s2 if c else cfg.accel_noise_m_s2)) ** 2 for c in self._acc_clip])
        self.P = _ek.predict_covariance(self.P, R, f_mean_w, dt, (dt * cfg.gyro_noise_rad_s) ** 2, acc_var,
                                        (dt * cfg.gyro_bias_noise_rad_s2) ** 2, (dt * cfg.accel_bias_noise_m_s3) ** 2)
        hi = self._accel_mag_filt > cfg.abl_acc_lim_m_s2 or self._ang_rate_filt > cfg.abl_gyr_lim_rad_s
        for i, c in enumerate(self._acc_clip):
            self._inhibit_accel_bias(i, c or hi)
        self._dt_filter = dt
        self._acc_dt = 0.0
        self._acc_f = [0.0, 0.0, 0.0]
        self._acc_clip = [False, False, False]

    def _inhibit_accel_bias(self, axis: int, inhibit: bool) -> None:
        """EKF2's inhibitAccelBiasAxis / its release: an inhibited axis's bias is uncorrelated with every
        other state and its variance held at zero (so no measurement moves it, and a zeroed gain cannot
        leave P indefinite: P - K H P with an inhibited gain is not a covariance unless the row is zero);
        the variance it had is reinstated when the axis is released."""
        k = 12 + axis
        if inhibit:
            if not self._inhibit[k]:
                self._ba_var_saved[axis] = float(self.P[k, k])
            self.P[k, :] = 0.0
            self.P[:, k] = 0.0
            self._inhibit[k] = 1.0
        elif self._inhibit[k]:
            self.P[k, k] = self._ba_var_saved[axis]
            self._inhibit[k] = 0.0

    # --- fusion --------------------------------------------------------------------------------
    def _fuse_ev(self) -> None:
        """Fuse the newest delivered mocap frame the horizon has passed (older ones are dropped, as
        EKF2's buffer does), per source: gate, fuse or count the rejection, reset on timeout."""
        frame = None
        while self._ev and self._ev[0][0] <= self._t_f + 1e-9:
            frame = self._ev.popleft()
        if frame is None:
            return
        _, p, v, yaw = frame
        cfg = self.cfg
        rv, rp = cfg.ev_vel_noise_m_s ** 2, cfg.ev_pos_noise_m ** 2
        # rows: (state index, or an H row for the heading; innovation; R), each source fused as EKF2 does
        self._source(self.sources["vel"], [(3 + i, v[i] - self._v[i], rv) for i in range(3)], cfg.ev_vel_gate_sd,
                     lambda: self._reset_vel(v))
        self._source(self.sources["pos"], [(6 + i, p[i] - self._p[i], rp) for i in range(2)], cfg.ev_pos_gate_sd,
                     lambda: self._reset_pos(p, (0, 1)))
        self._source(self.sources["hgt"], [(8, p[2] - self._p[2], rp)], cfg.ev_pos_gate_sd,
                     lambda: self._reset_pos(p, (2,)))
        R = _rot(self._q)
        yaw_est = math.atan2(R[1, 0], R[0, 0])
        self._source(self.sources["yaw"], [(self._yaw_row(R), _wrap_pi(yaw - yaw_est), cfg.ev_yaw_noise_rad ** 2)],
                     cfg.ev_yaw_gate_sd, None)
        self.P = 0.5 * (self.P + self.P.T)

    @staticmethod
    def _yaw_row(R: np.ndarray) -> np.ndarray:
        """H row of the heading (ZYX yaw, atan2(R10, R00)) against a world-frame attitude error."""
        h = np.zeros(_N)
        den = R[0, 0] ** 2 + R[1, 0] ** 2
        if den > 1e-9:
            h[0] = -R[0, 0] * R[2, 0] / den
            h[1] = -R[1, 0] * R[2, 0] / den
        h[2] = 1.0
        return h

    def _source(self, src: _Source, rows, gate_sd: float, reset) -> None:
        """Gate one source on its test ratios; fuse it (sequential scalar updates), or count the rejection
        and reset it after EKF2's timeout; a stopped source restarts as EKF2's starting conditions say."""
        P = self.P
        g2 = gate_sd * gate_sd
        ratio = 0.0
        for h, nu, r in rows:
            s = (P[h, h] if isinstance(h, int) else h @ P @ h) + r
            ratio = max(ratio, nu * nu / (g2 * s))
        src.test_ratio = ratio
        if not src.active:
            # EKF2 (ev_pos/ev_vel/ev_hgt_control) starts a stopped vision source again at the next sample whose
            # starting conditions pass (fresh, valid data: always, here), with its reset counter refilled to 5;
            # position and height start with a reset to the measurement (no GNSS), velocity only when no other
            # horizontal source is fused, else it is gated as usual. The heading (no reset) waits for a small
            # innovation. Before, a source that had used its resets stayed stopped for good unless its innovation
            # fell below 0.1 of the gate, which a position off by a metre never does: the estimate drifted.
            other_horizontal = any(self.sources[n].active for n in ("vel", "pos") if n != src.name)
            needs_reset = reset is not None and not (src.name == "vel" and other_horizontal)
            if not (ratio < 0.1 or reset is not None):
                return
            src.active, src.resets_left, src.last_fuse_t_s = True, self.cfg.resets_available, self._t_f
            self.events.append(EstimatorEvent(self._t_f, src.name, "restarted", 0.0))
            if ratio >= 0.1 and needs_reset:
                self._do_reset(src, reset, rows)
                return
        if ratio <= 1.0:
            dx = np.zeros(_N)
            for h, nu, r in rows:  # sequential: each innovation on the state the previous updates left
                self._update(h, nu - (dx[h] if isinstance(h, int) else h @ dx), r, dx)
            self._inject(dx)
            src.last_fuse_t_s = self._t_f
            return
        src.rejected += 1
        if self._t_f - src.last_fuse_t_s > self.cfg.fusion_timeout_s:
            if src.resets_left > 0 and reset is not None:
                src.resets_left -= 1
                self._do_reset(src, reset, rows)
            else:
                src.active = False
                self.events.append(EstimatorEvent(self._t_f, src.name, "stopped", 0.0))

    def _do_reset(self, src: _Source, reset, rows) -> None:
        step = math.sqrt(sum(nu * nu for _, nu, _ in rows))
        reset()
        src.last_fuse_t_s = self._t_f
        self.events.append(EstimatorEvent(self._t_f, src.name, "reset", step))

    def _update(self, h, nu: float, r: float, dx: np.ndarray) -> None:
        """One scalar measurement: h a state index (a direct measurement) or an H row. Inhibited
        accelerometer-bias gains are zeroed, as EKF2 does; P is symmetrized after the source."""
        _ek.scalar_update(self.P, _EYE[h] if isinstance(h, int) else h, r, nu, self._inhibit, dx)

    def _inject(self, dx: np.ndarray) -> None:
        d = dx.tolist()
        self._q = qm.qnormalize(qm.qmul(_q_from_rotvec(d[0:3]), self._q))
        lim = self.cfg.accel_bias_lim_m_s2
        for i in range(3):
            self._v[i] += d[3 + i]
            self._p[i] += d[6 + i]
            self._bg[i] += d[9 + i]
            self._ba[i] = min(lim, max(-lim, self._ba[i] + d[12 + i]))

    # --- resets (the filter and the output predictor's history together, as EKF2) --------------
    def _reset_vel(self, v_meas) -> None:
        dv = [v_meas[i] - self._v[i] for i in range(3)]
        self._v = [float(x) for x in v_meas]
        self.P[_V, :] = 0.0
        self.P[:, _V] = 0.0
        self.P[_V, _V] = np.eye(3) * self.cfg.ev_vel_noise_m_s ** 2
        self._shift_output(dv, (0.0, 0.0, 0.0))
        self._vel_err_int = [0.0, 0.0, 0.0]

    def _reset_pos(self, p_meas, axes: tuple[int, ...]) -> None:
        dp = [0.0, 0.0, 0.0]
        for i in axes:
            dp[i] = p_meas[i] - self._p[i]
            self._p[i] = float(p_meas[i])
            self.P[6 + i, :] = 0.0
            self.P[:, 6 + i] = 0.0
            self.P[6 + i, 6 + i] = self.cfg.ev_pos_noise_m ** 2
            self._pos_err_int[i] = 0.0
        self._shift_output((0.0, 0.0, 0.0), dp)

    def _correct_output(self) -> None:
        """EKF2's output-predictor corrections at the filter's time: a delta-angle correction towards the
        filter's attitude, and complementary-filter velocity and position corrections applied to the
        whole history (gains dt / EKF2_TAU_VEL, dt / EKF2_TAU_POS)."""
        out = self._out
        while len(out) > 1 and out[1][0] <= self._t_f + 1e-9:
            out.popleft()
        _, q_o, v_raw, p_raw = out[0]
        q_err = qm.qmul(qm.qconj(self._q), q_o)
        s = -2.0 if q_err[0] >= 0.0 else 2.0
        delay = max(self._last_t - self._t_f, self._dt_imu)
        gain = 0.5 * self._dt_imu / delay  # EKF2: tight tracking, damping ratio ~0.7 whatever the delay
        self._delta_ang_corr = (s * q_err[1] * gain, s * q_err[2] * gain, s * q_err[3] * gain)
        cfg = self.cfg
        dt = self._dt_filter
        kv, kp = dt / max(cfg.vel_tau_s, dt), dt / max(cfg.pos_tau_s, dt)
        dv, dp = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
        for i in range(3):
            v_err = self._v[i] - (v_raw[i] + self._shift_v[i])
            p_err = self._p[i] - (p_raw[i] + self._shift_p[i])
            self._vel_err_int[i] += v_err
            self._pos_err_int[i] += p_err
            dv[i] = v_err * kv + self._vel_err_int[i] * kv * kv * 0.1
            dp[i] = p_err * kp + self._pos_err_int[i] * kp * kp * 0.1
        self._shift_output(dv, dp)

    @property
    def resets(self) -> int:
        """Resets of any aid source so far."""
        return sum(1 for e in self.events if e.kind == "reset")
