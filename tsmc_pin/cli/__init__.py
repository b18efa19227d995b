"""The ``tsmc-pin`` command line.

Each subcommand lives in its own module of this package with two functions:
``register(subparsers)`` adds its parser (and sets ``func``), and the ``func`` it sets takes
the parsed arguments and returns the exit status. This module only dispatches and turns
errors into exit codes:

* 0 success, 1 a check failed or an unexpected internal error, 2 bad input (a
  :class:`~tsmc_pin.errors.TsmcPinError`, or a bad command line), 130 interrupted (Ctrl-C),
  143 terminated (SIGTERM, handled like Ctrl-C).

Bad input gets one line on stderr, ``tsmc-pin: error: ...``, and a ``hint:`` line where one
helps; a traceback only with ``--debug``. Text from files (names, paths, messages built from
them, log lines) is printed through :func:`tsmc_pin._text.printable`: no escape sequence
from a file reaches the terminal.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import re
import sys
from collections.abc import Sequence
from typing import NoReturn

from .._text import printable
from .._version import __version__
from ..errors import TsmcPinError
from ._common import interrupted_status, stop_signals, stopped_by, unhandled_signal
from ._stderr import CurrentStderr, native_stderr_to_log, warnings_to_log

#: Subcommand modules, in the order ``--help`` lists them.
SUBCOMMANDS = ("verify", "replicate", "simulate", "view", "inspect", "sweep")

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_BAD_INPUT = 2
EXIT_INTERRUPTED = 130


class ArgumentParser(argparse.ArgumentParser):
    """An argparse parser whose errors are one line, like the rest of the CLI's."""

    def error(self, message: str) -> NoReturn:
        sys.stderr.write(f"{self.prog}: error: {_clipped(message)} (see '{self.prog} --help')\n")
        raise SystemExit(EXIT_BAD_INPUT)


#: The longest quoted argument an argparse error repeats (``--xacro-arg`` may be 100 kB).
MAX_ECHO = 80


def _clipped(message: str) -> str:
    """An argparse message as one printable line, each long quoted argument cut short."""

    def cut(match: re.Match[str]) -> str:
        quoted = match.group(0)
        if len(quoted) <= MAX_ECHO:
            return quoted
        return f"{quoted[: MAX_ECHO - 4]}...{quoted[0]} ({len(quoted) - 2} characters)"

    text = re.sub(r"'[^']*'|\"[^\"]*\"", cut, _one_line(message))
    return text if len(text) <= 4 * MAX_ECHO else text[: 4 * MAX_ECHO - 3] + "..."


def build_parser() -> ArgumentParser:
    """The full ``tsmc-pin`` parser with every available subcommand."""
    parser = ArgumentParser(
        prog="tsmc-pin",
        description="Terminal sliding mode control of URDF robot arms on Pinocchio: verify the "
        "paper's model, replicate its experiment, simulate and view any arm.",
        epilog="Run 'tsmc-pin COMMAND --help' for the options of a command.",
    )
    parser.add_argument("--version", action="version", version=f"tsmc-pin {__version__}")
    parser.add_argument("--debug", action="store_true", help="show tracebacks and debug logging")
    subparsers = parser.add_subparsers(
        title="commands", dest="command", metavar="COMMAND", parser_class=ArgumentParser
    )
    for name in SUBCOMMANDS:
        try:
            module = importlib.import_module(f"{__name__}.{name}")
        except ModuleNotFoundError as err:
            if err.name != f"{__name__}.{name}":
                raise
            continue
        module.register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``tsmc-pin`` console script. Returns the exit status."""
    try:
        parser = build_parser()
        args = parser.parse_args(argv)
    except KeyboardInterrupt:  # Ctrl-C while the subcommands are imported
        print("tsmc-pin: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    configured = bool(logging.getLogger().handlers)  # by an embedding program, or pytest
    logging.basicConfig(
        level=logging.DEBUG if args.debug else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
        stream=CurrentStderr(),
    )
    if not configured:
        for handler in logging.getLogger().handlers:
            handler.setFormatter(_PrintableFormatter(handler.formatter))
    if args.command is None:
        parser.print_help()
        return EXIT_BAD_INPUT
    with native_stderr_to_log(), warnings_to_log():
        return _dispatch(args)


def _dispatch(args: argparse.Namespace) -> int:
    """Run the subcommand; turn errors into one line and an exit status."""
    stdout = sys.stdout  # `--json -` sends the report to stderr (see _common.check_outputs)
    try:
        with stop_signals():
            return int(args.func(args))
    except TsmcPinError as err:
        if args.debug:
            raise
        print(f"tsmc-pin: error: {_one_line(str(err))}", file=sys.stderr)
        if err.hint:
            print(f"hint: {_one_line(err.hint)}", file=sys.stderr)
        return EXIT_BAD_INPUT
    except KeyboardInterrupt:
        print(f"tsmc-pin: {stopped_by()}", file=sys.stderr)
        return interrupted_status()
    except BrokenPipeError:  # e.g. `tsmc-pin verify | head`
        return EXIT_OK
    except Exception as err:
        if args.debug:
            raise
        if unhandled_signal():  # library clean-up raised in place of the KeyboardInterrupt
            print(
                f"tsmc-pin: {stopped_by()} ({type(err).__name__} while stopping: "
                f"{_one_line(str(err))})",
                file=sys.stderr,
            )
            return interrupted_status()
        print(
            f"tsmc-pin: internal error: {type(err).__name__}: {_one_line(str(err))} "
            "(run with --debug for the traceback, and please report it)",
            file=sys.stderr,
        )
        return EXIT_FAILED
    finally:
        sys.stdout = stdout


#: The longest message a CLI error line carries: a name or path from a file may be megabytes
#: (a 300 000-character URDF path, a 4 MB joint name in a result); the middle is cut.
MAX_MESSAGE = 1000


def _one_line(text: str) -> str:
    """``text`` with its line breaks folded and control characters escaped: one safe line, at
    most :data:`MAX_MESSAGE` characters (its start and its end kept)."""
    return _bounded(printable(" ".join(str(text).split())))


def _bounded(line: str) -> str:
    """``line`` cut in the middle to at most :data:`MAX_MESSAGE` characters."""
    if len(line) <= MAX_MESSAGE:
        return line
    keep = MAX_MESSAGE - 40  # the marker takes at most 40 characters
    head = keep * 2 // 3
    marker = f" ...[{len(line) - keep} characters cut]... "
    return line[:head] + marker + line[len(line) - (keep - head) :]


class _PrintableFormatter(logging.Formatter):
    """Log lines with control characters escaped (a warning may quote a name from a file)."""

    def __init__(self, inner: logging.Formatter | None) -> None:
        super().__init__()
        self.inner = inner or logging.Formatter()

    def format(self, record: logging.LogRecord) -> str:
        safe = logging.makeLogRecord(record.__dict__)
        safe.msg, safe.args = _bounded(printable(record.getMessage())), None  # as the errors
        return printable(self.inner.format(safe), keep_newlines=True)  # a traceback keeps its lines


def run() -> NoReturn:  # pragma: no cover - thin wrapper used by python -m
    sys.exit(main())
