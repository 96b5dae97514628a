"""`arq-sim experiment collision --autopilot px4 --px4-log DIR`: the trial's PX4 run folder stays, ULog included.

The PX4 takes an instance index in 20..29: clear of the other PX4 tests' 0..9 and of test_px4_sweep's 30..39."""
import functools
import json

import pytest

from arq_experiments import px4_lockstep
from arq_experiments.cli import main as sim_main
from sim_bridge.px4sitl.session import Px4SitlConfig
from sim_bridge.px4sitl.ulog import read_topic

pytestmark = [pytest.mark.px4, pytest.mark.slow]

INSTANCES = (20, 29)


def test_px4_log_keeps_the_trials_console_and_ulog(px4_build, tmp_path, capsys, monkeypatch):
    # the command has no instance option: pin this test's PX4 to its own range where open_px4_run builds its config
    monkeypatch.setattr(px4_lockstep, "Px4SitlConfig", functools.partial(Px4SitlConfig, instances=INSTANCES))
    keep = tmp_path / "px4keep"
    rc = sim_main(["experiment", "collision", "--robot", "arq", "--speed", "2", "--trials", "1", "--autopilot", "px4",
                   "--px4", str(px4_build.root), "--px4-log", str(keep), "--json"])
    out = capsys.readouterr().out
    assert rc == 0 and out.count("\n") == 1
    d = json.loads(out)
    assert d["autopilot"] == "px4" and d["trials_detail"][0]["wall_contacts"] >= 1
    (run,) = keep.iterdir()  # one folder per trial
    assert run.name.endswith("-px4-arq-2ms_0deg-seed0")
    assert "Ready for takeoff" in (run / "px4.log").read_text(errors="replace")
    ulogs = sorted(run.glob("*.ulg"))
    assert ulogs, f"no ULog in {sorted(p.name for p in run.iterdir())}"
    # pyulog reads it, and the flight is in it: PX4's ground truth (our physics) reaches the 2 m/s approach
    gt = read_topic(ulogs[-1], "vehicle_local_position_groundtruth", ("vx",))
    assert len(gt["t_s"]) > 100 and gt["vx"].max() > 1.5
