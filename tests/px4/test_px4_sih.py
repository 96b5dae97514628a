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
    # PX4's own position controller holds SIH within ~0.15-0.2 m; ours flies it through the same EKF2
    assert h.samples > 500 and h.max_m < 0.3
