"""Finding a PX4 build, instance indices that never collide, PX4's environment, failures as one line."""
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from arq_contracts.errors import UserError
from sim_bridge.px4sitl.locate import locate_px4
from sim_bridge.px4sitl.process import InstanceLock, Px4Error, Px4Mode, Px4Process, px4_environment


def fake_build(tmp_path: Path, script: str) -> Path:
    """A folder shaped like a PX4 SITL build whose bin/px4 is a shell script."""
    root = tmp_path / "px4"
    (root / "bin").mkdir(parents=True)
    (root / "etc" / "init.d-posix").mkdir(parents=True)
    (root / "etc" / "init.d-posix" / "rcS").write_text("")
    (root / "bin" / "px4-alias.sh").write_text("alias commander='px4-commander --instance $px4_instance'\n")
    px4 = root / "bin" / "px4"
    px4.write_text("#!/bin/sh\n" + textwrap.dedent(script))
    px4.chmod(0o755)
    return root


def test_locate_needs_a_folder(tmp_path):
    with pytest.raises(UserError, match="--px4 DIR or set ARQ_PX4_DIR"):
        locate_px4(None, environ={})
    with pytest.raises(UserError, match="does not exist"):
        locate_px4(str(tmp_path / "nope"), environ={})
    with pytest.raises(UserError, match="no executable bin/px4"):
        locate_px4(str(tmp_path), environ={})
    root = fake_build(tmp_path, "exit 0")
    assert locate_px4(None, environ={"ARQ_PX4_DIR": str(root)}).root == root.resolve()
    assert locate_px4(str(root), environ={"ARQ_PX4_DIR": "/elsewhere"}).root == root.resolve()  # --px4 wins


def test_instance_locks_never_share_an_index(tmp_path):
    with InstanceLock(0, 9, lock_dir=tmp_path) as a, InstanceLock(0, 9, lock_dir=tmp_path) as b:
        assert a.index != b.index
        # another process sees both taken
        code = ("import sys; from pathlib import Path; from sim_bridge.px4sitl.process import InstanceLock;"
                f"l = InstanceLock(0, 9, lock_dir=Path({str(tmp_path)!r})); print(l.index)")
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
        assert int(out) not in (a.index, b.index)
    # released: the first index is free again (a crashed holder's flock goes with its process)
    with InstanceLock(0, 9, lock_dir=tmp_path) as c:
        assert c.index == min(a.index, b.index)


def test_instance_lock_runs_out_in_one_line(tmp_path):
    with InstanceLock(3, 3, lock_dir=tmp_path):
        with pytest.raises(UserError, match=r"no free PX4 instance index in 3\.\.3"):
            InstanceLock(3, 3, lock_dir=tmp_path)


def test_environment_sets_model_and_parameters(tmp_path):
    env = px4_environment(Px4Mode.EXTERNAL, {"EKF2_EV_CTRL": 15, "MPC_THR_HOVER": 0.58}, tmp_path,
                          base={"PATH": "/usr/bin", "PX4_PARAM_STALE": "1", "HOME": "/root"})
    assert env["PX4_SIM_MODEL"] == "none_iris" and "PX4_SIMULATOR" not in env
    assert env["PX4_PARAM_EKF2_EV_CTRL"] == "15" and env["PX4_PARAM_MPC_THR_HOVER"] == "0.58"
    assert "PX4_PARAM_STALE" not in env and env["HOME"] == "/root"
    assert env["PATH"].startswith(str(tmp_path))
    sih = px4_environment(Px4Mode.SIH, {}, tmp_path, base={})
    assert (sih["PX4_SIMULATOR"], sih["PX4_SIM_MODEL"]) == ("sihsim", "sihsim_quadx")
    with pytest.raises(UserError, match="not a PX4 name"):
        px4_environment(Px4Mode.SIH, {"bad name": 1}, tmp_path, base={})


def test_px4_that_fails_to_boot_is_one_line_with_its_log(tmp_path):
    root = fake_build(tmp_path, """
        echo "INFO  [px4] instance: $3"
        echo "ERROR [simulator_mavlink] something is broken"
        exit 3
    """)
    p = Px4Process(locate_px4(str(root), environ={}), Px4Mode.SIH, tmp_path / "run", 4).start()
    try:
        with pytest.raises(Px4Error) as e:
            p.wait_for("Ready for takeoff", timeout_s=10.0)
        msg = str(e.value)
        assert "\n" not in msg and "exited with code 3" in msg and "something is broken" in msg
        assert "instance 4" in msg
    finally:
        p.stop()


def test_px4_whose_startup_script_fails_is_reported_at_once(tmp_path):
    root = fake_build(tmp_path, """
        echo "ERROR [px4] Startup script returned with return value: 256"
        exec sleep 30
    """)
    p = Px4Process(locate_px4(str(root), environ={}), Px4Mode.EXTERNAL, tmp_path / "run", 4).start()
    try:
        with pytest.raises(Px4Error, match="start-up script failed.*return value: 256"):
            p.wait_for("Ready for takeoff", timeout_s=20.0)
    finally:
        p.stop(timeout_s=1.0)


def test_px4_that_never_gets_ready_times_out(tmp_path):
    root = fake_build(tmp_path, "echo booting; exec sleep 30\n")
    p = Px4Process(locate_px4(str(root), environ={}), Px4Mode.SIH, tmp_path / "run", 5).start()
    t0 = time.monotonic()
    try:
        with pytest.raises(Px4Error, match=r"was not ready within 0\.5 s .*booting"):
            p.wait_for("Ready for takeoff", timeout_s=0.5, what="was not ready")
    finally:
        p.stop(timeout_s=1.0)
    assert time.monotonic() - t0 < 5.0
    assert not p.alive()


def test_stop_is_clean_and_collects_ulogs(tmp_path):
    # a PX4 stand-in that writes a log file under its working directory and exits on SIGINT
    root = fake_build(tmp_path, """
        mkdir -p log/2026-01-01 && echo data > log/2026-01-01/10_00_00.ulg
        trap 'echo "PX4 Exiting..."; exit 0' INT
        while true; do sleep 0.05; done
    """)
    p = Px4Process(locate_px4(str(root), environ={}), Px4Mode.EXTERNAL, tmp_path / "run", 6).start()
    time.sleep(0.5)
    assert p.alive()
    assert p.stop(timeout_s=5.0) == 0
    assert [x.name for x in p.ulogs] == ["2026-01-01_10_00_00.ulg"]
    assert (tmp_path / "run" / "rootfs" / "bin" / "px4-commander").is_symlink()
    assert "PX4 Exiting" in p.log_text()


def test_offboard_port_follows_the_runs_own_rc_mavlink():
    from sim_bridge.px4sitl.process import offboard_port

    # stock PX4 sends every instance past 9 to 14549; each run's own px4-rc.mavlink does not (below)
    assert [offboard_port(i) for i in (0, 9, 10, 19, 39)] == [14540, 14549, 14550, 14559, 14579]


def test_each_instance_above_9_gets_its_own_offboard_port():
    from sim_bridge.px4sitl.process import own_offboard_rc

    stock = ("udp_offboard_port_local=$((14580+px4_instance))\n"
             "udp_offboard_port_remote=$((14540+px4_instance))\n"
             '[ "$px4_instance" -gt 9 ] && udp_offboard_port_remote=14549 # use the same ports for more than 10\n'
             "mavlink start -x -u $udp_offboard_port_local -m onboard -o $udp_offboard_port_remote\n")
    own = own_offboard_rc(stock)
    assert "14549" not in own and own == stock.replace(stock.splitlines(True)[2], "")
    for i in (9, 30, 39):  # what sh computes from the copy: 14540 + i, never the shared 14549
        out = subprocess.run(["sh", "-c", own.replace("mavlink start", "echo"), "sh"], capture_output=True, text=True,
                             env={"px4_instance": str(i), "PATH": "/usr/bin:/bin"}).stdout
        assert out.split()[-1] == str(14540 + i)


def test_px4_finds_the_run_folders_rc_mavlink_first(tmp_path):
    from sim_bridge.px4sitl.process import _lay_out_bin

    root = fake_build(tmp_path, "exit 0")
    (root / "etc" / "init.d-posix" / "px4-rc.mavlink").write_text(
        '[ "$px4_instance" -gt 9 ] && udp_offboard_port_remote=14549\necho $udp_offboard_port_remote\n')
    bin_dir = tmp_path / "run" / "bin"
    _lay_out_bin(locate_px4(str(root), environ={}), bin_dir)
    env = px4_environment(Px4Mode.EXTERNAL, {}, bin_dir, base={"PATH": "/usr/bin:/bin"})
    # as rcS: PATH gets etc/init.d-posix appended, then `. px4-rc.mavlink`
    out = subprocess.run(["sh", "-c", f'PATH="$PATH:{root}/etc/init.d-posix"; px4_instance=30; '
                          'udp_offboard_port_remote=14570; . px4-rc.mavlink'], env=env, capture_output=True, text=True)
    assert out.stdout.strip() == "14570", out


def test_instance_range_is_checked(tmp_path):
    from sim_bridge.px4sitl.process import INSTANCE_MAX

    with InstanceLock(30, INSTANCE_MAX, lock_dir=tmp_path) as lk:
        assert 30 <= lk.index <= INSTANCE_MAX
    for bad in ((5, 4), (-1, 3), (30, INSTANCE_MAX + 1), (1.5, 3)):
        with pytest.raises(UserError, match="PX4 instance range"):
            InstanceLock(*bad, lock_dir=tmp_path)
