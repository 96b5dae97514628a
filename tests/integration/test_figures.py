"""The collision and demo figures draw what a researcher needs, labelled: truth, the companion's estimate
and reference, arm compressions true vs measured, the Hall and IMU detections, the estimated impact
direction against the wall normal. Each draws a short lockstep flight (a wall trial, ~10 s each)."""
from __future__ import annotations

import re

import numpy as np
import pytest

from arq_experiments import figures as F

pytestmark = pytest.mark.slow


def _axis(fig, ylabel: str):
    (ax,) = [a for a in fig.axes if a.get_ylabel() == ylabel]
    return ax


def _lines(ax) -> dict:
    return {ln.get_label(): ln for ln in ax.get_lines() if not ln.get_label().startswith("_")}


def _labels(ax) -> list[str]:
    return ax.get_legend_handles_labels()[1]


def _one(labels, pattern: str) -> str:
    hits = [s for s in labels if re.fullmatch(pattern, s)]
    assert len(hits) == 1, (pattern, labels)
    return hits[0]


def _check_arm_panel(fig):
    arm = _axis(fig, "arm compression L - l_j [mm]")
    lines = _lines(arm)
    for j in (1, 2, 3, 4):
        assert len(lines[f"arm {j} true"].get_xdata()) > 5 and len(lines[f"arm {j} measured (Hall)"].get_xdata()) > 5
    true_peak = max(np.nanmax(lines[f"arm {j} true"].get_ydata()) for j in (1, 2, 3, 4))
    meas_peak = max(np.nanmax(lines[f"arm {j} measured (Hall)"].get_ydata()) for j in (1, 2, 3, 4))
    assert 0.5 < true_peak < 5.0 and abs(meas_peak - true_peak) < 0.5 * true_peak  # mm: the Hall chain sees it
    assert "[s]" in arm.get_xlabel()
    return true_peak


def _check_directions(fig) -> float:
    top = next(a for a in fig.axes if a.get_title().startswith("impact direction"))
    labels = _labels(top)
    assert F.NORMAL in labels
    hall = _one(labels, r"Hall estimate, [0-9.]+ deg off")
    _one(labels, r"IMU estimate, [0-9.]+ deg off")
    return float(hall.split(", ")[1].split()[0])


def _check_axis_labels(fig):
    """Every panel names its y quantity (a colour bar its colour's), and its x one or shares the x axis
    of a panel that does."""
    for a in fig.axes:
        assert a.get_ylabel(), a.get_title()
        if a.get_lines():  # not a colour bar
            assert any(b.get_xlabel() for b in a.get_shared_x_axes().get_siblings(a)), a.get_ylabel()


@pytest.fixture(scope="module")
def arq_trial():
    from arq_experiments.collision import run_trial

    return run_trial("arq", 2.0, 0.0, seed=0, keep_trace=True)


def test_collision_figure_shows_truth_estimate_reference_arms_detections_and_direction(arq_trial, tmp_path):
    from arq_experiments.collision import plot_trial, trial_figure

    trial = arq_trial
    fig = trial_figure(trial, "arq", 2.0, 0.0)
    px = _axis(fig, "p_x [m] (NWU)")
    labels = _labels(px)
    assert {F.TRUTH, F.ESTIMATE, F.REFERENCE, F.CONTACT, "wall plane x = 2.75 m"} <= set(labels)
    hall = _one(labels, r"Hall detection, \+[0-9.]+ ms after contact \(acted on\)")
    _one(labels, r"IMU detection, [+-][0-9.]+ ms after contact \(not acted on\)")
    assert hall == f"Hall detection, {trial.detection_latency_ms:+.1f} ms after contact (acted on)"
    tr = trial.trace
    lines = _lines(px)
    t_rel = tr["t_s"] - tr["t_contact_s"]
    sel = (t_rel >= -0.5) & (t_rel <= 3.0)
    assert np.array_equal(lines[F.TRUTH].get_ydata(), tr["pos"][sel, 0])
    assert np.array_equal(lines[F.REFERENCE].get_ydata(), tr["ref_pos"][sel, 0])
    # the estimate is placed at the autopilot's time of the pose, and there it agrees with the truth in
    # the 2 m/s approach (10 ms off would be 2 cm; after the impact the EKF-like estimate is allowed to
    # be wrong: that is what the figure is there to show)
    est_t, est_x = lines[F.ESTIMATE].get_xdata(), lines[F.ESTIMATE].get_ydata()
    assert np.all(np.diff(est_t) >= 0) and len(est_t) > 500
    before = est_t < 0.0
    assert before.sum() > 100
    assert np.nanmax(np.abs(est_x - np.interp(est_t, t_rel, tr["pos"][:, 0]))[before]) < 0.012
    for ylab in ("v_x [m/s] (NWU)", "pitch [deg] (+ nose down)", "height z [m] (NWU)"):
        assert {F.TRUTH, F.ESTIMATE} <= set(_lines(_axis(fig, ylab)))
    assert F.ATTITUDE_SP in _lines(_axis(fig, "pitch [deg] (+ nose down)"))
    true_peak = _check_arm_panel(fig)
    assert true_peak == pytest.approx(trial.arm_compression_mm, rel=0.1)
    assert _check_directions(fig) < 5.0  # the Hall direction is the wall's normal within a few degrees
    title = fig._suptitle.get_text()
    for word in ("ARQ", "2 m/s", "contact angle 0 deg", "seed 0", "emulated PX4, ekf estimator",
                 "paper-like scoring (P1-P4): success",
                 "strict scoring (S1-S5): success"):
        assert word in title, title
    _check_axis_labels(fig)
    path = plot_trial(trial, "arq", 2.0, 0.0, str(tmp_path))
    assert path.endswith("collision_arq_2ms_0deg.png") and open(path, "rb").read(8) == b"\x89PNG\r\n\x1a\n"


def test_demo_figure_from_the_logs_of_a_lockstep_wall_flight(tmp_path):
    """The demo's figure from its two logs (truth.csv, signals.csv), written here by a lockstep run of
    the demo's mission (the real-time demo is tests/e2e/test_companion_run.py)."""
    import csv

    from arq_experiments.demo import CONTACT_DEMO, demo_config, demo_figure, plot_demo
    from arq_experiments.runner import LockstepRun
    from companion.config import load_config
    from companion.logs import SignalCsv
    from sim_bridge.world import TRUTH_COLUMNS

    cfg = load_config(demo_config(tmp_path / "companion.toml", "arq", 2.0))
    run = LockstepRun("arq", "wall", cfg, seed=0)
    log_dir = tmp_path / "logs" / "run"
    log_dir.mkdir(parents=True)
    sig = SignalCsv(log_dir / "signals.csv")
    with open(tmp_path / "truth.csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(TRUTH_COLUMNS)

        def log(r) -> bool:
            s = r.core.last_signals
            sig.write(s.t_s, s)
            w.writerow([f"{v:.6g}" for v in r.ls.world.truth_row()])
            return False

        res = run.run(60.0, stop=log)
    sig.close()
    summary = {**res.summary, "log_dir": str(log_dir)}
    assert summary["completed"]
    fig = demo_figure(tmp_path, summary, "arq", 2.0)
    labels = _labels(_axis(fig, "p_x [m] (NWU)"))
    assert {F.TRUTH, F.ESTIMATE, F.REFERENCE, CONTACT_DEMO, "wall plane x = 2.75 m"} <= set(labels)
    _one(labels, r"Hall detection \(acted on\)")
    _one(labels, r"IMU detection \(not acted on\)")
    _check_arm_panel(fig)
    assert _check_directions(fig) < 5.0
    title = fig._suptitle.get_text()
    assert "ARQ" in title and "2 m/s" in title and "mission completed" in title
    _check_axis_labels(fig)
    assert plot_demo(tmp_path, summary).read_bytes()[:4] == b"\x89PNG"
