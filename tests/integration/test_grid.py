"""The collision grid runner (arq_experiments.grid): specs, validation, the local executor, the maps."""
from __future__ import annotations

import pickle

import pytest

from arq_contracts.errors import UserError
from arq_experiments import grid
from arq_experiments.grid import Grid, TrialSpec, run_grid, run_trial


def test_grid_is_the_product_of_its_axes_times_seeds():
    g = Grid(robots=("arq", "quad"), speeds_m_s=(2.0, 3.5), pitches_deg=(0.0, -45.0), seeds=2, seed0=5)
    specs = g.trials()
    assert len(specs) == 2 * 2 * 2 * 2
    assert specs[0] == TrialSpec("arq", 2.0, 0.0, 5) and specs[1] == TrialSpec("arq", 2.0, 0.0, 6)
    assert {s.robot for s in specs} == {"arq", "quad"} and {s.seed for s in specs} == {5, 6}
    ids = {s.trial_id() for s in specs}
    assert len(ids) == len(specs)  # every (cell, seed) its own identity
    # the identity is a function of the coordinates and seed only, and survives pickling
    again = pickle.loads(pickle.dumps(specs[3]))
    assert again == specs[3] and again.trial_id() == specs[3].trial_id()


def test_overrides_are_part_of_the_cell():
    a, b = Grid(robots=("arq",), params=({}, {"k_l_N_m": 3e3})).trials()
    assert a.params == () and b.params == (("k_l_N_m", 3000.0),)
    assert a.trial_id() != b.trial_id() and b.coords()["params"] == {"k_l_N_m": 3000.0}


@pytest.mark.parametrize("kw, words", [
    ({"robots": ("hexa",)}, "robot"),
    ({"speeds_m_s": (2.0, 9.0)}, "speed_m_s"),
    ({"pitches_deg": (float("nan"),)}, "pitch_deg"),
    ({"frictions": ("sticky",)}, "--friction"),
    ({"wall_mus": (-1.0,)}, "--wall-mu"),
    ({"params": ({"k_l": 3e3},)}, "unknown robot parameter k_l"),
    ({"params": ({"k_l_N_m": -1.0},)}, "k_l_N_m"),
    ({"seeds": 0}, "seeds"),
    ({"yaws_deg": ()}, "yaws_deg is empty"),
])
def test_a_bad_grid_fails_before_any_trial(kw, words):
    with pytest.raises(UserError, match=words):
        Grid(**kw).trials()


def test_a_trial_that_raises_is_recorded_not_lost():
    bad = TrialSpec("arq", 2.0, 0.0, 0, params=(("no_such_field", 1.0),))  # built past Grid's validation
    seen = []
    (row,) = run_grid([bad], workers=1, on_row=seen.append)
    assert seen == [row] and row["error"].startswith("UserError: unknown robot parameter no_such_field")
    assert row["trial_id"] == bad.trial_id() and row["robot"] == "arq" and row["seed"] == 0


def test_workers_are_checked():
    with pytest.raises(UserError, match="--workers"):
        run_grid([], workers=0)


@pytest.mark.slow
def test_two_cells_one_seed_in_worker_processes_equal_the_in_process_trial():
    # ARQ since issue 10: with the EKF2-like default estimator Quad at 2 m/s settles after 3-4 s (as on real
    # PX4), so it no longer passes the strict criterion these two cells are checked with
    specs = Grid(robots=("arq",), speeds_m_s=(2.0,), pitches_deg=(0.0, 15.0), seeds=1).trials()
    assert len(specs) == 2
    seen = []
    rows = run_grid(specs, workers=2, on_row=seen.append)
    assert sorted(r["trial_id"] for r in seen) == sorted(s.trial_id() for s in specs)
    assert [(r["robot"], r["pitch_deg"], r["seed"]) for r in rows] == [("arq", 0.0, 0), ("arq", 15.0, 0)]
    for r in rows:
        assert r["error"] is None and r["wall_s"] > 0
        assert r["success"] and r["success_strict"] and r["detector"] == "hall"
    # a worker process flies the very same trial as this process (deterministic, nothing global)
    here = run_trial(specs[1])
    strip = lambda d: {k: v for k, v in d.items() if k != "wall_s"}  # noqa: E731
    assert strip(rows[1]) == strip(here)


def test_envelope_maps_from_rows(tmp_path):
    rows = [{"robot": r, "speed_m_s": v, "pitch_deg": p, "seed": k, "success": ok, "success_strict": ok and p == 0.0,
             "error": None}
            for r, ok in (("arq", True), ("quad", False)) for v in (2.0, 3.5) for p in (-15.0, 0.0) for k in (0, 1)]
    rows.append({"robot": "arq", "speed_m_s": 2.0, "pitch_deg": 0.0, "seed": 2, "error": "RuntimeError: x"})
    tab = grid.success_table(rows)
    assert tab[("arq", 2.0, 0.0)] == (2, 2) and tab[("quad", 3.5, -15.0)] == (0, 2)
    assert grid.success_table(rows, "success_strict")[("arq", 2.0, -15.0)] == (0, 2)
    for key in ("success", "success_strict"):
        path = grid.plot_envelope(rows, str(tmp_path), key)
        assert path.endswith(".png") and (tmp_path / path.split("/")[-1]).stat().st_size > 10_000
