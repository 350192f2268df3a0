"""The `gcs` command line: parse, call the command module, turn typed errors into one line.

Each command lives in gcs/commands/<name>.py with `register(subparsers)` (adds its parser and
sets `func`) and a `run(args) -> int`. This module only dispatches and reports errors.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import os
import signal
import sys
import threading
from collections.abc import Sequence
from typing import NoReturn

from gcs.errors import GcsError
from planner.errors import PlanningError

COMMANDS = ("demo", "plan", "validate", "sim", "upload", "download", "param", "fly", "tui")


class OneLineParser(argparse.ArgumentParser):
    """Usage errors as one line on stderr and exit 2 (argparse prints the whole usage)."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: {message} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="gcs", description="spray-gcs: plan, simulate and upload crop-spraying missions"
    )
    parser.add_argument("-v", "--verbose", action="store_true", help="log progress to stderr")
    subparsers = parser.add_subparsers(dest="command", required=True)
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"gcs.commands.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"gcs.commands.{name}":
                raise
            continue
        module.register(subparsers)
    return parser


class Terminated(BaseException):
    """SIGTERM or SIGHUP, raised where the program is so that cleanup (temporary files) runs."""

    def __init__(self, signum: int) -> None:
        super().__init__(signum)
        self.signum = signum


def _raise_terminated(signum: int, _frame: object) -> None:
    raise Terminated(signum)


def _catch_termination() -> None:
    """Turn SIGTERM/SIGHUP into an exception (the default would end the process at once and
    leave temporary files behind); only the main thread may install handlers."""
    if threading.current_thread() is not threading.main_thread():
        return
    for name in ("SIGTERM", "SIGHUP"):
        signum = getattr(signal, name, None)
        if signum is not None and signal.getsignal(signum) in (signal.SIG_DFL, None):
            signal.signal(signum, _raise_terminated)
    if sys.unraisablehook is not _signal_not_lost:
        global _default_unraisablehook
        _default_unraisablehook = sys.unraisablehook
        sys.unraisablehook = _signal_not_lost


_default_unraisablehook = sys.unraisablehook
_RESEND_AFTER_S = 0.02


def _signal_not_lost(unraisable: sys.UnraisableHookArgs) -> None:
    """A signal's exception raised inside a C callback (numba's LLVM object cache calls back
    through ctypes while it compiles) cannot propagate: Python would print "Exception ignored"
    and carry on as if nothing came. Print nothing and send the signal again a moment later,
    when the callback has returned, so that it stops the program the usual way."""
    exc = unraisable.exc_value
    if isinstance(exc, Terminated):
        signum = exc.signum
    elif isinstance(exc, KeyboardInterrupt):
        signum = int(signal.SIGINT)
    else:
        _default_unraisablehook(unraisable)
        return
    resend = threading.Timer(_RESEND_AFTER_S, os.kill, args=(os.getpid(), signum))
    resend.daemon = True
    resend.start()


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    _catch_termination()
    logging.basicConfig(
        level=logging.INFO if args.verbose else logging.WARNING,
        format="%(levelname)s %(name)s: %(message)s",
    )
    try:
        return int(args.func(args))
    except (PlanningError, GcsError) as exc:
        print(f"gcs {args.command}: {exc}", file=sys.stderr)
        return 2
    except BrokenPipeError:
        # The reader of our output went away (`gcs plan ... | head`): not an error of ours.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 0
    except OSError as exc:
        # A file or device problem no reader caught: still one line naming the file.
        where = f"{exc.filename}: " if exc.filename else ""
        print(f"gcs {args.command}: {where}{exc.strerror or exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"gcs {args.command}: interrupted", file=sys.stderr)
        return 130
    except Terminated as stop:
        return _stopped(args.command, stop)
    except SystemError as exc:
        # a signal that arrives inside a compiled (numba) kernel surfaces as a SystemError
        # "returned a result with an exception set", the interrupt being its context
        cause = exc.__cause__ or exc.__context__
        if isinstance(cause, Terminated):
            return _stopped(args.command, cause)
        if isinstance(cause, KeyboardInterrupt):
            print(f"gcs {args.command}: interrupted", file=sys.stderr)
            return 130
        raise


def _stopped(command: str, stop: Terminated) -> int:
    print(f"gcs {command}: stopped by {signal.Signals(stop.signum).name}", file=sys.stderr)
    return 128 + stop.signum


if __name__ == "__main__":
    sys.exit(main())
