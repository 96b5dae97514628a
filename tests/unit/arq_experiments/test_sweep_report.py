"""sweep-report: the DuckDB aggregation against counts made by hand, filters, refusals, figures and tables."""
from __future__ import annotations

import csv
import json

import pytest

from arq_contracts.errors import UserError
from arq_experiments import sweep_report, sweep_store
from arq_experiments.cli import main
from arq_experiments.grid import TrialSpec


def _rows() -> list[dict]:
    """2 robots x speeds (2, 3.5) x pitches (0, -45) x 4 seeds, outcomes chosen so every cell differs."""
    rows = []
    for robot in ("arq", "quad"):
        for v in (2.0, 3.5):
            for p in (0.0, -45.0):
                for k in range(4):
                    s = TrialSpec(robot, v, p, k, friction="paper" if k == 3 else "coulomb")
                    # ARQ fails only seed 0 at 3.5 m/s; Quad succeeds at 2 m/s 0 deg only for seeds < 3
                    ok = (robot == "arq" and not (v == 3.5 and k == 0)) or (robot == "quad" and v == 2.0 and p == 0.0 and k < 3)
                    rows.append({**s.coords(), "seed": k, "trial_id": sweep_store.sweep_key(s, "t"), "success": ok,
                                 "success_strict": ok and k % 2 == 0, "a_max_m_s2": 100.0 * v + k + (0 if robot == "arq" else 300),
                                 "settle_time_s": 1.0 + k if ok else None, "error": None})
    bad = TrialSpec("arq", 2.0, 0.0, 9)
    rows.append({**bad.coords(), "seed": 9, "trial_id": "err", "error": "RuntimeError: boom"})
    return rows


@pytest.fixture
def dataset(tmp_path):
    rows, d = _rows(), tmp_path / "d"
    d.mkdir()
    sweep_store.write_part(d, rows[:20])  # two part files: the report reads the whole dataset
    sweep_store.write_part(d, rows[20:])
    return d


def test_cells_equal_the_counts_by_hand(dataset):
    rep = sweep_report.report(str(dataset))
    assert rep["rows"] == 33 and rep["errors"] == 1 and rep["robots"] == ["arq", "quad"]
    assert rep["pooled"] == {"friction": 2}  # seed 3 flew the paper's friction: pooled, and said so
    cells = {(c["x"], c["y"]): c for c in rep["cells"]}
    assert set(cells) == {(v, p) for v in (2.0, 3.5) for p in (0.0, -45.0)}
    c = cells[(2.0, 0.0)]
    assert (c["arq_trials"], c["arq_errors"], c["arq_successes"]) == (4, 1, 4)  # the error row is not scored
    assert (c["quad_successes"], c["quad_success_rate"]) == (3, 0.75)
    assert c["success_rate_arq_minus_quad"] == pytest.approx(0.25)
    assert c["arq_successes_strict"] == 2 and c["quad_successes_strict"] == 2  # seeds 0 and 2
    assert c["arq_a_max_median_m_s2"] == pytest.approx(201.5) and c["quad_a_max_max_m_s2"] == pytest.approx(503.0)
    assert c["arq_settle_time_median_s"] == pytest.approx(2.5) and c["quad_settled"] == 3
    c = cells[(3.5, -45.0)]
    assert (c["arq_successes"], c["quad_successes"], c["quad_settle_time_median_s"]) == (3, 0, None)


def test_filters_and_other_axes(dataset):
    rep = sweep_report.report(str(dataset), where=["friction=coulomb", "robot=quad"])
    assert rep["robots"] == ["quad"] and rep["rows"] == 12 and rep["pooled"] == {}
    assert {(c["x"], c["y"]): c["quad_trials"] for c in rep["cells"]}[(2.0, 0.0)] == 3
    rep = sweep_report.report(str(dataset), x="seed", y="robot")
    assert {(c["x"], c["y"]) for c in rep["cells"]} == {(k, r) for k in (0, 1, 2, 3, 9) for r in ("arq", "quad")} - {(9, "quad")}


@pytest.mark.parametrize("kw, words", [
    ({"x": "nope"}, "--x 'nope' is not a grid column"),
    ({"y": "success"}, "--y 'success' is not a grid column"),
    ({"x": "pitch_deg"}, "--x and --y must differ"),
    ({"where": ["speed_m_s"]}, "--where must be COLUMN=VALUE"),
    ({"where": ["speed_m_s=fast"]}, "speed_m_s is a number column"),
    ({"where": ["colour=red"]}, "no column 'colour'"),
    ({"where": ["robot=hexa"]}, "no trials under"),
])
def test_bad_report_options(dataset, kw, words):
    with pytest.raises(UserError, match=words):
        sweep_report.report(str(dataset), **kw)


def test_cli_writes_figures_and_tables(dataset, tmp_path, capsys):
    plots = tmp_path / "plots"
    assert main(["sweep-report", str(dataset), "--plots", str(plots), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert len(out["figures"]) == 4 and all((plots / f.split("/")[-1]).stat().st_size > 10_000 for f in out["figures"])
    with open(plots / "summary.csv") as fh:
        table = list(csv.DictReader(fh))
    assert len(table) == 4 and float(table[0]["arq_success_rate"]) >= 0.0
    md = (plots / "summary.md").read_text()
    assert "| speed_m_s | pitch_deg | ARQ paper-like | ARQ strict | Quad paper-like |" in md and "| 2 | 0 | 4/4 | 2/4 | 3/4 | 2/4 |" in md
    assert main(["sweep-report", str(dataset)]) == 0
    assert "| 3.5 | -45 | 3/4 |" in capsys.readouterr().out
    assert main(["sweep-report", str(tmp_path / "nowhere")]) == 2
    assert "is not a folder" in capsys.readouterr().err
