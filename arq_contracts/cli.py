"""Shared shell for the two console scripts: lazy subcommand dispatch and one-line errors."""
from __future__ import annotations

import argparse
import importlib
import json
import sys
from typing import Callable, Sequence

from arq_contracts.errors import UserError


def add_handler(parser: argparse.ArgumentParser, target: str) -> None:
    """Attach `module:function` as the handler; the module is imported only when the command runs."""
    parser.set_defaults(_handler=target)


def run_cli(parser: argparse.ArgumentParser, argv: Sequence[str] | None) -> int:
    """Parse, dispatch to the handler(args) -> int, and turn user errors into one line + exit 2."""
    args = parser.parse_args(argv)
    target = getattr(args, "_handler", None)
    if target is None:
        parser.print_help()
        return 2
    module_name, func_name = target.split(":")
    try:
        handler: Callable[[argparse.Namespace], int] = getattr(importlib.import_module(module_name), func_name)
        return int(handler(args) or 0)
    except UserError as exc:
        print(f"{parser.prog}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"{parser.prog}: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:
        return 141


def print_json(obj) -> None:
    """Print one JSON object on stdout (the --json contract: nothing else on stdout)."""
    json.dump(obj, sys.stdout, allow_nan=False)
    sys.stdout.write("\n")
    sys.stdout.flush()
