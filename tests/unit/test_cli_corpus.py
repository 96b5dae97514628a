"""The bad-command-line corpus: every option of every subcommand of both CLIs, fed bad values.

Generated from the argparse trees (arq_contracts.cli.iter_parsers), so a new option is covered
the day it is added. For each (subcommand, option, value) the command runs in-process through
main(argv) with each try bounded by an interval timer, and must either
  - refuse: exit status 2, exactly one line on stderr naming the option, nothing on stdout, or
  - accept the value (it is legitimately valid) and reach its first unit of real work.
"Real work" is stubbed (mocks: this is a unit test) at the points listed in WORK_STARTS, so what is
tested is precisely that every check runs BEFORE the work: a bad --plots folder after 6 s of
computing is the kind of failure this catches. No try may raise (a traceback) or run out of time
(a hang). tests/integration/test_cli_bad_input.py runs a sample of these in real subprocesses.
"""
from __future__ import annotations

import argparse
import io
import os
import signal
import sys
import time
from contextlib import redirect_stderr, redirect_stdout

import pytest

from arq_contracts.cli import iter_parsers
from arq_experiments import cli as sim_cli
from companion import cli as companion_cli

CLIS = {"arq-sim": sim_cli, "arq-companion": companion_cli}
TRY_TIMEOUT_S = 5.0  # per command line; a try takes milliseconds unless it hangs

#: A minimal valid command line per subcommand (options under test replace their entry here).
#: {tmp} is the test's folder; serve binds port 0 so tries never collide.
BASELINES: dict[tuple[str, ...], list[str]] = {
    ("arq-sim", "validate"): [],
    ("arq-sim", "impact-sweep"): [],
    ("arq-sim", "serve"): ["--mavlink-bind=udp://127.0.0.1:0", "--gcs-bind=udp://127.0.0.1:0", "--duration=0.05"],
    ("arq-sim", "experiment", "collision"): ["--robot=arq", "--speed=2", "--trials=1"],
    ("arq-sim", "experiment", "step"): ["--robot=quad"],
    ("arq-sim", "experiment", "circle"): ["--robot=quad"],
    ("arq-sim", "sweep"): ["{tmp}/spec.toml", "--out={tmp}/sweep-out", "--workers=1"],
    ("arq-sim", "sweep-report"): ["{tmp}"],
    ("arq-companion", "run"): ["--mavlink=udpin://127.0.0.1:0", "--hall=loop://"],
    ("arq-companion", "hall-decode"): ["{tmp}/capture.bin"],
    ("arq-companion", "hall-monitor"): ["--hall=loop://", "--duration=0.05"],
    ("arq-companion", "hall-calibrate"): ["--hall=loop://", "--lengths=0.19,0.17,0.15", "--out={tmp}/cal.toml", "--yes"],
    ("arq-companion", "link-check"): ["--mavlink=udpin://127.0.0.1:0", "--timeout=0.05"],
}

#: The first unit of real work of each command (module, attribute): reaching one means every
#: argument was accepted.
WORK_STARTS = [
    ("arq_experiments.validation", "run_impact"),  # validate, impact-sweep
    ("sim_bridge.lockstep.Lockstep", "__init__"),  # every experiment
    ("sim_bridge.serve.Server", "run"),  # serve: after sockets, pty, world and files are open
    ("companion.mavlink.link.MavlinkTransport", "wait_autopilot"),  # run, link-check
    ("companion.hall.link.HallLink", "poll"),  # hall-monitor, hall-calibrate (after the port opened)
    ("arq_experiments.sweep", "run_sweep"),  # sweep: after the spec was loaded and checked
    ("arq_experiments.sweep_report", "report"),  # sweep-report: after the folder was checked
]


class WorkStarted(Exception):
    """Raised by the stubs: the command accepted its arguments and began its work."""


class Hang(Exception):
    """Raised by the interval timer: the try ran out of time."""


def bad_values(tmp) -> list[str]:
    binary = tmp / "binary.dat"
    binary.write_bytes(bytes(range(256)) * 4)
    plain = tmp / "plain.txt"
    plain.write_text("x")
    return ["nan", "inf", "-inf", "NaN", "1e400", "-1", "-1e9", "0", "1e9", "99999", "2.5", "", " ", "abc",
            "1,nan", "0,0,0", str(binary), "/dev/zero", "/dev/null", "/proc/arq-no-such-dir/x", f"{plain}/x",
            "/nonexistent/file", "udp://127.0.0.1:99999", "udpin://127.0.0.1:99999", "udp://127.0.0.1:0",
            "udpout://256.1.1.1:14540", "serial:/dev/zero:0", "tcp://:-1", "none"]


def leaf_commands():
    """(cli name, command words, parser) for every subcommand that runs something."""
    for cli_name, mod in CLIS.items():
        for words, parser in iter_parsers(mod.build_parser()):
            if parser.get_default("_handler"):
                yield cli_name, words, parser


def options_of(parser: argparse.ArgumentParser):
    """Actions that take a value (not --help, -v/-q or flags)."""
    for a in parser._actions:
        if isinstance(a, (argparse._HelpAction, argparse._CountAction, argparse._StoreTrueAction,
                          argparse._StoreConstAction, argparse._SubParsersAction)):
            continue
        yield a


def option_name(action: argparse.Action) -> str:
    return action.option_strings[0] if action.option_strings else (action.metavar or action.dest)


def argv_with(baseline: list[str], action: argparse.Action, value: str) -> list[str]:
    if not action.option_strings:  # the positional: replaces the baseline's
        return [a for a in baseline if a.startswith("-")] + [value]
    opts = set(action.option_strings)
    kept = [a for a in baseline if a.split("=", 1)[0] not in opts]
    return kept + [f"{action.option_strings[0]}={value}"]  # "=": values such as -inf stay values


@pytest.fixture
def stubbed(monkeypatch, tmp_path):
    """Stub the work starts, run in tmp_path (relative paths land there), give a valid capture file."""
    import importlib

    for target, attr in WORK_STARTS:
        mod_name, _, cls_name = target.rpartition(".")
        try:
            owner = getattr(importlib.import_module(mod_name), cls_name)
        except (ImportError, AttributeError):
            owner = importlib.import_module(target)

        def stop(*args, _where=f"{target}.{attr}", **kwargs):
            raise WorkStarted(_where)

        monkeypatch.setattr(owner, attr, stop)
    monkeypatch.chdir(tmp_path)
    (tmp_path / "capture.bin").write_bytes(b"")
    (tmp_path / "spec.toml").write_text('[grid]\nrobot = ["arq"]\nspeed_m_s = [2.0]\npitch_deg = [0.0]\nseeds = 1\n')
    return tmp_path


def _alarm(signum, frame):
    raise Hang()


def run_try(main, argv: list[str]) -> tuple[str, int | None, str, str, float]:
    """-> (outcome 'exit'|'work'|'hang'|'raised:<type>', exit code, stdout, stderr, seconds)."""
    out, err = io.StringIO(), io.StringIO()
    old = signal.signal(signal.SIGALRM, _alarm)
    signal.setitimer(signal.ITIMER_REAL, TRY_TIMEOUT_S)
    t0 = time.monotonic()
    code = None
    try:
        with redirect_stdout(out), redirect_stderr(err):
            code = main(argv)
        outcome = "exit"
    except WorkStarted:
        outcome = "work"
    except Hang:
        outcome = "hang"
    except SystemExit as exc:  # argparse's --help; nothing else may exit this way
        outcome, code = "exit", exc.code
    except BaseException as exc:  # noqa: BLE001 - this is what a user would see as a traceback
        outcome = f"raised:{type(exc).__name__}: {exc}"
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, old)
    return outcome, code, out.getvalue(), err.getvalue(), time.monotonic() - t0


def test_every_subcommand_has_a_baseline():
    missing = [words for cli, words, _ in leaf_commands() if (cli, *words) not in BASELINES]
    assert not missing, f"add a minimal valid command line to BASELINES for {missing}"


def test_baselines_reach_their_work(stubbed):
    for cli, words, _ in leaf_commands():
        argv = [*words, *(a.format(tmp=stubbed) for a in BASELINES[(cli, *words)])]
        outcome, code, out, err, _ = run_try(CLIS[cli].main, argv)
        # hall-decode of an empty capture has no stubbed work: it finishes
        assert outcome == "work" or (outcome == "exit" and code == 0), (cli, argv, outcome, code, err)


def test_bad_cli_corpus(stubbed):
    values = bad_values(stubbed)
    tries = refused = accepted = 0
    failures = []
    accepted_lines = []
    per_cmd: dict[str, float] = {}
    slowest = (0.0, None)
    t_start = time.monotonic()
    for cli, words, parser in leaf_commands():
        baseline = [a.format(tmp=stubbed) for a in BASELINES[(cli, *words)]]
        for action in options_of(parser):
            name = option_name(action)
            for value in values:
                argv = [*words, *argv_with(baseline, action, value)]
                outcome, code, out, err, dt = run_try(CLIS[cli].main, argv)
                tries += 1
                per_cmd[" ".join((cli, *words))] = per_cmd.get(" ".join((cli, *words)), 0.0) + dt
                slowest = max(slowest, (dt, argv))
                line = f"{cli} {' '.join(argv)}"
                if outcome == "work" or (outcome == "exit" and code == 0):
                    accepted += 1
                    accepted_lines.append(line)
                elif outcome == "exit":
                    refused += 1
                    lines = err.strip().splitlines()
                    if code != 2 or len(lines) != 1 or out or "Traceback" in err:
                        failures.append(f"{line}: exit {code}, stdout {out[:80]!r}, stderr {err[-300:]!r}")
                    elif name.lower() not in lines[0].lower():
                        failures.append(f"{line}: the message does not name {name}: {lines[0]}")
                else:
                    failures.append(f"{line}: {outcome} {err[-300:]!r}")
    wall_s = time.monotonic() - t_start
    print(f"\nbad-CLI corpus: {tries} command lines, {refused} refused, {accepted} accepted, "
          f"{sum('hang' in f for f in failures)} hangs, {sum('raised' in f for f in failures)} tracebacks, "
          f"{wall_s:.1f} s (slowest {slowest[0]:.2f} s: {slowest[1]})", file=sys.__stderr__)
    if os.environ.get("ARQ_CORPUS_ACCEPTED"):
        print({k: round(v, 2) for k, v in per_cmd.items()}, file=sys.__stderr__)
        print("\n".join(accepted_lines), file=sys.__stderr__)
    assert tries > 500
    assert not failures, f"{len(failures)} of {tries} tries failed:\n" + "\n".join(failures[:40])


def test_every_option_has_help_and_help_shows_defaults():
    for cli, words, parser in leaf_commands():
        text = parser.format_help()
        for action in parser._actions:
            assert action.help, f"{cli} {' '.join(words)} {option_name(action)} has no help text"
        # every option with a default value shows it (flags and unset options do not)
        with_default = [a for a in parser._actions if a.option_strings and a.default is not None
                        and a.default is not False and a.default != argparse.SUPPRESS
                        and not isinstance(a, (argparse._CountAction, argparse._HelpAction))]
        shown = " ".join(text.split())
        for a in with_default:
            default = a.default if isinstance(a.default, (str, int, float)) else None
            assert default is not None and f"(default: {default})" in shown, (cli, words, option_name(a), text)
