"""Tests against real PX4 SITL. The PX4 build folder comes from $ARQ_PX4_DIR (.ci/run sets it to
../shared/px4-sitl when that exists); without it these tests skip and say why. A folder that is
given but wrong fails them (a CI misconfiguration must not pass as a skip)."""
import os

import pytest


def pytest_configure(config):
    config.addinivalue_line("markers", "px4: runs real PX4 SITL (needs ARQ_PX4_DIR, a px4_sitl build folder)")


@pytest.fixture(scope="session")
def px4_build():
    from sim_bridge.px4sitl.locate import ENV_VAR, locate_px4

    if not os.environ.get(ENV_VAR):
        pytest.skip(f"no PX4 SITL build: set {ENV_VAR} to a px4_sitl build folder (bin/px4 + etc/)")
    return locate_px4(None)
