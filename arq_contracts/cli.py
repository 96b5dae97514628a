"""Shared shell for the two console scripts: parser class, lazy dispatch, one-line errors, logging.

- `CliParser`: defaults in --help, and every argparse error (a bad value from an arq_contracts.cli_checks
  validator, a missing option, an unknown choice) becomes ONE line, "arq-sim serve: error: --duration
  must be a number > 0, got '-1'", and exit status 2 (no usage block, no traceback).
- `add_verbosity`: -v/--verbose and -q/--quiet on every (sub)command; `run_cli` configures `logging`
  from them (INFO by default, -v DEBUG, -q WARNING, -qq ERROR). Events are log records on stderr;
  results and the --json object are the only things on stdout.
"""
from __future__ import annotations

import argparse
import importlib
import json
import logging
import re
import sys
from typing import Callable, Iterator, NoReturn, Sequence

from arq_contracts.errors import UserError

log = logging.getLogger(__name__)

#: Loggers of the project's packages (configured by run_cli; third-party loggers are left alone).
PROJECT_LOGGERS = ("arq_contracts", "arq_experiments", "companion", "sim_bridge")


class HelpFormatter(argparse.ArgumentDefaultsHelpFormatter):
    """Shows "(default: X)" for options whose default is a value (not for flags and unset options)."""

    def _get_help_string(self, action: argparse.Action) -> str | None:
        if (action.default is None or action.default is False or action.default == argparse.SUPPRESS
                or isinstance(action, argparse._CountAction)):
            return action.help
        return super()._get_help_string(action)


class CliUsageError(Exception):
    """An argparse error, carried to run_cli instead of argparse's print-usage-and-exit."""

    def __init__(self, prog: str, message: str):
        super().__init__(message)
        self.prog = prog
        self.message = message


# argparse says "argument --speed: must be ..."; handler errors say "--speed must be ...": one style
_ARG_PREFIX = re.compile(r"^argument ([^:]+): (must .*|'.*)$", re.S)


class CliParser(argparse.ArgumentParser):
    """ArgumentParser with HelpFormatter and one-line errors (raised as CliUsageError, see run_cli).

    Subparsers made by add_subparsers are CliParsers too (argparse uses type(self) for them).
    """

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:  # type: ignore[override]
        m = _ARG_PREFIX.match(message)
        if m:
            message = f"{m.group(1).split('/')[0]} {m.group(2)}"
        raise CliUsageError(self.prog, f"{message} (see {self.prog} --help)")


def add_handler(parser: argparse.ArgumentParser, target: str) -> None:
    """Attach `module:function` as the handler; the module is imported only when the command runs."""
    parser.set_defaults(_handler=target)


def add_verbosity(parser: argparse.ArgumentParser) -> None:
    """-v/-q on `parser` and on every subcommand below it, so they work before or after the command name."""

    def add(p: argparse.ArgumentParser, root: bool) -> None:
        default = 0 if root else argparse.SUPPRESS
        p.add_argument("-v", "--verbose", action="count", default=default, help="more log output (debug records)")
        p.add_argument("-q", "--quiet", action="count", default=default,
                       help="less log output: warnings and errors only (-qq: errors only)")
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                for sub in dict.fromkeys(action.choices.values()):
                    sub.set_defaults(_help_parser=sub)
                    add(sub, False)

    parser.set_defaults(_help_parser=parser)
    add(parser, True)


def iter_parsers(parser: argparse.ArgumentParser) -> Iterator[tuple[tuple[str, ...], argparse.ArgumentParser]]:
    """Yield (command words, parser) for `parser` and every subcommand below it (aliases once)."""

    def walk(p, words):
        yield words, p
        for action in p._actions:
            if isinstance(action, argparse._SubParsersAction):
                seen = set()
                for name, sub in action.choices.items():
                    if id(sub) not in seen:
                        seen.add(id(sub))
                        yield from walk(sub, (*words, name))

    yield from walk(parser, ())


class _StderrHandler(logging.StreamHandler):
    """Writes to whatever sys.stderr is at the time of the record (tests swap it)."""

    def __init__(self) -> None:
        super().__init__(sys.stderr)

    @property
    def stream(self):  # type: ignore[override]
        return sys.stderr

    @stream.setter
    def stream(self, value) -> None:
        pass


_handler: logging.Handler | None = None


def setup_logging(verbosity: int) -> None:
    """Project loggers to stderr, message only; verbosity 0 INFO, >0 DEBUG, -1 WARNING, <= -2 ERROR."""
    global _handler
    if verbosity > 0:
        level = logging.DEBUG
    else:
        level = {0: logging.INFO, -1: logging.WARNING}.get(verbosity, logging.ERROR)
    if _handler is None:
        _handler = _StderrHandler()
        _handler.setFormatter(logging.Formatter("%(message)s"))
    for name in PROJECT_LOGGERS:
        lg = logging.getLogger(name)
        if _handler not in lg.handlers:
            lg.addHandler(_handler)
        lg.setLevel(level)


def run_cli(parser: argparse.ArgumentParser, argv: Sequence[str] | None) -> int:
    """Parse, dispatch to the handler(args) -> int, and turn user errors into one line + exit 2."""
    try:
        args = parser.parse_args(argv)
    except CliUsageError as exc:
        print(f"{exc.prog}: error: {exc.message}", file=sys.stderr)
        return 2
    setup_logging(getattr(args, "verbose", 0) - getattr(args, "quiet", 0))
    log.debug("%s: arguments %s", parser.prog, {k: v for k, v in vars(args).items() if not k.startswith("_")})
    target = getattr(args, "_handler", None)
    if target is None:
        getattr(args, "_help_parser", parser).print_help()
        return 2
    module_name, func_name = target.split(":")
    try:
        handler: Callable[[argparse.Namespace], int] = getattr(importlib.import_module(module_name), func_name)
        return int(handler(args) or 0)
    except UserError as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
    except ModuleNotFoundError as exc:
        # the companion-only install (the Odroid's) has the arq-sim script but not the simulator's packages
        top = (exc.name or "").split(".")[0]
        if not top or top in PROJECT_LOGGERS:  # our own packages: a broken install or a bug
            raise
        print(f"{parser.prog}: error: this command needs the Python package {top!r}, which this install lacks "
              "(the simulator's dependencies: pip install 'arq-stack[sim]')", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{parser.prog}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 141


def print_json(obj: object) -> None:
    """Print one JSON object on stdout (the --json contract: nothing else on stdout)."""
    json.dump(obj, sys.stdout, allow_nan=False)
    sys.stdout.write("\n")
    sys.stdout.flush()
