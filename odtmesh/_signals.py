"""Ctrl-C and SIGTERM on the command line.

A signal is remembered as well as raised: a library that catches the exception and
carries on, or turns it into another exception (numba does both while it compiles),
cannot lose it. Both signals raise ``Stopped``, not KeyboardInterrupt, which click
would turn into "Aborted!" and status 1 while it parses the arguments. This module
imports nothing heavy, so that the handlers are in place before numpy and the kernels
load."""

from __future__ import annotations

import signal
import sys
from typing import NoReturn

#: exit status and word of each signal handled: 128 + the signal's number
EXIT: dict[int, tuple[int, str]] = {
    signal.SIGINT: (130, "interrupted"),
    signal.SIGTERM: (143, "terminated"),
}

_received: list[int] = []


class Stopped(BaseException):
    """Raised from the handlers so that clean-ups (temporary files) run; what ended the
    run is ``pending()``."""


def _handler(signum: int, frame: object) -> None:  # noqa: ARG001 - signal's signature
    _received.append(signum)
    raise Stopped()


def _unraisable(info) -> None:  # noqa: ANN001 - sys.UnraisableHookArgs
    """Keep quiet about a signal raised inside a callback that cannot pass it on (a
    ctypes callback of llvmlite): it is remembered and raised again by check()."""
    if not isinstance(info.exc_value, Stopped):
        sys.__unraisablehook__(info)


def install() -> None:
    """Handle SIGINT and SIGTERM from now on (the main thread only)."""
    for sig in EXIT:
        signal.signal(sig, _handler)
    sys.unraisablehook = _unraisable


def pending() -> tuple[int, str] | None:
    """The exit status and word of the first signal received, if any."""
    return EXIT[_received[0]] if _received else None


def status() -> tuple[int, str]:
    """The exit status and word for an interruption: the signal's, else Ctrl-C's (a
    KeyboardInterrupt raised while no handler of ours was installed)."""
    return pending() or EXIT[signal.SIGINT]


def leave() -> NoReturn:
    """End the process for an interruption: one line on stderr and the status."""
    code, word = status()
    sys.stderr.write(f"odtmesh: {word}\n")
    sys.exit(code)


def check() -> None:
    """Raise again a signal that was received but swallowed on the way."""
    if _received:
        raise Stopped()
