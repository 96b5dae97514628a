"""`arq-sim experiment ... --autopilot px4`: the same seeded trial, scored by the same code, on real PX4."""
import json

import pytest

from arq_experiments.cli import main as sim_main

pytestmark = [pytest.mark.px4, pytest.mark.slow]


def test_collision_trial_on_px4(px4_build, capsys):
    rc = sim_main(["experiment", "collision", "--robot", "arq", "--speed", "2", "--angle", "0", "--trials", "1",
                   "--autopilot", "px4", "--px4", str(px4_build.root), "--json"])
    out = capsys.readouterr().out
    assert rc == 0 and out.count("\n") == 1
    d = json.loads(out)
    assert d["autopilot"] == "px4" and d["robot"] == "arq" and d["trials"] == 1
    assert 0 <= d["detection_latency_ms"][0] <= 20  # Hall detection, as with the emulated autopilot
    assert 200 < d["a_max_m_s2"][0] < 500  # the same physics: ~330 m/s^2 at 2 m/s head-on


def test_experiment_px4_with_a_wrong_folder_is_one_line(tmp_path, capsys):
    rc = sim_main(["experiment", "step", "--robot", "quad", "--autopilot", "px4", "--px4", str(tmp_path)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "no executable bin/px4" in err and "\n" not in err
