"""Calibration: physical model, inverse, per-count tables, fit, TOML round trip, bad files."""
import numpy as np
import pytest

from arq_contracts.errors import UserError
from companion.hall.calibration import (A1302_VOUT_HIGH_VOLTS, A1302_VOUT_LOW_VOLTS, Calibration, adc_to_volts,
                                        volts_to_adc)


def test_physical_default_is_monotone_and_within_the_sensor_swing():
    cal = Calibration.physical_default()
    l = np.linspace(cal.min_length_m, cal.free_length_m + 0.005, 500)
    v = cal.volts(l[:, None] * np.ones(4))
    assert np.all(np.diff(v[:, 0]) > 0)  # longer arm, smaller gap, larger field
    assert v.min() > A1302_VOUT_LOW_VOLTS and v.max() < A1302_VOUT_HIGH_VOLTS
    # Near Vcc/2 far away, above it at free length (south pole towards the sensor).
    assert 2.5 < v[0, 0] < 2.52 and 3.0 < cal.volts([0.19] * 4)[0] < 3.5


def test_physical_default_known_vectors():
    # mpmath (30 digits) of V = 2.5 V + 13 V/T * Br/2 [(g+T)/sqrt((g+T)^2+R^2) - g/sqrt(g^2+R^2)], Br 1.32 T,
    # R 6.35 mm, T 12.7 mm, g = 12 mm + compression (docs/hall.md s.1); the simulator's model is pinned
    # to the same numbers on its own (tests/unit/sim_bridge/test_hall_sensor.py)
    cal = Calibration.physical_default()
    known = {0.0: 3.22611647212, 0.010: 2.69636460819, 0.030: 2.5391776737}
    for compression, v in known.items():
        assert cal.volts([0.19 - compression] * 4) == pytest.approx([v] * 4, abs=1e-10)
        assert cal.deflection_m([v] * 4) == pytest.approx([compression] * 4, abs=1e-6)
    assert volts_to_adc(known[0.0]) == 660 and volts_to_adc(known[0.030]) == 520


def test_inverse_round_trips_over_the_range():
    cal = Calibration.physical_default()
    l = np.linspace(cal.free_length_m - 0.04, cal.free_length_m + 0.005, 200)[:, None] * np.ones(4)
    assert np.allclose(cal.length_m(cal.volts(l)), l, atol=2e-6)
    assert np.allclose(cal.deflection_m(cal.volts(l)), cal.free_length_m - l, atol=2e-6)


def test_adc_transfer_matches_the_atmega():
    assert volts_to_adc(0.0) == 0 and volts_to_adc(5.0) == 1023 and volts_to_adc(2.5) == 512
    assert volts_to_adc(adc_to_volts(np.arange(1024))).tolist() == list(range(1024))


def test_count_tables_resolution_falls_with_compression():
    cal = Calibration.physical_default()
    length, sigma = cal.adc_tables(noise_volts=0.005)
    assert length.shape == sigma.shape == (4, 1024)
    c_free = int(volts_to_adc(cal.volts([0.19] * 4))[0])
    c_30 = int(volts_to_adc(cal.volts([0.16] * 4))[0])
    assert abs(length[0, c_free] - 0.19) < 1e-4
    assert sigma[0, c_free] < 1e-4 < sigma[0, c_30]
    assert sigma[0, 0] == 1.0  # at the rail: uninformative


def test_fit_recovers_per_arm_parameters_from_noisy_samples():
    rng = np.random.default_rng(3)
    truth = Calibration(quiescent_volts=(2.45, 2.5, 2.55, 2.52), gain_volts=(8.0, 8.6, 9.0, 8.3),
                        gap_free_m=(0.011, 0.012, 0.013, 0.0125))
    lengths = np.array([0.19, 0.185, 0.18, 0.175, 0.17, 0.16])
    volts = truth.volts(lengths[:, None] * np.ones(4)) + rng.normal(0, 0.5e-3, (6, 4))
    fit = Calibration.fit(lengths, volts)
    assert fit.source == "fit"
    test_l = np.linspace(0.165, 0.19, 50)[:, None] * np.ones(4)
    assert np.max(np.abs(fit.length_m(truth.volts(test_l)) - test_l)) < 3e-4
    assert max(fit.fit_rms_volts) < 2e-3


def test_fit_needs_three_lengths():
    cal = Calibration.physical_default()
    l = np.array([0.19, 0.18])
    with pytest.raises(UserError, match="3 distinct"):
        Calibration.fit(l, cal.volts(l[:, None] * np.ones(4)))


def test_save_load_round_trip(tmp_path):
    cal = Calibration(quiescent_volts=(2.45, 2.5, 2.55, 2.52), gap_free_m=(0.011, 0.012, 0.013, 0.0125), source="fit")
    p = tmp_path / "cal.toml"
    cal.save(p)
    back = Calibration.load(p)
    assert back == cal
    v = np.array([[3.0, 3.1, 2.9, 3.05]])
    assert np.array_equal(back.length_m(v), cal.length_m(v))


@pytest.mark.parametrize("text, match", [
    ("gain_volts = [1, 2, 3]\nquiescent_volts = [2.5, 2.5, 2.5, 2.5]\ngap_free_m = [0.01, 0.01, 0.01, 0.01]", "gain_volts"),
    ("quiescent_volts = [2.5, 2.5, 2.5, 2.5]\ngap_free_m = [0.01, 0.01, 0.01, 0.01]", "missing key 'gain_volts'"),
    ("this is not toml", "not valid TOML"),
    ("colour = 3", "unknown key 'colour'"),
])
def test_bad_files_name_the_cause(tmp_path, text, match):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    with pytest.raises(UserError, match=match):
        Calibration.load(p)


def test_missing_file():
    with pytest.raises(UserError, match="does not exist"):
        Calibration.load("/nonexistent/arq/cal.toml")
