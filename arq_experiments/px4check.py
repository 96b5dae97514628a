"""Scoring a companion flight on real PX4 from its two logs: the companion's signals.csv (its clock,
its setpoints) and PX4's ULog (PX4's clock; the ground truth of the simulator it flew on:
vehicle_local_position_groundtruth, NED).

The clocks are aligned at lift-off (both heights cross 0.10 m above their resting values), the
frames at rest (the ground truth and the estimate may have different origins, as SIH's do).
"""
from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path
from collections.abc import Sequence

import numpy as np

from sim_bridge.px4sitl.ulog import read_topic

HOVER_PHASES = ("mission", "hover_post")  # the hover mission's hold and the hover before landing
LIFTOFF_M = 0.10


@dataclass(frozen=True)
class HoverError:
    max_m: float  # max |truth - setpoint| over the hover phases
    mean_abs_m: float
    mean_m: float  # signed: truth minus setpoint
    max_tilt_deg: float  # the companion's view of the tilt, same samples
    samples: int
    clock_offset_s: float  # ULog time minus companion time
    # the two parts of the truth error: the companion holding its (PX4's) estimate on the setpoint, and PX4's
    # estimate against the truth (both rest-aligned, same samples); on a GNSS/baro-aided EKF2 the second dominates
    tracking_max_m: float = float("nan")  # max |companion's estimate - setpoint|
    estimator_max_m: float = float("nan")  # max |PX4's vehicle_local_position - truth|


def _signals(path: Path) -> dict[str, np.ndarray]:
    with open(path, newline="") as f:
        rows = list(csv.DictReader(f))
    num = lambda k: np.array([float(r[k]) if r[k] not in ("", None) else np.nan for r in rows])  # noqa: E731
    return {"t_s": num("t_s"), "pz": num("z_nwu_m"), "ref_pz": num("ref_z_nwu_m"), "tilt_deg": num("tilt_deg"),
            "phase": np.array([r["phase"] for r in rows])}


def _liftoff(t: np.ndarray, h: np.ndarray, rest: float) -> float:
    k = np.flatnonzero(h - rest > LIFTOFF_M)
    if not len(k):
        raise ValueError("no lift-off in the log")
    return float(t[k[0]])


def hover_height_error(signals_csv: str | Path, ulog: str | Path, phases: Sequence[str] = HOVER_PHASES) -> HoverError:
    s = _signals(Path(signals_csv))
    gt = read_topic(ulog, "vehicle_local_position_groundtruth", ("z",))
    h_true = -gt["z"].astype(float)
    on_ground = np.isin(s["phase"], ("wait", "prestream"))
    rest_est = float(np.nanmedian(s["pz"][on_ground])) if on_ground.any() else float(np.nanmin(s["pz"]))
    rest_true = float(np.median(h_true[: max(1, len(h_true) // 20)]))
    off = _liftoff(gt["t_s"], h_true, rest_true) - _liftoff(s["t_s"], s["pz"], rest_est)
    m = np.isin(s["phase"], phases) & np.isfinite(s["ref_pz"])
    t = s["t_s"][m] + off
    m2 = (t >= gt["t_s"][0]) & (t <= gt["t_s"][-1])
    truth = np.interp(t[m2], gt["t_s"], h_true) - rest_true
    sp = s["ref_pz"][m][m2] - rest_est
    e = truth - sp
    if not len(e):
        raise ValueError("no hover samples inside the ULog")
    tracking = (s["pz"][m][m2] - rest_est) - sp
    ekf = read_topic(ulog, "vehicle_local_position", ("z",))
    h_ekf = -ekf["z"].astype(float)
    # PX4's estimate at rest where the companion saw the vehicle resting (EKF2's first samples, before its
    # height source is fused, can sit off by decimetres)
    t_rest = s["t_s"][on_ground] + off if on_ground.any() else ekf["t_s"][:1]
    rest_ekf = float(np.median(np.interp(t_rest, ekf["t_s"], h_ekf)))
    est_err = (np.interp(t[m2], ekf["t_s"], h_ekf) - rest_ekf) - truth
    return HoverError(float(np.abs(e).max()), float(np.abs(e).mean()), float(e.mean()),
                      float(np.nanmax(s["tilt_deg"][m][m2])), int(len(e)), float(off),
                      float(np.nanmax(np.abs(tracking))), float(np.abs(est_err).max()))
