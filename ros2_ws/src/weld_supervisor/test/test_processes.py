"""NodeProcess: a real child process, its log, its device link and its stop sequence."""

from __future__ import annotations

import os
import pathlib
import signal
import sys

from weld_supervisor.processes import NodeProcess, NodeSpec

# Prints, makes its --link file, and ends cleanly on SIGINT (or ignores it, with 'stubborn').
CHILD = '''
import pathlib, signal, sys, time
print('child up', flush=True)
if 'stubborn' in sys.argv:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
try:
    if '--link' in sys.argv:      # last: the test signals the child once the link exists
        pathlib.Path(sys.argv[sys.argv.index('--link') + 1]).write_text('')
    time.sleep(60)
except KeyboardInterrupt:
    print('child stopped', flush=True)
'''


def start(tmp_path, *args) -> NodeProcess:
    spec = NodeSpec('child', 'none', 'none', list(args))
    return NodeProcess(spec, [sys.executable, '-c', CHILD, *args], tmp_path, cwd=tmp_path)


def signal_masks(pid: int) -> str:
    """The SigBlk and SigIgn lines of /proc/PID/status (what a child inherited)."""
    lines = pathlib.Path(f'/proc/{pid}/status').read_text().splitlines()
    return '; '.join(x for x in lines if x.startswith(('SigBlk', 'SigIgn')))


def test_a_child_logs_to_its_file_makes_its_link_and_ends_on_sigint(tmp_path):
    child = start(tmp_path, '--link', str(tmp_path / 'tty0'))
    assert child.wait_for_link(timeout=30.0)
    assert child.alive()
    masks = f'child {signal_masks(child.pid)}; test process {signal_masks(os.getpid())}'
    assert child.stop(timeout=30.0) in (0, -signal.SIGINT), masks
    assert not child.alive()
    log = (tmp_path / 'child.log').read_text()
    assert 'child up' in log and 'child stopped' in log


def test_a_child_of_a_parent_that_ignores_sigint_still_ends_on_sigint(tmp_path):
    """A stack started in the background of a script (no job control) ignores SIGINT, and an
    ignored signal survives exec (the suite started that way failed the test above once)."""
    before = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        child = start(tmp_path, '--link', str(tmp_path / 'tty0'))
    finally:
        signal.signal(signal.SIGINT, before)
    assert child.wait_for_link(timeout=30.0)
    masks = signal_masks(child.pid)
    assert child.stop(timeout=30.0) in (0, -signal.SIGINT), masks
    assert 'child stopped' in (tmp_path / 'child.log').read_text()


def test_a_background_child_runs_nicer_and_so_do_its_threads(tmp_path):
    spec = NodeSpec('child', 'none', 'none', ['--link', str(tmp_path / 'tty0')], nice=5)
    child = NodeProcess(spec, [sys.executable, '-c', CHILD, '--link', str(tmp_path / 'tty0')],
                        tmp_path, cwd=tmp_path)
    try:
        assert child.wait_for_link(timeout=30.0)
        mine = os.getpriority(os.PRIO_PROCESS, 0)
        assert os.getpriority(os.PRIO_PROCESS, child.pid) == min(mine + 5, 19)
    finally:
        child.stop(timeout=30.0)


def test_a_child_that_ignores_sigint_and_sigterm_is_killed(tmp_path):
    child = start(tmp_path, '--link', str(tmp_path / 'tty0'), 'stubborn')
    assert child.wait_for_link(timeout=30.0)
    assert child.stop(timeout=0.5) == -signal.SIGKILL


def test_a_child_that_dies_before_its_link_is_reported_without_waiting_out_the_timeout(
        tmp_path):
    spec = NodeSpec('child', 'none', 'none', ['--link', str(tmp_path / 'never')])
    child = NodeProcess(spec, [sys.executable, '-c', 'print("boom"); raise SystemExit(3)'],
                        tmp_path)
    assert not child.wait_for_link(timeout=60.0)
    child.popen.wait(30.0)
    assert child.popen.returncode == 3
    assert '    boom' in child.tail()
    child.stop(timeout=1.0)


# Starts a NodeProcess of a long sleeper and prints its pid; then this process is SIGKILLed.
ORPHANING_PARENT = '''
import pathlib, sys, time
from weld_supervisor.processes import NodeProcess, NodeSpec
spec = NodeSpec('sleeper', 'none', 'none', [])
child = NodeProcess(spec, [sys.executable, '-c', 'import time; time.sleep(120)'],
                    pathlib.Path(sys.argv[1]))
print(child.pid, flush=True)
time.sleep(120)
'''


def test_a_child_ends_when_its_parent_is_killed(tmp_path):
    import os
    import subprocess
    import time
    parent = subprocess.Popen([sys.executable, '-c', ORPHANING_PARENT, str(tmp_path)],
                              stdout=subprocess.PIPE, text=True)
    try:
        child_pid = int(parent.stdout.readline())
        assert os.path.exists(f'/proc/{child_pid}')
        parent.kill()
        parent.wait(30.0)
        deadline = time.monotonic() + 30.0
        while os.path.exists(f'/proc/{child_pid}') and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not os.path.exists(f'/proc/{child_pid}') or \
            'zombie' in pathlib.Path(f'/proc/{child_pid}/status').read_text().lower()
    finally:
        parent.kill()
