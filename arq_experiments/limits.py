"""Ranges of the experiments' inputs: one place for the CLI's argparse checks and the library's own.

Cheap to import (no numpy, no dynamics), so `arq-sim --help` and argument checks stay fast.
"""
from __future__ import annotations

#: experiment collision --speed [m/s]: the paper's trials are 2 and 3.5 m/s; the plan needs > 0.1.
COLLISION_SPEED_M_S = (0.1, 6.0)
#: experiment collision --angle [deg]: contact pitch; beyond +-60 deg the planned approach is not a wall hit.
COLLISION_ANGLE_DEG = (-60.0, 60.0)
#: experiment collision --trials.
TRIALS = (1, 1000)
#: experiment collision --consecutive: collisions per flight (the companion's [mission].wall_repeats bounds).
CONSECUTIVE = (1, 100)
#: --friction: the wall's friction law. "coulomb": isotropic Coulomb friction against the cage's full
#: tangential velocity (the model's default); "paper": friction only along world e_Z, as eq. (14)
#: writes it (sim_bridge.dynamics.paper_friction), so the cage slides sideways along the wall freely.
FRICTION_LAWS = ("coulomb", "paper")
WALL_MU_MAX = 2.0  # bound on --wall-mu (catches typos; rubber on painted walls is ~1)
#: impact-sweep --speeds [m/s]: Fig. 8 spans 1-6 m/s; far beyond 10 m/s the slider model is not
#: meaningful (the arms bottom out) and the contact integration slows to a crawl.
SWEEP_SPEED_M_S = (0.1, 10.0)
SWEEP_MAX_SPEEDS = 50
#: serve --wall-x [m]: the wall plane's offset; the arena of a real lab is far smaller.
WALL_X_M = (-1000.0, 1000.0)
#: --estimator: the emulated autopilot's state estimator (sim_bridge.autopilot.estimator.EstimatorKind values).
#: "ekf" (the default): IMU-propagated, motion capture fused with delay and gating, as PX4's EKF2;
#: "mocap": the emulator's earlier estimate, motion capture held between samples.
ESTIMATORS = ("ekf", "mocap")
#: --companion-state: where the companion's controller takes its state from ([estimation].state_source)
COMPANION_STATES = ("autopilot", "mocap")
