"""Run the odtmesh CLI and print its peak resident memory (VmHWM, kB) on the last line of
stderr. VmHWM starts afresh at exec, so it does not count the benchmark process that
forked this one (ru_maxrss of a forked child does)."""

import atexit
import re
import sys


def _report() -> None:
    with open("/proc/self/status") as fh:
        kb = int(re.search(r"VmHWM:\s+(\d+)", fh.read()).group(1))
    print(f"PEAK_KB {kb}", file=sys.stderr)


atexit.register(_report)
from odtmesh.cli import main  # noqa: E402  (a module before the cli/ folder, a package now)

main(sys.argv[1:])
