"""Suite-wide settings.

Hypothesis runs derandomized (the same examples every run: tests stay deterministic, as the house
rules want) and without the per-example deadline and the too-slow health check: on a loaded 2-core
CI machine those fail on timing, and timing is what benchmarks/ measure, not the tests.
"""
from hypothesis import HealthCheck, settings

settings.register_profile(
    "arq",
    derandomize=True,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
settings.load_profile("arq")

# Strict emulator in every test: an exception in the emulated PX4's MAVLink handlers fails the test
# instead of being logged and dropped (serve keeps dropping: a stranger's packet must not stop it).
try:
    from sim_bridge.mavlink_server import Px4Endpoint
except ImportError:  # a companion-only install has no emulator
    pass
else:
    Px4Endpoint.STRICT_DEFAULT = True
