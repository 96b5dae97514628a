"""`arq-sim experiment collision --world wall|FILE`: the walls the trials fly against; `empty` is refused."""
from __future__ import annotations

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
