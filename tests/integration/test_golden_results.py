"""Seeded golden numbers: the headline figures of docs/results.md cannot drift silently.

Values recorded from the code of 2026-12-16 (before the issue-8 restructuring), which produced the
tables of docs/results.md (Table III, the Section V-B matrix, Table IV); the collision cells and Table IV
re-pinned the same day for the EKF2-like default estimator of issue 10. A change that moves one of them
must re-pin it here, with the reason in the commit message, and update docs/results.md.
Tolerance: 3 significant digits (rel 1e-3), the precision the docs print.
"""
from __future__ import annotations

import json

import pytest

from arq_experiments.cli import main

REL = 1e-3

VALIDATE = {
    "quad": {"wall": {"cor": 0.526, "a_max_m_s2": 225.55, "deformation_mm": 13.766, "contact_time_s": 0.0308},
             "mat": {"cor": 0.603, "a_max_m_s2": 180.94, "deformation_mm": 17.714, "contact_time_s": 0.03675}},
    "arq": {"wall": {"cor": 0.45797, "a_max_m_s2": 75.999, "deformation_mm": 29.154, "contact_time_s": 0.0622},
            "mat": {"cor": 0.49971, "a_max_m_s2": 73.434, "deformation_mm": 32.050, "contact_time_s": 0.0664}},
    "c_a": {"wall": 0.46816, "mat": 0.34710},
}


def _run_json(capsys, argv: list[str]) -> dict:
    assert main(argv) == 0
    return json.loads(capsys.readouterr().out)


def _close(got: float, want: float) -> bool:
    return got == pytest.approx(want, rel=REL)


def test_validate_table_iii(capsys):
    got = _run_json(capsys, ["validate", "--json"])
    for robot in ("quad", "arq"):
        for surface in ("wall", "mat"):
            for key, want in VALIDATE[robot][surface].items():
                assert _close(got[robot][surface][key], want), (robot, surface, key, got[robot][surface][key])
    for surface, want in VALIDATE["c_a"].items():
        assert _close(got["c_a"][surface], want), (surface, got["c_a"][surface])


# Re-pinned 2026-12-16 (issue 10): the emulator's default estimator became the IMU-propagated EKF2-like one
# (measured closer to real PX4, docs/px4.md s.7). ARQ at 2 m/s now settles in 2.7 s as on
# PX4 (1.37 s before); Quad at 3.5 m/s now fails as in the paper and on PX4 (the clipped impact corrupts the
# estimate until EKF2's reset), so its settle times are None and its a_max includes the crash.
# Re-pinned again (session 3): an inhibited accelerometer-bias axis is now uncorrelated as in EKF2 (before, its
# zeroed gain left P indefinite and the filter diverged on a touchdown); ARQ settles 2.743/2.675 -> 2.731/2.683 s,
# Quad's crash a_max 1513/1419 -> 1517/1422 m/s^2; no outcome changed.
@pytest.mark.slow
@pytest.mark.parametrize("robot, speed, angle, successes, a_max, latency_ms, settle_s", [
    ("arq", 2.0, 0.0, 2, [334.20, 337.89], [3.0, 3.0], [2.731, 2.683]),
    ("quad", 3.5, 0.0, 0, [1517.36, 1421.80], [10.0, 7.0], [None, None]),
])
def test_collision_cells(capsys, robot, speed, angle, successes, a_max, latency_ms, settle_s):
    got = _run_json(capsys, ["experiment", "collision", "--robot", robot, "--speed", str(speed), "--angle", str(angle),
                             "--trials", "2", "--seed", "1", "--json"])
    assert got["successes"] == successes
    assert all(_close(g, w) for g, w in zip(got["a_max_m_s2"], a_max, strict=True)), got["a_max_m_s2"]
    assert all(_close(g, w) for g, w in zip(got["detection_latency_ms"], latency_ms, strict=True)), got["detection_latency_ms"]
    assert all(g == w if w is None else _close(g, w) for g, w in zip(got["settle_time_s"], settle_s, strict=True)), \
        got["settle_time_s"]


@pytest.mark.slow
def test_step_table_iv(capsys):
    got = _run_json(capsys, ["experiment", "step", "--robot", "arq", "--json"])
    # re-pinned with the EKF2-like default estimator (issue 10): x 0.448 -> 0.460 s, z 0.720 -> 0.728 s;
    # MSE y 0.08786 -> 0.08830 with the inhibited-axis fix (session 3)
    for axis, want in {"x": 0.460, "y": 0.468, "z": 0.728}.items():
        assert _close(got["rise_time_s"][axis], want), (axis, got["rise_time_s"])
    for axis, want in {"x": 0.08801, "y": 0.08830, "z": 0.07690}.items():
        assert _close(got["mse_m"][axis], want), (axis, got["mse_m"])
