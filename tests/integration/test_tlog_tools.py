"""pymavlink's log tools on a telemetry log of the emulated PX4 (with its GNSS receiver, as `serve`):
mavsummarize and mavflighttime find the GPS track, the distance flown and the time in the air.

The vehicle flies in lockstep (a goto 25 m north at 5 m/s, RTL); every message it sends is written
as a .tlog (8-byte big-endian microseconds, then the packet), the format MAVProxy and the companion
write, stamped with a wall-clock epoch plus simulated time."""
from __future__ import annotations

import re
import struct
import subprocess
import sys
from pathlib import Path

from pymavlink.dialects.v20 import common as M

from _vehicle import NAN, O, Client, latlon_e7
from sim_bridge.gnss import GnssConfig

EPOCH_S = 1_798_000_000.0  # 2026-12-22: a log time after 2009, which mavsummarize takes as absolute
TOOLS = Path(sys.executable).parent


def test_mavsummarize_and_mavflighttime_find_the_flight(tmp_path):
    c = Client(gnss=GnssConfig(enabled=True))
    tlog = tmp_path / "serve.tlog"
    with open(tlog, "wb") as fh:
        def step():
            for m in c.step():
                fh.write(struct.pack(">Q", int((EPOCH_S + c.ls.t_s) * 1e6)) + m.get_msgbuf())

        for _ in range(50):
            step()
        c.send(c.mav.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0))
        step()
        c.send(c.mav.command_long_encode(1, 1, M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, NAN, NAN, NAN, O.alt_m + 3.0))
        while c.ap.commander.mode != "HOLD":
            step()
        lat, lon = latlon_e7(25.0, 0.0)
        c.send(c.mav.command_int_encode(1, 1, M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT, M.MAV_CMD_DO_REPOSITION, 0, 0, 5.0,
                                        1, 0, NAN, lat, lon, 3.0))
        for _ in range(1500):
            step()
        c.send(c.mav.command_long_encode(1, 1, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, 0, 0, 0, 0, 0, 0, 0, 0))
        while c.ap.commander.armed:
            step()
        for _ in range(100):
            step()
    summary = subprocess.run([sys.executable, str(TOOLS / "mavsummarize.py"), str(tlog)], capture_output=True,
                             text=True, timeout=120).stdout
    m = re.search(r"Travelled from \(([\d.]+), ([\d.]+)\) to \(([\d.]+), ([\d.]+)\)", summary)
    assert m, summary
    assert abs(float(m.group(1)) - O.lat_deg) < 2e-5 and abs(float(m.group(2)) - O.lon_deg) < 2e-5  # from home...
    assert abs(float(m.group(3)) - O.lat_deg) < 2e-5  # ... and back
    dist = float(re.search(r"Total distance : ([\d.]+)m", summary).group(1))
    # 25 m out, 25 m back; the receiver's wandering error adds ~1.7 cm per fix (0.3 m over 120 s, 10 Hz)
    # over the 66 s of log: about 11 m
    assert 50.0 < dist < 66.0, summary
    assert int(re.search(r"Autonomous sections: (\d+)", summary).group(1)) >= 1
    flight = subprocess.run([sys.executable, str(TOOLS / "mavflighttime.py"), str(tlog)], capture_output=True,
                            text=True, timeout=120).stdout
    assert "In air at" in flight, flight  # GPS groundspeed above mavflighttime's 3 m/s
    travelled = float(re.search(r"Total distance travelled: ([\d.]+) meters", flight).group(1))
    assert 50.0 < travelled < 66.0, flight
