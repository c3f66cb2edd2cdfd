"""The ``groundstation`` parser and entry point: one line naming the option on bad input, exit 2.

``build_parser`` adds the top-level options (the embedded default's) and every registered
``Command`` (``commands.COMMANDS``). ``main`` parses (each value checked once by its ``type=``),
checks that the command's extra is installed, runs its ``resolve`` step (checks between options),
then the command: nothing is opened or started before every value has been checked.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Callable, Sequence
from typing import Any, NoReturn

from groundstation.cli import values
from groundstation.cli.commands import COMMANDS, Command
from groundstation.cli.extras import missing_extra_message


class OneLineParser(argparse.ArgumentParser):
    """An ``ArgumentParser`` whose errors are one line on stderr and exit status 2."""

    def error(self, message: str) -> NoReturn:
        print(f"{self.prog}: error: {message}", file=sys.stderr)
        raise SystemExit(2)


def load(target: str) -> Callable[..., Any]:
    """The function named ``"module:function"``."""
    module, _, name = target.partition(":")
    return getattr(importlib.import_module(module), name)


def build_parser(commands: Sequence[Command] = COMMANDS) -> OneLineParser:
    """The argument parser (also used by the docs and tests)."""
    parser = OneLineParser(
        prog="groundstation",
        description="RPD ground station. With no subcommand: simulated vehicle + control loop + TUI.",
    )
    parser.add_argument("--vehicle", default="leonard", help="embedded default: vehicle preset")
    parser.add_argument("--scenario", default="nominal", help="embedded default: simulator scenario")
    parser.add_argument("--headless", action="store_true", help="embedded default: no TUI, print status lines")
    parser.add_argument("--duration", type=values.positive, default=None, help="embedded default: stop after S seconds")
    sub = parser.add_subparsers(dest="command")
    for command in commands:
        load(command.add_arguments)(sub.add_parser(command.name, help=command.help))
    return parser


def subparser(parser: argparse.ArgumentParser, name: str) -> argparse.ArgumentParser:
    """The parser of subcommand ``name``."""
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            return action.choices[name]
    raise KeyError(name)


def parse(
    argv: Sequence[str] | None = None, commands: Sequence[Command] = COMMANDS
) -> tuple[argparse.Namespace, Command | None]:
    """Parse and check ``argv``: the typed values and the chosen command (None: the embedded default).

    Raises:
        SystemExit: a bad value (one line on stderr naming the option, code 2), or ``--help`` (0).
    """
    parser = build_parser(commands)
    args = parser.parse_args(argv)
    command = next((c for c in commands if c.name == args.command), None)
    if command is not None:
        sub = subparser(parser, command.name)
        if command.extra is not None and (line := missing_extra_message(command.extra)):
            sub.error(line)
        if command.resolve is not None:
            load(command.resolve)(sub, args)
    return args, command


def main(argv: Sequence[str] | None = None, commands: Sequence[Command] = COMMANDS) -> int:
    """Entry point of the ``groundstation`` console script."""
    try:
        args, command = parse(argv, commands)
    except SystemExit as exit_:  # a bad value: one line naming the option, exit 2 (or --help: 0)
        return int(exit_.code or 0)
    if command is None:
        from groundstation.launch.embedded import run_embedded

        headless = True if args.headless else None
        return run_embedded(vehicle=args.vehicle, scenario=args.scenario, headless=headless, duration_s=args.duration)
    return int(load(command.run)(args))
