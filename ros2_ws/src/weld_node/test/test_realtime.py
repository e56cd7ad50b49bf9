"""realtime: the priority asked for a thread, or the fallback and why."""

import os
import threading

from weld_node import realtime


def _in_a_thread(**kwargs):
    """Run raise_priority in a throwaway thread (never on the test process's own threads)."""
    out = {}

    def run():
        out['got'] = realtime.raise_priority(**kwargs)
        out['nice'] = os.getpriority(os.PRIO_PROCESS, threading.get_native_id())
    thread = threading.Thread(target=run)
    thread.start()
    thread.join()
    return out


def test_real_time_or_a_named_fallback():
    out = _in_a_thread(policy=realtime.SCHED_RR, level=1)
    got, why = out['got']
    assert got in ('SCHED_RR 1', 'nice -10', 'normal')
    assert (why == '') == (got == 'SCHED_RR 1')
    if got != 'SCHED_RR 1':
        assert 'SCHED_RR refused' in why


def test_not_asked_gives_the_nice_value():
    out = _in_a_thread(realtime=False, nice=5)
    assert out['got'] == ('nice 5', '') and out['nice'] == 5
    assert realtime.process_threads() and threading.get_native_id() in \
        realtime.process_threads()


def test_tracking_priority_is_real_time_below_control_or_says_why():
    assert realtime.LEVEL_TRACKING < realtime.LEVEL_CONTROL < realtime.LEVEL_SIMULATOR
    out = {}

    def child():
        out['child'] = os.sched_getscheduler(threading.get_native_id())

    def run():
        tid = threading.get_native_id()
        out['why_on'] = realtime.set_tracking_priority(True, [tid])
        out['on'] = os.sched_getscheduler(tid), os.sched_getparam(tid).sched_priority
        started = threading.Thread(target=child)        # started from a raised thread
        started.start()
        started.join()
        out['why_off'] = realtime.set_tracking_priority(False, [tid])
        out['off'] = os.sched_getscheduler(tid)
    thread = threading.Thread(target=run)
    thread.start()
    thread.join()
    if out['why_on']:
        assert 'SCHED_FIFO 1 refused' in out['why_on']
    else:
        policy, level = out['on']
        assert policy & ~os.SCHED_RESET_ON_FORK == os.SCHED_FIFO
        assert level == realtime.LEVEL_TRACKING
        assert out['child'] == os.SCHED_OTHER         # nothing it starts inherits it
        assert out['why_off'] == '' and out['off'] == os.SCHED_OTHER
