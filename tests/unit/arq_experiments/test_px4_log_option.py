"""`arq-sim experiment collision|step|circle --px4-log DIR`: its argument handling, without PX4.

The run that writes a ULog into DIR is tests/px4/test_px4_experiment_log.py."""
from __future__ import annotations

from contextlib import contextmanager

import pytest

from arq_contracts.errors import UserError
from arq_experiments import px4_lockstep
from arq_experiments.cli import main
from arq_experiments.collision import px4_run_tag


class _Booted(UserError):
    """Raised by the fake open_px4_run where PX4 would boot: what reached it is recorded by then."""


@pytest.fixture
def fake_px4(tmp_path, monkeypatch):
    """A folder locate_px4 accepts and an open_px4_run that records its arguments instead of booting PX4."""
    root = tmp_path / "px4-build"
    (root / "bin").mkdir(parents=True)
    (root / "etc" / "init.d-posix").mkdir(parents=True)
    (root / "bin" / "px4").write_text("#!/bin/sh\nexit 1\n")
    (root / "bin" / "px4").chmod(0o755)
    (root / "bin" / "px4-alias.sh").write_text("")
    (root / "etc" / "init.d-posix" / "rcS").write_text("")
    calls: list[dict] = []

    @contextmanager
    def fake_open(robot, mission, cfg, seed=0, **kw):
        calls.append({"robot": robot, "mission": mission, "seed": seed, **kw})
        raise _Booted("PX4 would boot here")
        yield  # pragma: no cover

    monkeypatch.setattr(px4_lockstep, "open_px4_run", fake_open)
    return root, calls


@pytest.mark.parametrize("cmd", [["collision", "--robot", "arq", "--speed", "2", "--trials", "1"],
                                 ["step", "--robot", "quad"], ["circle", "--robot", "arq"]])
def test_px4_log_without_px4_is_refused_in_one_line_before_anything_is_created(cmd, tmp_path, capsys):
    keep = tmp_path / "keep"
    rc = main(["experiment", *cmd, "--px4-log", str(keep)])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "\n" not in err
    assert "--px4-log needs --autopilot px4" in err
    assert not keep.exists()


def test_an_unwritable_px4_log_is_refused_by_the_parser(tmp_path, capsys):
    blocker = tmp_path / "a-file"
    blocker.write_text("x")
    rc = main(["experiment", "collision", "--robot", "arq", "--speed", "2", "--autopilot", "px4",
               "--px4-log", str(blocker / "logs")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and "\n" not in err
    assert err.startswith("arq-sim experiment collision: error: --px4-log") and "is not a directory" in err


def test_collision_px4_log_is_created_and_each_trial_names_its_folder(fake_px4, tmp_path, capsys):
    root, calls = fake_px4
    keep = tmp_path / "keep" / "px4"
    rc = main(["experiment", "collision", "--robot", "arq", "--speed", "2", "--angle", "-45", "--seed", "5",
               "--trials", "1", "--autopilot", "px4", "--px4", str(root), "--px4-log", str(keep)])
    assert rc == 2 and "PX4 would boot here" in capsys.readouterr().err
    assert keep.is_dir()  # made before the first trial
    (call,) = calls
    assert call["mission"] == "wall" and call["seed"] == 5
    assert call["run_dir"] == str(keep) and call["run_tag"] == "px4-arq-2ms_-45deg-seed5"


def test_a_consecutive_flight_keeps_its_px4_folder_too(fake_px4, tmp_path, capsys):
    root, calls = fake_px4
    rc = main(["experiment", "collision", "--robot", "quad", "--speed", "2", "--consecutive", "3", "--trials", "1",
               "--autopilot", "px4", "--px4", str(root), "--px4-log", str(tmp_path / "keep")])
    assert rc == 2 and "PX4 would boot here" in capsys.readouterr().err
    (call,) = calls
    assert call["run_dir"] == str(tmp_path / "keep") and call["run_tag"] == "px4-quad-2ms_0deg-x3-seed0"


@pytest.mark.parametrize("mission", ["step", "circle"])
def test_free_flights_keep_their_px4_folder_under_px4_log(mission, fake_px4, tmp_path, capsys):
    root, calls = fake_px4
    rc = main(["experiment", mission, "--robot", "arq", "--seed", "2", "--autopilot", "px4", "--px4", str(root),
               "--px4-log", str(tmp_path / "keep")])
    assert rc == 2 and "PX4 would boot here" in capsys.readouterr().err
    (call,) = calls
    assert (call["mission"], call["seed"], call["run_dir"]) == (mission, 2, str(tmp_path / "keep"))
    assert (tmp_path / "keep").is_dir()


def test_without_px4_log_the_px4_folder_stays_temporary(fake_px4, capsys):
    root, calls = fake_px4
    main(["experiment", "collision", "--robot", "arq", "--speed", "2", "--trials", "1", "--autopilot", "px4",
          "--px4", str(root)])
    (call,) = calls
    assert call["run_dir"] is None


def test_run_tags_name_robot_speed_angle_and_seed():
    assert px4_run_tag("arq", 3.5, 0.0, 0) == "px4-arq-3.5ms_0deg-seed0"
    assert px4_run_tag("quad", 2.0, 15.0, 12, hits=10) == "px4-quad-2ms_15deg-x10-seed12"
