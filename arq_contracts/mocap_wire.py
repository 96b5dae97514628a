"""The motion-capture UDP stream's wire format: the contract the simulator's publisher
(sim_bridge/px4sitl/mocap.py) and the companion's reader (companion/mocap.py) each implement.
Constants only; specified in docs/px4.md ("Motion capture through the companion").

One pose per UDP datagram, POSE_LEN = 56 bytes, little-endian (struct POSE_FORMAT):

    offset  size  field
    0       4     magic        b"ARQM"
    4       1     version      VERSION (1)
    5       1     flags        bit 0 (FLAG_VELOCITY): the velocity fields are valid; bit 1
                               (FLAG_SIM_CLOCK): t_capture_us is a simulation clock, which need not
                               run at the wall clock's rate (a receiver cannot judge lateness from it)
    6       2     seq          uint16, +1 per pose, wraps at 2**16
    8       8     t_capture_us uint64, the publisher's clock at the capture [us]
    16      12    pos_nwu_m    3 x float32, body centre in the lab frame (x north/forward, y west, z up)
    28      16    q_wxyz       4 x float32, attitude body FLU -> lab NWU, w first
    44      12    vel_nwu_m_s  3 x float32 (NaN when flag bit 0 is clear)

Frames are the project's own (NWU world, FLU body); PX4's NED/FRD appear only where the companion
builds its ODOMETRY message.
"""
from __future__ import annotations

import struct

MAGIC = b"ARQM"
VERSION = 1
FLAG_VELOCITY = 0x01
FLAG_SIM_CLOCK = 0x02
POSE_FORMAT = "<4sBBHQ3f4f3f"
POSE_LEN = struct.calcsize(POSE_FORMAT)  # 56
#: The rate the simulator publishes at: the paper's motion capture (Section V-A).
DEFAULT_RATE_HZ = 200.0
SEQ_MODULO = 1 << 16

assert POSE_LEN == 56
