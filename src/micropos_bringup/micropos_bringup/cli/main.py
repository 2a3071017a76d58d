"""``micropos``: the command-line interface (run through the ``./micropos`` wrapper).

Sub-commands live in one module each under this package; each exposes ``add_parser(subparsers)``
and ``run(args) -> int``. ``--json`` options print one JSON object on stdout and nothing else there.
Exit status: 0 success, 1 the job failed, 2 bad input or usage.
"""

from __future__ import annotations

import argparse
import importlib
import os
import re
import signal
import sys
import threading

# Sub-command modules, in the order --help lists them.
COMMANDS = ("run_cmd", "node_cmd", "demo_cmd", "design_cmd", "roundness_cmd", "bag_cmd", "identify_cmd",
            "bench_cmd", "live_cmd")


#: a number or a comma-separated list of numbers that starts with a minus sign: a value, never an option
_NUMBER = r"(\d+\.?\d*|\.\d+)([eE][-+]?\d+)?"
NEGATIVE_NUMBERS = re.compile(rf"^-{_NUMBER}(,[-+]?{_NUMBER})*$")


class ArgumentParser(argparse.ArgumentParser):
    """argparse, with values of either sign after an option: ``--eccentricity-um -310.25,1702.75``, ``-1e-3``.

    argparse takes a word that starts with ``-`` for an option unless it is a plain negative number (``-5``,
    ``-0.5``); here every number in decimal or exponent form, and a comma-separated list of them, is a value.
    No option of this CLI looks like a number, so nothing is lost. Sub-parsers are of this class too.
    """

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self._negative_number_matcher = NEGATIVE_NUMBERS


def build_parser() -> argparse.ArgumentParser:
    parser = ArgumentParser(
        prog="micropos", description="micropos: automatic centring of a roundness standard on an X-Y table (ROS 2).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMANDS:
        try:
            module = importlib.import_module(f"micropos_bringup.cli.{name}")
        except ModuleNotFoundError as exc:
            if exc.name != f"micropos_bringup.cli.{name}":
                raise
            continue
        module.add_parser(sub)
    return parser


#: set by the ./micropos wrapper, which starts the interpreter with SIGINT ignored (see the wrapper)
RESTORE_SIGINT_ENV = "MICROPOS_RESTORE_SIGINT"


#: set when a Ctrl-C landed where Python cannot raise it (see :func:`_note_interrupt_in_a_callback`)
INTERRUPTED_IN_A_CALLBACK = threading.Event()


def _note_interrupt_in_a_callback(unraisable) -> None:
    """``sys.unraisablehook``: a KeyboardInterrupt raised inside code Python cannot raise from (a weakref callback, a
    finaliser; seen in importlib's module-lock callback while the CLI imported its commands) is noted, not printed as
    "Exception ignored in ... Traceback ... KeyboardInterrupt", and :func:`main` takes it for the Ctrl-C it was.
    Anything else goes to Python's own hook. (Re-raising the signal from here is no way out: its handler would run
    inside this hook, which Python then reports in the same words.)"""
    if issubclass(unraisable.exc_type, KeyboardInterrupt):
        INTERRUPTED_IN_A_CALLBACK.set()
        return
    sys.__unraisablehook__(unraisable)


def _check_interrupted() -> None:
    """Raise the KeyboardInterrupt a callback swallowed, if one did."""
    if INTERRUPTED_IN_A_CALLBACK.is_set():
        raise KeyboardInterrupt


def _restore_sigint() -> None:
    """Ctrl-C raises KeyboardInterrupt again, if the wrapper ignored it for the interpreter's start only."""
    if os.environ.pop(RESTORE_SIGINT_ENV, None) == "1" and signal.getsignal(signal.SIGINT) == signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


def main(argv: list[str] | None = None) -> int:
    previous_hook = sys.unraisablehook
    INTERRUPTED_IN_A_CALLBACK.clear()
    try:
        sys.unraisablehook = _note_interrupt_in_a_callback   # before Ctrl-C is back: it may land in a callback
        _restore_sigint()          # inside the try: a Ctrl-C from here on is "interrupted", exit 130
        parser = build_parser()   # imports every sub-command: a second or more, Ctrl-C may come here too
        _check_interrupted()
        args = parser.parse_args(argv)
        if not getattr(args, "func", None):
            parser.print_help(sys.stderr)
            return 2
        status = int(args.func(args) or 0)
        _check_interrupted()
        return status
    except KeyboardInterrupt:
        print("micropos: interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        if not _raised_by_an_interrupt(exc):
            raise
        # e.g. Ctrl-C inside a compiled module's import: pybind11 turns it into "ImportError: initialization failed"
        print("micropos: interrupted", file=sys.stderr)
        return 130
    finally:
        sys.unraisablehook = previous_hook


def _raised_by_an_interrupt(exc: BaseException) -> bool:
    """Whether ``exc`` was raised while a KeyboardInterrupt was being handled (its context chain holds one)."""
    seen: set[int] = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return True
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return False


if __name__ == "__main__":
    sys.exit(main())
