"""Emulated PX4 flight stack (pure: no sockets, no clock). See docs/mavlink.md."""
from .airframe import Airframe
from .autopilot import Autopilot, AutopilotConfig, OffboardSetpoint
from .commander import FLYABLE_MODES, KNOWN_MODES, CmdResult, CommanderConfig, custom_mode_of
from .position import TrajectorySetpoint
from .sensors import Estimate, ImuConfig, ImuModel, MocapConfig, MocapEstimator

__all__ = [
    "Airframe", "Autopilot", "AutopilotConfig", "OffboardSetpoint", "FLYABLE_MODES", "KNOWN_MODES", "CmdResult",
    "CommanderConfig", "custom_mode_of", "TrajectorySetpoint", "Estimate", "ImuConfig", "ImuModel",
    "MocapConfig", "MocapEstimator",
]
