"""The ``odtmesh`` command (``python -m odtmesh`` is the same).

The signal handlers go in before the command's modules are imported, so that a Ctrl-C
at any moment ends with one line and status 130, never a traceback."""

from __future__ import annotations

import sys

from odtmesh import _signals


def main(argv: list[str] | None = None) -> None:
    """Console-script entry point. ``odtmesh --version`` answers here, before the
    command's modules (numpy, numba, meshio) are imported: it is what scripts call to
    check the tool, and it should not take a second."""
    args = sys.argv[1:] if argv is None else argv
    if args == ["--version"]:
        import odtmesh

        print(f"odtmesh, version {odtmesh.__version__}")  # click's version_option text
        return
    _signals.install()
    try:
        from odtmesh.cli.group import main as run
    except (KeyboardInterrupt, _signals.Stopped):
        _signals.leave()
    run(argv)


if __name__ == "__main__":
    main()
