"""`arq-sim experiment collision --world wall|FILE`: the walls the trials fly against; `empty` is refused."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from arq_experiments.cli import main
from arq_experiments.collision import run_trial
from sim_bridge.world_option import resolve_world


def test_world_empty_is_refused_in_one_line(capsys):
    rc = main(["experiment", "collision", "--robot", "quad", "--speed", "2", "--trials", "1", "--world", "empty"])
    err = capsys.readouterr().err
    assert rc == 2 and len(err.strip().splitlines()) == 1
    assert "needs a wall" in err


@pytest.mark.slow
def test_a_walls_file_is_what_the_trial_flies_against(tmp_path):
    same = tmp_path / "paper.toml"
    same.write_text('[[wall]]\nname = "wall"\nnormal_nwu = [1, 0, 0]\noffset_m = 2.75\n')
    far = tmp_path / "far.toml"
    far.write_text('[[wall]]\nname = "wall"\nnormal_nwu = [1, 0, 0]\noffset_m = 6.0\n')
    default = run_trial("quad", 2.0, 0.0, seed=3)
    from_file = run_trial("quad", 2.0, 0.0, seed=3, world=resolve_world(str(same)))
    assert from_file.success == default.success and from_file.a_max_m_s2 == default.a_max_m_s2
    moved = run_trial("quad", 2.0, 0.0, seed=3, world=resolve_world(str(far)))
    assert "no wall contact" in moved.reasons and moved.a_max_m_s2 != default.a_max_m_s2


DOCS_WORLDS = Path(__file__).resolve().parents[2] / "docs" / "worlds"


def _fly_arq_into(capsys, world: Path) -> dict:
    """One seeded ARQ trial at 2 m/s, 0 deg through `arq-sim experiment collision --world FILE --json`: its
    trials_detail entry (the command must exit 0)."""
    rc = main(["experiment", "collision", "--robot", "arq", "--speed", "2", "--angle", "0", "--trials", "1",
               "--world", str(world), "--json"])
    out = json.loads(capsys.readouterr().out)
    assert rc == 0
    (trial,) = out["trials_detail"]
    return trial


@pytest.mark.slow
def test_a_world_with_a_pole_and_a_finite_wall_flies_in_the_collision_experiment(capsys):
    """`arq-sim experiment collision --world docs/worlds/poles.toml`: the approach meets the pole standing 2.75 m
    ahead in line with arm 1's motor (the finite wall behind it is out of reach), and the trial is scored."""
    trial = _fly_arq_into(capsys, DOCS_WORLDS / "poles.toml")
    assert trial["wall_contacts"] >= 1 and "no wall contact" not in (trial["failure_reason"] or "")
    # one cage on a 5 cm pole is softer than two cages on the paper's wall (339 m/s^2 at 2 m/s, docs/results.md)
    assert 0.0 < trial["a_max_m_s2"] < 339.0
    assert trial["detector"] == "hall" and trial["detection_latency_ms"] < 50.0


@pytest.mark.slow
def test_a_box_in_the_approach_path_is_hit_and_the_hit_detected(capsys):
    """`arq-sim experiment collision --world docs/worlds/box.toml`: the floor and a crate whose front face stands
    where the approach ends (x = 2.75 m); the cages touch the crate and the Hall chain detects it."""
    walls = resolve_world(str(DOCS_WORLDS / "box.toml"))
    assert [(w.name, w.floor) for w in walls] == [("floor", True), ("crate", False)]  # any wall contact is the crate
    trial = _fly_arq_into(capsys, DOCS_WORLDS / "box.toml")
    assert trial["wall_contacts"] >= 1 and "no wall contact" not in (trial["failure_reason"] or "")
    # the crate's face meets the cages at the planned speed and pitch, as the paper's wall does
    assert abs(trial["contact_speed_m_s"] - 2.0) < 0.1 and abs(trial["contact_pitch_deg"]) < 2.0
    assert trial["a_max_m_s2"] > 100.0
    assert trial["detector"] == "hall" and trial["detection_latency_ms"] < 50.0
