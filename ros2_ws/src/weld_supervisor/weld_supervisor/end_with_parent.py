"""Start a command that ends when its parent does, then become it.

    python -m weld_supervisor.end_with_parent PARENT_PID COMMAND [ARG...]

Sets PR_SET_PDEATHSIG (SIGTERM) on this process, checks that PARENT_PID is still the parent
(it may have died before the request was made), and execs COMMAND in place: the same pid, so
the kernel's promise holds for the node itself. SIGINT and SIGTERM are set back to their
defaults first: the stop sequence and the death signal must reach the node whatever the parent
ignored. The supervisor runs every node through this
rather than a Popen preexec_fn, which is not safe once the monitor's threads run.
"""

from __future__ import annotations

import os
import signal
import sys

from weld_node.parent_watch import set_parent_death_signal

EXIT_PARENT_GONE = 3


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv if argv is None else argv
    if len(argv) < 3:
        print('usage: python -m weld_supervisor.end_with_parent PARENT_PID COMMAND [ARG...]',
              file=sys.stderr)
        return 2
    parent = int(argv[1])
    if not set_parent_death_signal():
        print('end_with_parent: PR_SET_PDEATHSIG is not available here; the node ends with its '
              'parent only if it watches getppid()', file=sys.stderr)
    if os.getppid() != parent:
        print(f'end_with_parent: parent {parent} is already gone; not starting {argv[2]}',
              file=sys.stderr)
        return EXIT_PARENT_GONE
    # An ignored signal stays ignored across exec, and a stack started in the background of a
    # script (no job control) ignores SIGINT: its nodes would then sit out the supervisor's
    # SIGINT (the ordered stop: driver first, arc off) until the SIGTERM after the stop timeout.
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, signal.SIG_DFL)
    os.execv(argv[2], argv[2:])
    return 1   # not reached: execv raises on failure


if __name__ == '__main__':
    sys.exit(main())
