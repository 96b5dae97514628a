"""The wall's friction law in the flight collision (`arq-sim experiment collision --friction/--wall-mu`).

With R = I the two front arms meet the wall at 45 deg: an arm shortens only if its cage slides
sideways (world y) along the wall. Isotropic Coulomb friction resists that slide; the paper's
eq. (14) (friction along world z only) leaves it free. Quad's rigid cages hit symmetrically and
barely slide, so its peak acceleration must not depend on the law.
"""
from __future__ import annotations

import pytest

from arq_contracts.errors import UserError
from arq_experiments.cli import main as sim_main
from arq_experiments.collision import run_trial, trial_walls


def _pair(robot: str):
    coulomb = run_trial(robot, 2.0, 0.0, seed=0)
    paper = run_trial(robot, 2.0, 0.0, seed=0, friction="paper")
    # friction acts only in contact: the same seed flies the same approach to the same first contact
    assert paper.contact_t_s == coulomb.contact_t_s and paper.contact_speed_m_s == coulomb.contact_speed_m_s
    assert coulomb.success and paper.success, (coulomb.reasons, paper.reasons)
    return coulomb, paper


def test_paper_friction_frees_arq_arm_compression():
    coulomb, paper = _pair("arq")
    # the free sideways slide lets the arms take the blow: clearly more compression (measured 8.6 vs
    # 1.6 mm), hence a longer stop and a lower body peak (234 vs 340 m/s^2)
    assert paper.arm_compression_mm > 2.0 * coulomb.arm_compression_mm > 0.0
    assert paper.a_max_m_s2 < 0.9 * coulomb.a_max_m_s2


def test_quad_peak_acceleration_does_not_depend_on_the_friction_law():
    coulomb, paper = _pair("quad")
    assert coulomb.arm_compression_mm is None and paper.arm_compression_mm is None  # rigid arms
    # symmetric head-on contact of rigid cages: no sideways slip for friction to act on (measured
    # difference 0.003 %); 1 % bounds any friction effect on the normal deceleration
    assert paper.a_max_m_s2 == pytest.approx(coulomb.a_max_m_s2, rel=0.01)


def test_trial_walls_change_only_the_wall():
    default = trial_walls()
    paper = trial_walls("paper", 0.3)
    floor_d, wall_d = (next(w for w in default if w.name == n) for n in ("floor", "wall"))
    floor_p, wall_p = (next(w for w in paper if w.name == n) for n in ("floor", "wall"))
    assert floor_p == floor_d and floor_d.friction_axis_nwu is None  # the floor keeps its own friction
    assert wall_d.friction_axis_nwu is None and wall_d.mu == 0.8  # Table II, isotropic
    assert wall_p.friction_axis_nwu == (0.0, 0.0, 1.0) and wall_p.mu == 0.3
    assert wall_p.with_(friction_axis_nwu=None, mu=0.8) == wall_d  # nothing else changed


@pytest.mark.parametrize("args, key", [(["--friction", "viscous"], "--friction"), (["--wall-mu", "-0.1"], "--wall-mu"),
                                       (["--wall-mu", "nan"], "--wall-mu"), (["--wall-mu", "5"], "--wall-mu")])
def test_bad_friction_options_are_one_line_errors(capsys, args, key):
    rc = sim_main(["experiment", "collision", "--robot", "arq", "--speed", "2", "--trials", "1", "--json", *args])
    cap = capsys.readouterr()
    err = cap.err.strip().splitlines()
    assert rc == 2 and cap.out == "" and len(err) == 1 and key in err[0]
    with pytest.raises(UserError):
        trial_walls(*(["viscous"] if key == "--friction" else ["coulomb", float(args[1])]))
