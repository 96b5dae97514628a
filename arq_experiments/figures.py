"""Figure pieces shared by the demo (arq_experiments/demo.py) and the collision trials (collision.py).

Every curve is labelled (the legend is the key) and every axis names its unit. One time base:
simulation time, which is also the autopilot's boot clock; the companion's own samples are put on
it through `t_autopilot_s` (companion/logs.py). The artists' labels are what tests/unit/
arq_experiments/test_figures.py checks, so they are constants here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence, TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from matplotlib.axes import Axes
    from numpy.typing import ArrayLike

TRUTH = "truth (simulator)"
ESTIMATE = "estimate (autopilot, as the companion received it)"
REFERENCE = "reference (companion)"
ATTITUDE_SP = "attitude setpoint (companion)"
CONTACT = "first wall contact (truth)"
WALL = "wall plane"
NORMAL = "true wall normal"
HALL = "Hall"
IMU = "IMU"
DETECTOR_STYLE = {HALL: dict(color="tab:green", ls="-."), IMU: dict(color="tab:purple", ls=":")}
ARM_COLOURS = ("tab:blue", "tab:orange", "tab:green", "tab:red")
TRUTH_STYLE = dict(color="k", lw=1.6)
ESTIMATE_STYLE = dict(color="tab:cyan", lw=1.2, ls="--")
REFERENCE_STYLE = dict(color="tab:orange", lw=1.0)


@dataclass(frozen=True)
class Detection:
    """One detector's detection: `t_s` on the figure's time base, direction towards the contact (NWU)."""

    source: str  # HALL | IMU
    t_s: float
    direction_nwu: tuple[float, float, float]
    used: bool  # the one the companion's supervisor acted on


def detections_from(source: str, t_s: np.ndarray, dirs_nwu: np.ndarray, used_source: str | None) -> list[Detection]:
    """Detections of one detector from per-cycle columns (NaN where it did not fire)."""
    t_s = np.asarray(t_s, dtype=float)
    ok = np.isfinite(t_s)
    used = used_source is not None and source.lower() == used_source.lower()  # ImpactSource values: "hall", "imu"
    return [Detection(source, float(t), tuple(float(c) for c in d), used)
            for t, d in zip(t_s[ok], np.asarray(dirs_nwu, dtype=float)[ok])]


def angle_deg(a: Sequence[float], b: Sequence[float]) -> float:
    """Angle between two directions [deg]."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    c = float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))
    return math.degrees(math.acos(min(max(c, -1.0), 1.0)))


def first_per_source(dets: Sequence[Detection], t0_s: float, t1_s: float) -> dict[str, Detection]:
    """The first detection of each source within [t0, t1]."""
    out: dict[str, Detection] = {}
    for d in sorted(dets, key=lambda d: d.t_s):
        if t0_s <= d.t_s <= t1_s and d.source not in out:
            out[d.source] = d
    return out


def detection_label(d: Detection, t_contact_s: float | None) -> str:
    """"Hall detection, +4.0 ms after contact (acted on)"; without the latency when t_contact_s is None."""
    lat = "" if t_contact_s is None else f", {1e3 * (d.t_s - t_contact_s):+.1f} ms after contact"
    return f"{d.source} detection{lat}" + (" (acted on)" if d.used else " (not acted on)")


def mark_events(ax: Axes, dets: Sequence[Detection], t_contact_s: float | None, t_offset_s: float = 0.0,
                t_range_s: tuple[float, float] = (-math.inf, math.inf), legend_labels: bool = True,
                contact_label: str = CONTACT, latency: bool = True) -> None:
    """Vertical lines at times minus t_offset: the first wall contact and every detection in t_range.
    The first detection of each source carries the label, with its latency from the contact unless
    `latency` is off (a contact time known only roughly)."""
    if t_contact_s is not None:
        ax.axvline(t_contact_s - t_offset_s, color="r", ls="--", lw=0.9, label=contact_label if legend_labels else None)
    labelled: set[str] = set()
    for d in sorted(dets, key=lambda d: d.t_s):
        t = d.t_s - t_offset_s
        if not t_range_s[0] <= t <= t_range_s[1]:
            continue
        lab = None
        if legend_labels and d.source not in labelled:
            lab = detection_label(d, t_contact_s if latency else None)
        labelled.add(d.source)
        ax.axvline(t, lw=1.1, label=lab, **DETECTOR_STYLE[d.source])


def arm_panel(ax: Axes, t_true_s: ArrayLike, compression_true_m: ArrayLike, t_meas_s: ArrayLike,
              compression_meas_m: ArrayLike, t_range_s: tuple[float, float], rigid: bool) -> None:
    """Arm compressions L - l_j [mm]: truth (solid) and the companion's Hall-measured (dashed), per arm."""
    if rigid:
        ax.text(0.5, 0.5, "rigid arms (Quad): no compression, no Hall sensors", ha="center", va="center",
                transform=ax.transAxes)
    else:
        tt, tm = np.asarray(t_true_s), np.asarray(t_meas_s)
        st = (tt >= t_range_s[0]) & (tt <= t_range_s[1])
        sm = (tm >= t_range_s[0]) & (tm <= t_range_s[1])
        for j in range(4):
            c = ARM_COLOURS[j]
            ax.plot(tt[st], 1e3 * np.asarray(compression_true_m)[st, j], color=c, lw=1.6, label=f"arm {j + 1} true")
            ax.plot(tm[sm], 1e3 * np.asarray(compression_meas_m)[sm, j], color=c, lw=1.1, ls="--",
                    label=f"arm {j + 1} measured (Hall)")
    ax.set_xlim(*t_range_s)
    ax.set_ylabel("arm compression L - l_j [mm]")
    ax.set_title("arm compression: true vs measured by the companion")


def direction_panels(ax_top: Axes, ax_side: Axes, normal_nwu: Sequence[float] | None,
                     dets: dict[str, Detection]) -> None:
    """The estimated impact directions (unit vectors towards the contact) against the true wall
    normal, seen from above (x north, y west) and from the side (x north, z up)."""
    for ax, (i, j), names in ((ax_top, (0, 1), ("x north", "y west")), (ax_side, (0, 2), ("x north", "z up"))):
        ax.add_patch(_circle())
        if normal_nwu is not None:
            n = np.asarray(normal_nwu, dtype=float)
            ax.annotate("", xy=(n[i], n[j]), xytext=(0, 0), arrowprops=dict(arrowstyle="-|>", color="r", lw=2.5))
            ax.plot([], [], color="r", lw=2.5, label=NORMAL)
        for src, d in dets.items():
            v = np.asarray(d.direction_nwu, dtype=float)
            style = DETECTOR_STYLE[src]
            ax.annotate("", xy=(v[i], v[j]), xytext=(0, 0),
                        arrowprops=dict(arrowstyle="-|>", color=style["color"], lw=1.5, ls=style["ls"]))
            err = f", {angle_deg(v, normal_nwu):.1f} deg off" if normal_nwu is not None else ""
            ax.plot([], [], lw=1.5, label=f"{src} estimate{err}", **style)
        ax.set_xlim(-1.15, 1.15)
        ax.set_ylim(-1.15, 1.15)
        ax.set_aspect("equal")
        ax.set_xlabel(f"{names[0]} (unit vector)")
        ax.set_ylabel(names[1])
        ax.grid(alpha=0.3)
    ax_top.set_title("impact direction: top view")
    ax_side.set_title("side view")
    ax_top.legend(loc="lower left", fontsize=7)


def _circle():
    from matplotlib.patches import Circle

    return Circle((0, 0), 1.0, fill=False, color="0.7", lw=0.8)


def legend_below(ax: Axes, ncol: int = 2, fontsize: float = 7) -> None:
    """The legend under the axes' x label (outside the data)."""
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.16), ncol=ncol, fontsize=fontsize, frameon=False)


def pitch_from_q(qw: ArrayLike, qx: ArrayLike, qy: ArrayLike, qz: ArrayLike) -> np.ndarray:
    """Pitch about body y [deg] (FLU: + nose down) of unit body FLU -> world NWU quaternions: the
    columns' arq_contracts.quat.pitch_of, over arrays, NaN (an unknown row) staying NaN."""
    return np.degrees(np.arcsin(np.clip(2 * (np.asarray(qw) * qy - np.asarray(qz) * qx), -1, 1)))
