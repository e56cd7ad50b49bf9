"""The stack against the faults of issue 13, as a cell engineer would cause them: real
processes, killed for real, over DDS (started by weld_stack.py as a user would)."""

from __future__ import annotations

import json
import os
import pathlib
import re
import signal
import subprocess
import sys
import time

import pytest

ROOT = pathlib.Path(__file__).resolve().parents[1]
SHORT_BAG = ROOT / 'bags' / 'horizontal.mcap'
TRIGGER_RELAY = 1

pytestmark = pytest.mark.e2e


class RunningStack:
    """weld_stack.py started in the background; its output goes to a file the test reads."""

    def __init__(self, tmp_path: pathlib.Path, *args, env=None, name='weld_stack'):
        self.log = tmp_path / f'{name}.log'
        self._out = open(self.log, 'w')
        self.popen = subprocess.Popen([sys.executable, str(ROOT / 'weld_stack.py'),
                                       *map(str, args)], stdout=self._out,
                                      stderr=subprocess.STDOUT, text=True, cwd=ROOT,
                                      env=dict(os.environ, **(env or {})))

    def output(self) -> str:
        if not self._out.closed:
            self._out.flush()
        return self.log.read_text()

    def run_folder(self) -> pathlib.Path:
        match = re.search(r'run folder (\S+)', self.output())
        assert match, self.output()
        return pathlib.Path(match.group(1))

    def pids(self) -> dict[str, int]:
        return {name: int(pid) for name, pid in
                re.findall(r'started (\S+) \(pid (\d+)\)', self.output())}

    def wait(self, timeout: float) -> int:
        try:
            return self.popen.wait(timeout)
        finally:
            if self.popen.poll() is None:
                self.popen.kill()
                self.popen.wait(10.0)
            self._out.close()


def running(pid: int) -> bool:
    try:
        status = pathlib.Path(f'/proc/{pid}/status').read_text()
    except OSError:
        return False
    return 'zombie' not in status.lower()


def subscribe_torch(ros_context, torch_log: list):
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from weld_msgs.msg import TorchState
    from weld_msgs.qos import TORCH_STATE
    ros_context.node.create_subscription(
        TorchState, TORCH_STATE, lambda m: torch_log.append((time.monotonic(), m)),
        QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.TRANSIENT_LOCAL))


def relay_events(run_folder: pathlib.Path) -> list[dict]:
    path = run_folder / 'relay_events.jsonl'
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def test_a_killed_entry_script_takes_every_child_with_it_and_the_arc_goes_off(tmp_path,
                                                                             ros_context):
    """kill -9 of weld_stack.py mid-weld: the kernel's SIGTERM ends every child (the driver
    turns the arc off first, the relay guard opens the relays), nothing keeps welding."""
    torch_log = []
    subscribe_torch(ros_context, torch_log)
    stack = RunningStack(tmp_path, '--bag', SHORT_BAG, '--report', tmp_path,
                         '--travel-speed', '0.01', '--timeout', '120')
    try:
        lit = ros_context.spin_until(lambda: any(m.arc_on for _, m in torch_log), timeout=120.0)
        assert lit, stack.output()[-3000:]
        pids = stack.pids()
        assert {'weld_driver', 'relay_guard', 'bag_player'} <= set(pids), pids
        kill_time = time.monotonic()
        stack.popen.send_signal(signal.SIGKILL)
        stack.wait(30.0)
        deadline = time.monotonic() + 30.0
        while any(running(pid) for pid in pids.values()) and time.monotonic() < deadline:
            time.sleep(0.05)
        left = {name: pid for name, pid in pids.items() if running(pid)}
        assert not left, f'still running after the entry script was killed: {left}'
        events = [e for e in relay_events(stack.run_folder())
                  if e['relay'] == TRIGGER_RELAY and e['t'] >= kill_time - 5.0]
        assert events, relay_events(stack.run_folder())
        assert events[-1]['on'] is False, events
        opened = [e for e in events if not e['on'] and e['t'] >= kill_time]
        assert opened, events
    finally:
        for pid in stack.pids().values():
            if running(pid):
                os.kill(pid, signal.SIGKILL)
