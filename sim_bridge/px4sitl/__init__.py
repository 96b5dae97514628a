"""Real PX4 SITL in the loop: our physics as PX4's simulator (simulator_mavlink over TCP 4560+i).

locate (where a PX4 build is), process (PX4 as a child process), hil_codec (our world <-> PX4's
HIL messages, pure), mocap (motion capture for EKF2), bridge (TCP server + lockstep exchange),
world (World with PX4 as its autopilot), params (PX4 parameters for ARQ/Quad, docs/deploy files),
session (one run: all of the above), ulog (PX4's logs read with pyulog). See docs/px4.md.
"""
