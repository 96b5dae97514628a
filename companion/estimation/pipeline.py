"""The per-frame Hall path the companion core calls: counts -> lengths -> arm filter -> impact detector.

Pure: time comes in with the frame (`StampedHallFrame.t_s`, the host arrival stamp); the filter's
dt comes from the Nano clock (`t_us`), so USB batching does not distort rates.

Per frame:
1. Sequence/clock bookkeeping: duplicates are dropped; a gap of k frames is k - 1 missed
   measurements (the filter predicts across the Nano-clock interval, no update); a clock jump
   backwards or longer than `resync_gap_s` (Nano reset, long unplug) restarts the filter.
2. Sensor faults: a count at or beyond the rails (<= fault_low_counts or >= fault_high_counts; a
   healthy A1302 stays within 0.2..4.7 V = 41..962 counts) is never used as a measurement; after
   `fault_frames` such frames in a row the arm is flagged faulty (excluded from detection and
   direction) until `recover_frames` good frames in a row clear it, when its filter restarts.
3. Implausible values: a count whose length differs from the arm's last used one by more than an
   arm can move in the Nano-clock time between them (`max_arm_speed_m_s` * dt, plus 6 sigma of
   both counts' length noise) is not used as a measurement and is counted
   (`stats.implausible_frames`, an input of the Hall link health, hall_health.py). The bound:
   - compression: the wall stops the cage while the body flies on, so an arm is pushed in at most
     at the approach speed; [mission].wall_speed_m_s and Fig. 8 end at 6 m/s;
   - extension: Table II's arm (k_l 5e3 N/m, b_l 90 N s/m, m_a 0.05 kg) is overdamped
     (zeta = b_l / (2 sqrt(k_l m_a)) = 2.8), so the spring pushes it back out at no more than
     k_l delta / b_l = 2.2 m/s from the deepest compression the calibration covers (0.04 m);
   - x2 margin: 12 m/s, i.e. 12 mm per 1 ms frame. No clean run of the test suite comes near it
     (the fastest arm rate in a 6 m/s contact is ~3 m/s); a glitch (a loose sensor wire, a frame
     damaged in a way the CRC missed) typically jumps by hundreds of counts.
4. Filter update with per-count length and variance tables (calibration slope), then detection.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from collections.abc import Sequence

from arq_contracts.errors import require_positive
from companion.estimation.arm_filter import ArmFilter, ArmFilterConfig
from companion.estimation.impact import HallImpactDetector, ImpactConfig
from companion.hall.calibration import Calibration
from companion.hall.codec import ADC_MAX, SEQ_MODULUS, T_US_MODULUS
from arq_contracts.types import N_ARMS, ArmState, ImpactEvent, StampedHallFrame


@dataclass(frozen=True)
class PipelineConfig:
    """Hall pipeline parameters (SI units; counts are raw 10-bit ADC values)."""

    filter: ArmFilterConfig = field(default_factory=ArmFilterConfig)
    impact: ImpactConfig = field(default_factory=ImpactConfig)
    #: Sensor noise assumed for the measurement variance [V rms] (A1302 150 uV + motor/wiring pickup).
    noise_volts: float = 0.005
    #: No frame for longer than this [s]: ArmState.stale.
    stale_timeout_s: float = 0.02
    #: A Nano-clock gap longer than this [s] (or backwards) restarts the filter.
    resync_gap_s: float = 0.1
    fault_low_counts: int = 10
    fault_high_counts: int = ADC_MAX - 10
    fault_frames: int = 5
    recover_frames: int = 50
    #: Frames after a (re)start before detection is enabled (the rate estimate settles).
    warmup_frames: int = 10
    #: Fastest an arm can change length [m/s] (module docstring, item 3): faster jumps are implausible.
    max_arm_speed_m_s: float = 12.0

    def __post_init__(self) -> None:
        require_positive("noise_volts", self.noise_volts)
        require_positive("stale_timeout_s", self.stale_timeout_s)
        require_positive("resync_gap_s", self.resync_gap_s)
        require_positive("max_arm_speed_m_s", self.max_arm_speed_m_s)


@dataclass
class PipelineStats:
    frames: int = 0
    duplicates: int = 0
    missed_frames: int = 0
    restarts: int = 0
    impacts: int = 0
    implausible_frames: int = 0  # frames with at least one count no arm can reach in time (not used)


class HallPipeline:
    """pipe.update(stamped_frame, q_wxyz, vel_nwu_m_s=None, pos_nwu_m=None) -> (ArmState, ImpactEvent | None)."""

    def __init__(self, calibration: Calibration | None = None, config: PipelineConfig | None = None) -> None:
        self.cal = calibration or Calibration.physical_default()
        self.cfg = config or PipelineConfig()
        length, sigma = self.cal.adc_tables(self.cfg.noise_volts)
        self._len_lut = [list(map(float, length[j])) for j in range(N_ARMS)]
        self._var_lut = [list(map(float, sigma[j] ** 2)) for j in range(N_ARMS)]
        self._sigma_lut = [list(map(float, sigma[j])) for j in range(N_ARMS)]
        self.L = self.cal.free_length_m
        self.filter = ArmFilter(self.L, self.cfg.filter)
        self.detector = HallImpactDetector(self.cfg.impact)
        self.stats = PipelineStats()
        self._last_seq: int | None = None
        self._last_t_us: int | None = None
        self._last_t_s: float | None = None
        self._bad_run = [0] * N_ARMS
        self._good_run = [0] * N_ARMS
        self._faulty = [False] * N_ARMS
        self._state: ArmState | None = None
        self._since_start = 0
        self._nano_us = 0  # Nano clock since the first frame, unwrapped [us]
        self._last_used: list[tuple[int, int] | None] = [None] * N_ARMS  # (count, _nano_us) last used per arm

    # --- queries ------------------------------------------------------------------------------
    @property
    def faulty(self) -> tuple[bool, bool, bool, bool]:
        return tuple(self._faulty)  # type: ignore[return-value]

    def arm_state(self, t_s: float) -> ArmState:
        """The latest filtered arm state, `stale` when no frame arrived within stale_timeout_s of t_s."""
        if self._state is None:
            L = self.L
            return ArmState(t_s=t_s, length_m=(L,) * 4, rate_m_s=(0.0,) * 4, deflection_m=(0.0,) * 4,
                            stale=True, faulty=self.faulty)
        stale = (t_s - self._state.t_s) > self.cfg.stale_timeout_s
        if stale == self._state.stale:
            return self._state
        s = self._state
        return ArmState(s.t_s, s.length_m, s.rate_m_s, s.deflection_m, stale, s.faulty)

    # --- per frame ------------------------------------------------------------------------------
    def update(self, stamped: StampedHallFrame, q_wxyz: Sequence[float] = (1.0, 0.0, 0.0, 0.0),
               vel_nwu_m_s: Sequence[float] | None = None,
               pos_nwu_m: Sequence[float] | None = None) -> tuple[ArmState, ImpactEvent | None]:
        fr = stamped.frame
        cfg = self.cfg
        kf = self.filter
        if self._last_seq is not None:
            ds = (fr.seq - self._last_seq) % SEQ_MODULUS  # seq_delta, inline (per frame)
            if ds == 0:
                self.stats.duplicates += 1
                return self.arm_state(stamped.t_s), None
            dt_us = (fr.t_us - self._last_t_us) % T_US_MODULUS  # t_us_delta
            if dt_us == 0 or dt_us > cfg.resync_gap_s * 1e6:
                self._restart()
            else:
                self.stats.missed_frames += ds - 1
                kf.predict(dt_us * 1e-6)
                self._nano_us += dt_us
        self._last_seq = fr.seq
        self._last_t_us = fr.t_us
        self.stats.frames += 1

        adc = fr.adc
        lo, hi = cfg.fault_low_counts, cfg.fault_high_counts
        # per arm, with the lists held in locals (this runs for every frame, 1000 times a second)
        bad_run, good_run, faulty_arms, last_used = self._bad_run, self._good_run, self._faulty, self._last_used
        len_lut, var_lut, sigma_lut = self._len_lut, self._var_lut, self._sigma_lut
        nano_us = self._nano_us
        first = self._since_start == 0
        use = [True] * N_ARMS
        z = [0.0] * N_ARMS
        r = [0.0] * N_ARMS
        implausible = False
        for j in range(N_ARMS):
            a = adc[j]
            if a <= lo or a >= hi:
                use[j] = False
                good_run[j] = 0
                bad_run[j] += 1
                if bad_run[j] >= cfg.fault_frames:
                    faulty_arms[j] = True
                    last_used[j] = None
                continue
            bad_run[j] = 0
            if faulty_arms[j]:
                good_run[j] += 1
                if good_run[j] < cfg.recover_frames:
                    use[j] = False
                    continue
                faulty_arms[j] = False
                kf.reset_arm(j, len_lut[j][a])
            last = last_used[j]
            if last is not None and last[0] != a:  # _reachable, inline
                lut, sig = len_lut[j], sigma_lut[j]
                a0 = last[0]
                reach_m = cfg.max_arm_speed_m_s * (nano_us - last[1]) * 1e-6 + 6.0 * (sig[a] + sig[a0])
                if not abs(lut[a] - lut[a0]) <= reach_m:
                    use[j] = False
                    implausible = True
                    continue
            last_used[j] = (a, nano_us)
            z[j] = len_lut[j][a]
            r[j] = var_lut[j][a]
            if first:
                kf.reset_arm(j, z[j])  # start at the first measurement, at rest
        if implausible:
            self.stats.implausible_frames += 1
        kf.update(z, r, use)
        self._since_start += 1

        L = self.L
        lengths = tuple(kf.l)
        faulty = tuple(faulty_arms)
        if True in faulty:  # a faulty arm reads as at rest
            lengths = tuple(L if faulty[j] else lengths[j] for j in range(N_ARMS))
            rates = tuple(0.0 if faulty[j] else kf.ldot[j] for j in range(N_ARMS))
        else:
            rates = tuple(kf.ldot)
        state = ArmState(
            t_s=stamped.t_s,
            length_m=lengths,  # type: ignore[arg-type]
            rate_m_s=rates,  # type: ignore[arg-type]
            deflection_m=(L - lengths[0], L - lengths[1], L - lengths[2], L - lengths[3]),
            stale=False,
            faulty=faulty,  # type: ignore[arg-type]
        )
        self._state = state
        if self._since_start <= cfg.warmup_frames:
            return state, None
        event = self.detector.update(state, q_wxyz, vel_nwu_m_s, pos_nwu_m)
        if event is not None:
            self.stats.impacts += 1
        return state, event

    def _reachable(self, j: int, last: tuple[int, int], a: int) -> bool:
        """Can arm j get from its last used count to count `a` in the Nano time between them?"""
        a0, t0_us = last
        if a == a0:
            return True
        lut, sig = self._len_lut[j], self._sigma_lut[j]
        reach_m = self.cfg.max_arm_speed_m_s * (self._nano_us - t0_us) * 1e-6 + 6.0 * (sig[a] + sig[a0])
        return abs(lut[a] - lut[a0]) <= reach_m

    def _restart(self) -> None:
        self._last_used = [None] * N_ARMS
        self.stats.restarts += 1
        self._since_start = 0
        self.filter.reset_all(self.L)
        self.detector.reset()
