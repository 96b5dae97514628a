"""`arq-sim serve` serves a companion link and a ground-station link at once, each at its own rates."""
from __future__ import annotations

import time

import pytest
from pymavlink import mavutil

from _serve_helpers import serve

pytestmark = pytest.mark.e2e
M = mavutil.mavlink


def _collect(conns, seconds):
    counts = [dict() for _ in conns]
    acks = [[] for _ in conns]
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        for i, c in enumerate(conns):
            while (m := c.recv_match(blocking=False)) is not None:
                counts[i][m.get_type()] = counts[i].get(m.get_type(), 0) + 1
                if m.get_type() == "COMMAND_ACK":
                    acks[i].append(m)
        time.sleep(0.005)
    return counts, acks


def test_companion_and_gcs_links_at_once(tmp_path):
    with serve(robot="arq", duration_s=30, tmp_path=tmp_path) as (proc, port, gcs_port):
        comp = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255, source_component=191)
        gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs_port}", source_system=254, source_component=190)
        assert comp.wait_heartbeat(timeout=10) and gcs.wait_heartbeat(timeout=10)
        # the GCS asks; only the GCS gets the answer, addressed to it
        gcs.mav.command_long_send(1, 1, M.MAV_CMD_REQUEST_MESSAGE, 0, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0, 0, 0, 0, 0, 0)
        counts, acks = _collect([comp, gcs], 3.0)
        assert acks[0] == [] and len(acks[1]) == 1
        assert (acks[1][0].target_system, acks[1][0].target_component) == (254, 190)
        assert counts[1].get("AUTOPILOT_VERSION") == 1 and "AUTOPILOT_VERSION" not in counts[0]
        # PX4's onboard profile on the companion link, the normal profile on the GCS link
        assert counts[0]["ATTITUDE"] == pytest.approx(300, rel=0.1)
        assert counts[1]["ATTITUDE"] == pytest.approx(45, rel=0.15)
        assert counts[0]["HEARTBEAT"] >= 2 and counts[1]["HEARTBEAT"] >= 2
    assert proc.returncode == 0
