"""The ``odtmesh`` command (``python -m odtmesh`` is the same).

The signal handlers go in before the command's modules are imported, so that a Ctrl-C
at any moment ends with one line and status 130, never a traceback."""

from __future__ import annotations

from . import _signals


def main(argv: list[str] | None = None) -> None:
    """Console-script entry point."""
    _signals.install()
    try:
        from .cli import main as run
    except (KeyboardInterrupt, _signals.Stopped):
        _signals.leave()
    run(argv)


if __name__ == "__main__":
    main()
