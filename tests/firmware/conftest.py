"""Session fixtures for the firmware tests: build the real firmware (arduino-mk), the simavr harness
and the vector-check program once, into a session tmp dir.

Without the AVR toolchain or libsimavr the tests skip with the reason, except under CI=true, where
.ci/run has installed the Debian packages and a missing tool is a failure.
"""
from __future__ import annotations

from pathlib import Path

import pytest

import fwsim


@pytest.fixture(scope="session")
def fw_tools():
    missing = fwsim.missing_tools()
    if missing:
        msg = "AVR toolchain / simavr missing: " + ", ".join(missing) + " (apt install gcc-avr avr-libc arduino-mk simavr libsimavr-dev libelf-dev)"
        if fwsim.env_ci():
            pytest.fail("CI=true but " + msg)
        pytest.skip(msg)


@pytest.fixture(scope="session")
def fw_build(fw_tools, tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("fw_build")
    return {
        "firmware": fwsim.build_firmware(d / "obj"),
        "harness": fwsim.build_harness(d),
        "vector_check": fwsim.build_vector_check(d),
        "vector_check_host": fwsim.build_vector_check_host(d),
        "dir": d,
    }
