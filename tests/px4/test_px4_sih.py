"""The unmodified companion on PX4's own SIH quadrotor (no physics of ours in the loop), real time."""
import json
import subprocess
import sys
from pathlib import Path

import pytest

from arq_experiments.px4check import hover_height_error
from sim_bridge.px4sitl.session import Px4Sih

pytestmark = [pytest.mark.px4, pytest.mark.slow]
REPO = Path(__file__).resolve().parents[2]
SIH_TOML = '[vehicle]\nrobot = "quad"\nmass_kg = 1.0\nmax_total_thrust_N = 20.0\n'  # sihsim_quadx


def test_companion_hover_mission_on_sih(px4_build, tmp_path):
    cfg = tmp_path / "sih.toml"
    cfg.write_text(SIH_TOML)
    with Px4Sih(px4_build, tmp_path / "px4", instances=(1, 9)) as sih:
        assert sih.boot_s < 30.0
        out = subprocess.run([sys.executable, "-m", "companion.cli", "run", "--mavlink",
                              f"udpin://127.0.0.1:{sih.offboard_port}", "--hall", "loop://", "--mission", "hover",
                              "--config", str(cfg), "--log", str(tmp_path / "logs"), "--json"],
                             cwd=REPO, capture_output=True, text=True, timeout=150)
    assert out.returncode == 0, out.stderr[-2000:]
    summary = json.loads(out.stdout)
    assert summary["completed"] is True
    (ulog,) = sih.process.ulogs
    h = hover_height_error(Path(summary["log_dir"]) / "signals.csv", ulog)
    # On SIH the height against the truth is the sum of two errors: the companion holding its estimate (PX4's
    # EKF2, GNSS/baro-aided here) on the setpoint, which is the companion's job and is held within PX4's own
    # controller's ~0.15-0.2 m; and EKF2's altitude error, which is PX4's and which the companion cannot see
    # (0.20 m in the runs of 2026-12-16, giving 0.30-0.32 m against the truth, with the code that had passed at
    # 0.3 m earlier that day too). The truth error must be explained by the two (up to telemetry lag).
    assert h.samples > 500
    assert h.tracking_max_m < 0.2, h
    assert h.max_m < h.tracking_max_m + h.estimator_max_m + 0.05, h
    assert h.estimator_max_m < 0.5, h  # PX4's EKF2 on SIH stays within its GNSS/baro accuracy
