"""The Section V-B table of docs/results.md is generated from matrix.json, not typed by hand."""
from arq_experiments.collision import matrix_markdown


def _trial(seed, contacts, sat, pitch):
    return {"seed": seed, "wall_contacts": contacts, "imu_saturated_samples": sat, "pitch_range_deg": pitch}


def test_one_cell_renders_counts_spreads_and_failed_criteria():
    cell = {"robot": "quad", "speed_m_s": 3.5, "angle_deg": 0.0, "trials": 2, "successes": 0, "successes_strict": 0,
            "a_max_m_s2": [1400.0, 1500.0], "detection_latency_ms": [8.0, 10.0], "settle_time_s": [None, None],
            "contact_speed_m_s": [3.5, 3.5], "contact_pitch_deg": [0.1, 0.3],
            "trials_detail": [_trial(0, 2, 15, [-90.0, 70.2]), _trial(1, 3, 16, [-80.0, 71.0])],
            "failures": [["P1 touched the floor", "P2 tilted to 180 deg"], ["P1 touched the floor"]],
            "failures_strict": [["S3 floor contact"], ["S3 floor contact", "S4 second wall contact"]]}
    head, rule, row = matrix_markdown({"quad_3.5_0": cell}).splitlines()
    assert head.startswith("| robot | speed [m/s] |") and rule.count("---|") == head.count("|") - 1
    cols = [c.strip() for c in row.strip("|").split("|")]
    assert cols[:6] == ["QUAD", "3.5", "+0", "0/10", "**0/2**", "0/2"]  # the paper's "fails in all trials"
    assert cols[7] == "0.2 ± 0.1" and cols[8] == "1450" and cols[9] == "9.0 ± 1.0" and cols[10] == "-"
    assert cols[11] == "-90 .. +71" and cols[12] == "15" and cols[13] == "2 x1, 3 x1"
    assert cols[14] == "P1 x2, P2 x1; S3 x2, S4 x1"
