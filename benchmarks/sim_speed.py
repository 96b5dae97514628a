"""Simulator speed: 10 s of flight with one wall impact.

Prints wall time, CPU time and real-time factor (from CPU time: the machine is shared, wall time
includes waiting for a core) for the rigid (Quad) and compliant (ARQ) models stepped at 1 kHz
through Robot.step (the autopilot's loop), the same 10 s in one Robot.step call (the jitted kernel
alone, no Python per step), and the same compliant robot built in MuJoCo (free body + 4 slide
joints, sphere cages, a wall plane) stepped at the same 1 kHz and at 5 kHz. JIT compilation is
excluded (cached on disk after the first run).

Scenario: hover thrust, level, 2 m/s towards a wall 1 m ahead: two cages hit head-on at 0.5 s,
the robot bounces and flies free for the rest (ARQ pitches slowly after the impact: while its
front arms are compressed the thrust moment of eq. 10 is unbalanced).
Usage: .venv/bin/python benchmarks/sim_speed.py
"""
from __future__ import annotations

import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests", "unit", "sim_bridge", "dynamics"))

from sim_bridge.dynamics import ARQ, QUAD, Wall, make_robot  # noqa: E402
from sim_bridge.dynamics import integrate as _int  # noqa: E402

T_END_S = 10.0
DT_S = 1e-3
WALL_X_M = 1.0 + 0.19 / np.sqrt(2) + 0.11


def _robot(params):
    return make_robot(params, walls=[Wall((1.0, 0.0, 0.0), WALL_X_M, k_c_N_m=2e5, c_a=0.468, mu=0.8)])


def _start(robot):
    return robot.initial_state(pos_nwu_m=(0.0, 0.0, 1.0), vel_nwu_m_s=(2.0, 0.0, 0.0))


def run_ours(params, dt_s: float):
    robot = _robot(params)
    u = np.full(4, params.hover_thrust_per_motor_N)
    robot.step(_start(robot), u, DT_S)  # JIT warm-up (loads the on-disk cache)
    s = _start(robot)
    n = int(round(T_END_S / dt_s))
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(n):
        s = robot.step(s, u, dt_s)
    return time.perf_counter() - t0, time.process_time() - c0


def count_steps(params):
    """Internal steps and milliseconds in contact of the same run (not timed)."""
    robot = _robot(params)
    u = np.full(4, params.hover_thrust_per_motor_N)
    s = _start(robot)
    acc = rej = contact_ms = 0
    for _ in range(int(round(T_END_S / DT_S))):
        x, a, r = _int.integrate(s.x, u, DT_S, robot._P, robot._W)
        s = type(s)(s.t_s + DT_S, x)
        acc, rej = acc + a, rej + r
        contact_ms += robot.penetration_m(s) > 0.0
    return acc, rej, contact_ms


def run_mujoco(params, dt_s: float):
    import mujoco
    from dyn_mujoco_twin import mjcf, set_state

    model = mujoco.MjModel.from_xml_string(mjcf(params, dt_s, with_wall_x_m=WALL_X_M, integrator="Euler"))
    data = mujoco.MjData(model)
    set_state(model, data, _start(make_robot(params)))
    # Hover: gravity compensated by an external force on the main body (no rotor model in the twin).
    data.xfrc_applied[1, 2] = params.mass_kg * params.gravity_m_s2
    n = int(round(T_END_S / dt_s))
    t0, c0 = time.perf_counter(), time.process_time()
    for _ in range(n):
        mujoco.mj_step(model, data)
    return time.perf_counter() - t0, time.process_time() - c0


def main() -> int:
    print(f"{T_END_S:g} s of flight with one wall impact; one core (RT factor from CPU time); "
          "load average %.2f %.2f %.2f" % os.getloadavg())
    print(f"{'model':52} {'wall [s]':>9} {'CPU [s]':>8} {'x real time':>12}")
    rows = []
    for label, params in (("rigid (Quad, Newton-Euler)", QUAD), ("compliant (ARQ, Euler-Lagrange)", ARQ)):
        rows.append((f"{label}, step() at 1 kHz", *run_ours(params, DT_S)))
        rows.append((f"{label}, one 10 s step() call", *run_ours(params, T_END_S)))
    try:
        for dt in (DT_S, 2e-4):
            rows.append((f"MuJoCo twin (Euler), dt {dt * 1e3:g} ms", *run_mujoco(ARQ, dt)))
    except ImportError:
        print("(MuJoCo not installed: pip install mujoco)")
    for label, w, c in rows:
        print(f"{label:52} {w:9.3f} {c:8.3f} {T_END_S / c:12.0f}")
    for label, params in (("Quad", QUAD), ("ARQ", ARQ)):
        acc, rej, ms = count_steps(params)
        print(f"{label}: {acc} internal steps (+{rej} rejected) for 10000 calls, {ms} ms in contact")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
