"""The shared CLI shell (arq_contracts.cli): one-line errors, -v/-q logging, --json alone on stdout."""
from __future__ import annotations

import json
import logging

import pytest

from arq_contracts.cli import CliParser, add_handler, add_verbosity, run_cli
from arq_contracts.cli_checks import integer, number, seed

log = logging.getLogger("companion.test_cli_shell")


def _handler(args) -> int:
    log.debug("the debug record")
    log.info("the info record")
    log.warning("the warning record")
    log.error("the error record")
    if args.json:
        from arq_contracts.cli import print_json

        print_json({"ok": True})
    return 0


def _parser() -> CliParser:
    p = CliParser(prog="tool")
    sub = p.add_subparsers(dest="command")
    c = sub.add_parser("go", help="do it")
    c.add_argument("--speed", type=number(0.1, 6.0, unit="m/s"), default=2.0, help="m/s")
    c.add_argument("--seed", type=seed, default=0, help="seed")
    c.add_argument("--n", type=integer(1, 10), help="count")
    c.add_argument("--json", action="store_true", help="JSON")
    add_handler(c, f"{__name__}:_handler")
    add_verbosity(p)
    return p


@pytest.mark.parametrize("argv, shown", [
    (["go"], ["info", "warning", "error"]),
    (["go", "-v"], ["debug", "info", "warning", "error"]),
    (["-v", "go"], ["debug", "info", "warning", "error"]),
    (["go", "-q"], ["warning", "error"]),
    (["-q", "go"], ["warning", "error"]),
    (["go", "-qq"], ["error"]),
])
def test_verbosity(capsys, argv, shown):
    assert run_cli(_parser(), argv) == 0
    out, err = capsys.readouterr()
    assert out == ""
    for level in ("debug", "info", "warning", "error"):
        assert (f"the {level} record" in err) == (level in shown), (argv, err)


def test_json_is_the_only_thing_on_stdout(capsys):
    assert run_cli(_parser(), ["go", "--json", "-v"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out) == {"ok": True} and out.count("\n") == 1
    assert "the info record" in err


@pytest.mark.parametrize("argv, line", [
    (["go", "--speed", "nan"], "tool go: error: --speed must be a number in [0.1, 6] m/s, got 'nan'"),
    (["go", "--speed=-inf"], "tool go: error: --speed must be a number in [0.1, 6] m/s, got '-inf'"),
    (["go", "--seed", "-1"], "tool go: error: --seed must be an integer in [0, 4294967295], got '-1'"),
    (["go", "--n", "1e9"], "tool go: error: --n must be an integer in [1, 10], got '1e9'"),
    (["go", "--bogus"], "tool: error: unrecognized arguments: --bogus"),
    (["stop"], "tool: error: argument command: invalid choice: 'stop'"),
])
def test_argparse_errors_are_one_line_and_exit_2(capsys, argv, line):
    assert run_cli(_parser(), argv) == 2
    out, err = capsys.readouterr()
    assert out == "" and err.count("\n") == 1 and err.startswith(line), err


def test_defaults_are_shown_in_help():
    text = " ".join(_parser()._subparsers._group_actions[0].choices["go"].format_help().split())
    assert "m/s (default: 2.0)" in text and "seed (default: 0)" in text
    assert "count (default" not in text and "JSON (default" not in text  # unset options and flags
