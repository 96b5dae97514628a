"""The design study: its spec, its flying order and the envelope areas (DuckDB) against counts by hand."""
from __future__ import annotations

import tomllib

import pytest

from arq_contracts.errors import UserError
from arq_experiments import sweep_design, sweep_store
from arq_experiments.grid import TrialSpec
from arq_experiments.sweep_spec import parse_spec


def test_the_spec_is_arq_over_k_l_x_b_l_and_quad_as_it_is():
    s = parse_spec(tomllib.loads(sweep_design.spec_text()))
    cells = len(sweep_design.SPEEDS_M_S) * len(sweep_design.PITCHES_DEG)
    designs = len(sweep_design.K_L_N_M) * len(sweep_design.B_L_N_S_M)
    assert len(s.trials) == (designs + 1) * len(sweep_design.FRICTIONS) * cells
    assert {t.params for t in s.trials if t.robot == "quad"} == {()}
    assert (("b_l_N_s_m", 90.0), ("k_l_N_m", 5000.0)) in {t.params for t in s.trials if t.robot == "arq"}


def test_flying_order_completes_the_baseline_and_table_ii_first():
    order = sorted(parse_spec(tomllib.loads(sweep_design.spec_text())).trials, key=sweep_design.priority)
    n = len(sweep_design.SPEEDS_M_S) * len(sweep_design.PITCHES_DEG)
    assert {(t.robot, t.friction, t.params) for t in order[:n]} == {("quad", "coulomb", ())}
    assert {t.params for t in order[n:2 * n]} == {(("b_l_N_s_m", 90.0), ("k_l_N_m", 5000.0))}
    assert all(t.friction == "coulomb" for t in order[:len(order) // 2])


def test_areas_are_the_mean_success_over_the_grid(tmp_path):
    rows = []
    for robot, prm in (("quad", ()), ("arq", (("b_l_N_s_m", 90.0), ("k_l_N_m", 5000.0))),
                       ("arq", (("b_l_N_s_m", 45.0), ("k_l_N_m", 5000.0)))):
        for v in (2.0, 3.5):
            for p in (0.0, 30.0):
                for k in (0, 1):
                    s = TrialSpec(robot, v, p, k, params=prm)
                    ok = robot == "arq" and not (prm[0][1] == 45.0 and v == 3.5) or (robot == "quad" and v == 2.0 and k == 0)
                    rows.append({**s.coords(), "seed": k, "trial_id": sweep_store.sweep_key(s, "t"), "success": ok,
                                 "success_strict": ok and p == 0.0, "error": None, "code_version": "t"})
                    old = sweep_store.sweep_key(s, "old")  # the same trial by older code: not in this study
                    rows.append({**s.coords(), "seed": k, "trial_id": old, "success": not ok, "success_strict": False,
                                 "error": None, "code_version": "old"})
    outside = TrialSpec("quad", 5.0, 0.0, 0)  # not in the study's grid: left out of the areas
    rows.append({**outside.coords(), "seed": 0, "trial_id": "x", "success": True, "success_strict": True, "error": None,
                 "code_version": "t"})
    sweep_store.write_part(tmp_path, rows)
    got = {(r["robot"], r["b_l"]): r for r in sweep_design.analyse(str(tmp_path), (2.0, 3.5), (0.0, 30.0), "t")}
    assert got[("quad", None)]["area"] == pytest.approx(0.25) and got[("quad", None)]["cells"] == 4
    assert got[("arq", 90.0)]["area"] == 1.0 and got[("arq", 90.0)]["area_strict"] == 0.5
    assert got[("arq", 45.0)]["area"] == 0.5 and got[("arq", 45.0)]["trials"] == 8
    path = sweep_design.plot(list(got.values()), str(tmp_path / "fig"), k_l=(5000.0,), b_l=(45.0, 90.0),
                             frictions=("coulomb",), n_cells=4)
    assert (tmp_path / "fig" / "design_study.png").stat().st_size > 10_000 and path.endswith("design_study.png")
    with pytest.raises(UserError, match="no trials of code version v9 .it has: "):
        sweep_design.analyse(str(tmp_path), (2.0,), (0.0,), "v9")
    md = sweep_design.markdown(list(got.values()), 4)
    assert "| arq | coulomb | 5000 | 45 | 0.500 | 0.250 | 4/4 | 8 |" in md
