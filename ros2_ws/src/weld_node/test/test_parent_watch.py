"""parent_watch: the fallback by which a node notices the entry script that started it is gone."""

from __future__ import annotations

import os
import subprocess
import sys

from weld_node.parent_watch import (PARENT_PID_ENV, expected_parent, parent_gone,
                                    set_parent_death_signal)


def test_only_a_process_started_by_the_entry_script_watches_its_parent():
    assert expected_parent({}) is None
    assert expected_parent({PARENT_PID_ENV: 'x'}) is None
    assert expected_parent({PARENT_PID_ENV: '1'}) is None      # init: nothing to watch
    assert expected_parent({PARENT_PID_ENV: '4242'}) == 4242
    assert not parent_gone(os.getppid())
    assert parent_gone(os.getppid() + 100_000)


def test_the_parent_death_signal_is_set_in_a_child():
    code = ('import signal; from weld_node.parent_watch import set_parent_death_signal; '
            'assert set_parent_death_signal(signal.SIGTERM)')
    assert subprocess.run([sys.executable, '-c', code]).returncode == 0
    assert set_parent_death_signal.__doc__
