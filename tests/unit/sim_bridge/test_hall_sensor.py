"""The simulator's own Hall sensor model against known vectors, computed here independently.

The reference numbers come from the closed form evaluated with mpmath at 30 digits (literals below),
from a numerical Biot-Savart integral over the magnet's equivalent surface current (scipy.quad), and
from docs/hall.md's table; the counts from the ATmega328P's transfer function floor(V 1024 / 5 V).
None of them uses companion code: the companion's calibration is pinned separately
(tests/unit/companion/hall/test_hall_calibration.py).
"""
import math

import numpy as np
import pytest
from scipy.integrate import quad

from sim_bridge.hall_sensor import (A1302_VOUT_HIGH_VOLTS, A1302_VOUT_LOW_VOLTS, HallSensor, Magnet, adc_counts,
                                    as_sensors, output_volts, sensor_volts)

L = 0.19  # free arm length, Table I
#: mpmath (30 digits) of B(g) = Br/2 [(g+T)/sqrt((g+T)^2+R^2) - g/sqrt(g^2+R^2)], Br 1.32 T, R 6.35 mm, T 12.7 mm,
#: and V = 2.5 V + 13 V/T * B, at the gap g = 12 mm + compression.
KNOWN = {  # compression [m]: (B [T], V [V], count)
    0.0: (0.0558551132397, 3.22611647212, 660),
    0.005: (0.0271374605402, 2.85278698702, 584),
    0.010: (0.015104969861, 2.69636460819, 552),
    0.020: (0.00606251770762, 2.5788127302, 528),
    0.030: (0.00301366720741, 2.5391776737, 520),
}


def biot_savart_on_axis_T(gap_m, br_T=1.32, radius_m=6.35e-3, length_m=12.7e-3):
    """An axial magnet is a sheet of current K = Br/mu0 around its side; each slice dz at distance z is a
    loop whose on-axis field is mu0 K dz R^2 / (2 (R^2 + z^2)^(3/2)). Sum the slices numerically."""
    val, _ = quad(lambda z: radius_m**2 / (2.0 * (radius_m**2 + z * z) ** 1.5), gap_m, gap_m + length_m,
                  epsabs=1e-15, epsrel=1e-13)
    return br_T * val


@pytest.mark.parametrize("compression_m", sorted(KNOWN))
def test_field_volts_and_counts_at_known_compressions(compression_m):
    b_ref, v_ref, count_ref = KNOWN[compression_m]
    s = HallSensor()
    gap = 0.012 + compression_m
    assert float(s.gap_m(L - compression_m)) == pytest.approx(gap, abs=1e-15)
    assert float(s.magnet.field_T(gap)) == pytest.approx(b_ref, rel=1e-10)
    assert float(s.magnet.field_T(gap)) == pytest.approx(biot_savart_on_axis_T(gap), rel=1e-9)
    v = float(s.volts(L - compression_m))
    assert v == pytest.approx(v_ref, abs=1e-10)
    assert int(adc_counts(output_volts(v))) == count_ref == math.floor(v_ref * 1024 / 5)


def test_volts_match_the_table_of_docs_hall_md():
    volts = {0: 3.23, 5: 2.85, 10: 2.70, 20: 2.58, 30: 2.54}  # docs/hall.md s.1
    s = HallSensor()
    for mm, v in volts.items():
        assert float(s.volts(L - mm * 1e-3)) == pytest.approx(v, abs=0.005)


def test_gain_is_sensitivity_times_half_the_remanence():
    assert HallSensor().gain_volts == pytest.approx(13.0 * 1.32 / 2, rel=1e-15)  # 1.3 mV/G = 13 V/T
    s = HallSensor(sensitivity_V_per_T=13.0 * 1.05)
    assert float(s.volts(L)) - 2.5 == pytest.approx(1.05 * (float(HallSensor().volts(L)) - 2.5), rel=1e-12)


def test_field_is_monotone_and_vanishes_far_away():
    m = Magnet()
    g = np.linspace(0.0, 0.2, 2001)
    b = m.field_T(g)
    assert np.all(np.diff(b) < 0)
    # at the face: Br/2 * T / sqrt(T^2 + R^2); far away: the dipole law Br R^2 T / (2 g^3)
    assert b[0] == pytest.approx(1.32 / 2 * 12.7e-3 / math.hypot(12.7e-3, 6.35e-3), rel=1e-12)
    assert float(m.field_T(0.5)) == pytest.approx(1.32 * 6.35e-3**2 * 12.7e-3 / (2 * 0.5**3), rel=0.05)


def test_output_stage_clips_to_the_a1302_swing():
    s = HallSensor()
    # magnet 1 mm from the sensor (arm 11 mm beyond free length): the field exceeds the output range
    assert float(s.volts(L + 0.011)) > 4.7
    assert float(output_volts(s.volts(L + 0.011))) == A1302_VOUT_HIGH_VOLTS == 4.7
    assert float(output_volts(0.05)) == A1302_VOUT_LOW_VOLTS == 0.2
    # the rails in counts: floor(4.7 * 204.8) = 962, floor(0.2 * 204.8) = 40 (never 0 or 1023 when healthy)
    assert adc_counts(output_volts([10.0, -1.0])).tolist() == [962, 40]


def test_quantization_edges():
    k = np.arange(1024)
    edges = k * 5.0 / 1024  # exact in binary
    assert np.array_equal(adc_counts(edges), k)
    assert np.array_equal(adc_counts(edges[1:] - 1e-9), k[1:] - 1)
    assert adc_counts([-0.1, 5.0, 7.0]).tolist() == [0, 1023, 1023]
    assert adc_counts(2.5).dtype == np.int64


def test_per_arm_spread_and_shapes():
    spread = [HallSensor(quiescent_volts=2.45), HallSensor(), HallSensor(gap_free_m=0.013), HallSensor(free_length_m=0.2)]
    sensors = as_sensors(spread)
    v = sensor_volts(sensors, np.full((3, 4), L))
    assert v.shape == (3, 4)
    assert v[0, 0] == pytest.approx(3.22611647212 - 0.05, abs=1e-10)
    assert v[0, 1] == pytest.approx(3.22611647212, abs=1e-10)
    assert v[0, 2] < v[0, 1]  # a larger gap: less field
    assert v[0, 3] == pytest.approx(KNOWN[0.010][1], abs=1e-10)  # free length 0.2 m: 10 mm compressed at 0.19 m
    assert as_sensors(None) == (HallSensor(),) * 4 and as_sensors(HallSensor(gap_free_m=0.01))[3].gap_free_m == 0.01
    with pytest.raises(ValueError):
        as_sensors([HallSensor()] * 3)
    with pytest.raises(ValueError):
        HallSensor(gap_free_m=-1e-3)
    with pytest.raises(ValueError):
        Magnet(remanence_T=float("nan"))
