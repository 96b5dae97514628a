"""Progress of `arq-sim experiment collision|step|circle`: one INFO line on stderr per trial (log records, -v/-q),
nothing added to stdout (--json stays one JSON object)."""
from __future__ import annotations

import json
import re

import pytest

from arq_experiments import collision
from arq_experiments.cli import main as sim_main
from arq_experiments.collision import PAPER_LIKE, STRICT, Criterion, Trial


@pytest.mark.slow
def test_collision_logs_one_progress_line_per_trial_and_json_stays_alone_on_stdout(capsys):
    rc = sim_main(["experiment", "collision", "--robot", "arq", "--speed", "2", "--angle", "0", "--trials", "1",
                   "--json"])
    cap = capsys.readouterr()
    assert rc == 0 and cap.out.count("\n") == 1 and json.loads(cap.out)["successes"] == 1
    (line,) = cap.err.strip().splitlines()
    assert re.fullmatch(r"trial 1/1: arq 2 m/s 0 deg seed 0: success \(paper-like\), strict success, \d+\.\d s", line)


def test_step_logs_its_one_flight(capsys):
    rc = sim_main(["experiment", "step", "--robot", "quad", "--json"])
    cap = capsys.readouterr()
    assert rc == 0 and set(json.loads(cap.out)) == {"rise_time_s", "mse_m", "autopilot"}
    (line,) = cap.err.strip().splitlines()
    assert re.fullmatch(r"step 1/1: quad seed 0: flown to stage hover_post, \d+\.\d s simulated, \d+\.\d s", line)


def _floor_trial(robot, speed, angle, seed, **_):
    """A scored trial as run_trial returns it, without the flight: it touched the floor (P1, S3)."""
    return Trial(seed=seed, success=False, reasons=["P1 touched the floor 0.54 s after the contact"],
                 success_strict=False, reasons_strict=["S3 floor contact"], contact_t_s=5.0,
                 criteria={c: c not in (Criterion.P1_NO_FLOOR, Criterion.S3_NO_FLOOR) for c in PAPER_LIKE + STRICT})


@pytest.mark.parametrize("quiet, lines", [([], 2), (["-q"], 0)])
def test_quiet_silences_the_progress_lines(quiet, lines, monkeypatch, capsys):
    monkeypatch.setattr(collision, "run_trial", _floor_trial)
    rc = sim_main(["experiment", "collision", "--robot", "arq", "--speed", "2", "--angle", "-45", "--trials", "2",
                   "--seed", "7", "--json", *quiet])
    cap = capsys.readouterr()
    assert rc == 0 and json.loads(cap.out)["trials"] == 2
    err = cap.err.strip().splitlines()
    assert len(err) == lines
    for k, line in enumerate(err):
        assert re.fullmatch(rf"trial {k + 1}/2: arq 2 m/s -45 deg seed {7 + k}: fail P1 \(paper-like\), "
                            r"strict fail S3, \d+\.\d s", line)
