"""process_tree: what runs below a process, from /proc."""

import os
import subprocess
import sys

from weld_supervisor.process_tree import descendants, running, wait_until


def test_descendants_include_grandchildren_and_end_with_them():
    script = 'import subprocess, sys, time; subprocess.Popen([sys.executable, "-c", ' \
             '"import time; time.sleep(60)"]); time.sleep(60)'
    child = subprocess.Popen([sys.executable, '-c', script])
    try:
        # the child starts its own child once its interpreter is up
        assert wait_until(lambda: len(descendants(child.pid)) == 1, timeout=60.0)
        below = descendants(child.pid)
        assert child.pid in descendants(os.getpid()) and child.pid not in below
        grandchild = next(iter(below))
        assert running(child.pid) and running(grandchild)
        os.kill(grandchild, 9)
        assert wait_until(lambda: not running(grandchild), timeout=30.0)
    finally:
        child.kill()
        child.wait()
    assert not running(child.pid)
    assert not wait_until(lambda: False, timeout=0.05)
