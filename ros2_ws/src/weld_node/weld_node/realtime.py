"""Real-time priority for the stack's time-critical processes and threads (Linux, best effort).

The bus loop, the relay refresh, the relay guard and the software servo bus sleep most of the
time (select() or a timed wait) and work microseconds to a millisecond at a time, so a
real-time priority costs the rest of the host little and keeps their timing honest on a busy
machine. Asking needs CAP_SYS_NICE or an rtprio limit; without it they fall back to nice -10,
then to nothing, and say which (callers log it once).

The levels, highest first: the software servo bus (it stands for servos that never wait for the
host), then the control of the arm and the arc (bus loop, relay refresh, relay guard), then,
only while a weld is tracked, the seam tracking path (the detector's executor, the driver's
correction thread, camera_sim's frame hand-over): a frame's correction must not wait behind the
host's other work (20 ms from frame to bus at p99), but it must never delay a control period.
"""

from __future__ import annotations

import os
import sys
import threading

SCHED_FIFO = 'SCHED_FIFO'
SCHED_RR = 'SCHED_RR'
LEVEL_SIMULATOR = 3     # weld_sim servo_bus_sim
LEVEL_CONTROL = 2       # bus process and loop, relay refresh, relay guard
LEVEL_TRACKING = 1      # seam tracking while a weld runs (seam_detector, weld_driver)


def process_threads() -> list[int]:
    """The native ids of every thread of this process."""
    try:
        return [int(t) for t in os.listdir('/proc/self/task')]
    except OSError:
        return [threading.get_native_id()]


def raise_priority(realtime: bool = True, policy: str = SCHED_RR,
                   level: int = LEVEL_CONTROL,
                   nice: int = -10, threads: list[int] | None = None) -> tuple[str, str]:
    """Ask for real-time ``policy`` at ``level`` for ``threads`` (default: the calling thread;
    threads started later by a thread inherit its policy), else ``nice``, else nothing.

    :return: (what was got, e.g. 'SCHED_FIFO 2' / 'nice -10' / 'normal'; why not real-time,
        or '' when it was got or not asked)
    """
    tids = threads if threads is not None else [threading.get_native_id()]
    why = ''
    if realtime:
        try:
            for tid in tids:
                os.sched_setscheduler(tid, getattr(os, policy), os.sched_param(level))
            return f'{policy} {level}', ''
        except (OSError, AttributeError) as exc:
            why = f'{policy} refused ({exc}); needs CAP_SYS_NICE or an rtprio limit'
    try:
        for tid in tids:
            os.setpriority(os.PRIO_PROCESS, tid, nice)
        return f'nice {nice}', why
    except (OSError, AttributeError) as exc:
        return 'normal', f'{why}; nice {nice} refused ({exc})' if why else \
            f'nice {nice} refused ({exc})'


#: [s] Python's thread switch interval in a process on a control path with more than one busy
#: thread (the default 5 ms: a thread whose data arrived may wait that long for the GIL).
SWITCH_INTERVAL_S = 0.0005


def quick_thread_switches() -> None:
    """Let a thread that waits for the interpreter lock get it within SWITCH_INTERVAL_S."""
    sys.setswitchinterval(SWITCH_INTERVAL_S)


def set_tracking_priority(on: bool, threads: list[int]) -> str:
    """SCHED_FIFO LEVEL_TRACKING for ``threads`` (native ids of threads the caller owns) while
    ``on``, back to the normal policy (their niceness unchanged) when not. With
    SCHED_RESET_ON_FORK: a process or thread started from a raised thread starts at normal
    priority. Returns '' or why it was refused (the threads then keep their normal priority).
    """
    try:
        for tid in threads:
            if on:
                os.sched_setscheduler(tid, os.SCHED_FIFO | os.SCHED_RESET_ON_FORK,
                                      os.sched_param(LEVEL_TRACKING))
            else:
                os.sched_setscheduler(tid, os.SCHED_OTHER, os.sched_param(0))
        return ''
    except (OSError, AttributeError) as exc:
        return f'{SCHED_FIFO} {LEVEL_TRACKING} refused ({exc}); needs CAP_SYS_NICE or an ' \
               'rtprio limit'
