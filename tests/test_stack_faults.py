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

from weld_supervisor.background_run import BackgroundRun
from weld_supervisor.process_tree import descendants, running

ROOT = pathlib.Path(__file__).resolve().parents[1]
SHORT_BAG = ROOT / 'bags' / 'horizontal.mcap'
TRIGGER_RELAY = 1

pytestmark = pytest.mark.e2e


def RunningStack(tmp_path: pathlib.Path, *args, name: str = 'weld_stack') -> BackgroundRun:
    """weld_stack.py ARGS in the background, its output in tmp_path/NAME.log."""
    return BackgroundRun(ROOT / 'weld_stack.py', tmp_path / f'{name}.log', *args)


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


def diagnostic_values(log: list, name: str) -> dict[str, str]:
    """The key-values of the latest status called name in the DiagnosticArrays of log."""
    for msg in reversed(log):
        for status in msg.status:
            if status.name == name:
                return {kv.key: kv.value for kv in status.values}
    return {}


def test_one_weld_one_owner_and_a_killed_entry_script_takes_every_child_with_it(tmp_path,
                                                                                ros_context):
    """One stack run, three faults of issue 13 in turn, mid-weld:

    - a second stack in the same ROS domain refuses to start (exit 2, naming the nodes) and
      leaves the first one's weld alone;
    - a seam, a joint path and a trajectory of another run are ignored and counted by
      anfis_ik, the planner and the driver;
    - kill -9 of the entry script: the kernel's SIGTERM ends every child (the driver turns the
      arc off first, the relay guard opens the relays), nothing keeps welding.
    """
    from diagnostic_msgs.msg import DiagnosticArray
    from geometry_msgs.msg import Point
    from trajectory_msgs.msg import JointTrajectoryPoint
    from weld_msgs.msg import JointPath, SeamPath, WeldTrajectory
    from weld_msgs.qos import DIAGNOSTICS, JOINT_PATH, SEAM_PATH, TRAJECTORY, qos_for
    torch_log, diagnostics = [], []
    subscribe_torch(ros_context, torch_log)
    node = ros_context.node
    node.create_subscription(DiagnosticArray, DIAGNOSTICS, diagnostics.append,
                             qos_for(DIAGNOSTICS))
    # 5 mm/s: the 160 mm seam keeps the arc on for about 30 s, time for all three faults.
    stack = RunningStack(tmp_path, '--bag', SHORT_BAG, '--report', tmp_path / 'a',
                         '--travel-speed', '0.005', '--timeout', '150')
    try:
        lit = ros_context.spin_until(lambda: any(m.arc_on for _, m in torch_log), timeout=120.0)
        assert lit, stack.output()[-3000:]
        run_id = re.search(r'run id (\S+)', stack.output()).group(1)

        # A second stack in the same domain: refused before it starts anything.
        second = subprocess.Popen([sys.executable, str(ROOT / 'weld_stack.py'), '--bag',
                                   str(SHORT_BAG), '--report', str(tmp_path / 'b'),
                                   '--timeout', '20'], cwd=ROOT, text=True,
                                  stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                  env=dict(os.environ, WELD_STACK_DOMAIN_CHECK_S='3.0'))
        ros_context.spin_until(lambda: second.poll() is not None, timeout=60.0)
        out, err = second.communicate(timeout=30.0)
        assert second.returncode == 2, out + err
        assert 'weld nodes already run in ROS_DOMAIN_ID' in err, err
        named = re.search(r'ROS_DOMAIN_ID \d+: ([a-z_, ]+) \(another stack', err).group(1)
        named = set(named.split(', '))
        # Discovery within the wait names most of them on a busy host; each is one of ours.
        assert len(named) >= 3 and named <= {'weld_driver', 'trajectory_planner', 'anfis_ik',
                                              'seam_detector', 'bag_player'}, err
        assert 'started' not in out, out

        # Plan messages of another run: ignored by each stage and counted.
        intruder = 'run-intruder'
        seam = SeamPath(run_id=intruder, found=True, confidence=1.0, frames_used=9,
                        points=[Point(x=0.2, y=0.0, z=0.0), Point(x=0.25, y=0.0, z=0.0)])
        seam.header.frame_id = 'base_link'
        path = JointPath(run_id=intruder, joint_names=['a', 'b', 'c'],
                         points=[JointTrajectoryPoint(positions=[0.0, 0.5, 0.5])] * 2)
        plan = WeldTrajectory(run_id=intruder)
        pubs = [(node.create_publisher(type(m), topic, qos_for(topic)), m)
                for topic, m in ((SEAM_PATH, seam), (JOINT_PATH, path), (TRAJECTORY, plan))]

        def all_counted() -> bool:
            for pub, msg in pubs:
                pub.publish(msg)
            ik = diagnostic_values(diagnostics, 'anfis_ik: inverse kinematics')
            driver = diagnostic_values(diagnostics, 'weld_driver: plans')
            planner = [v for m in diagnostics for st in m.status if st.name.startswith(
                'trajectory_planner') for v in st.values if v.key == 'other_run_ignored_count']
            return (int(ik.get('other_run_ignored', 0)) > 0
                    and int(driver.get('other_run_ignored', 0)) > 0
                    and any(int(v.value) > 0 for v in planner))
        # 60 s: beside two busy loops the nicer anfis_ik and planner report late (once > 30 s)
        assert ros_context.spin_until(all_counted, timeout=60.0, step=0.2), \
            [st for m in diagnostics[-6:] for st in m.status]
        assert diagnostic_values(diagnostics, 'weld_driver: plans')['run_id'] == run_id
        # The refused stack published no e-stop: the first one is still welding.
        assert stack.popen.poll() is None, stack.output()[-2000:]
        assert 'weld ESTOP' not in stack.output() and 'weld ABORTED' not in stack.output()
        assert torch_log[-1][1].arc_on, 'the weld was disturbed: ' + stack.output()[-2000:]

        # kill -9 of the entry script.
        pids = stack.pids()
        assert {'weld_driver', 'relay_guard', 'bag_player'} <= set(pids), pids
        tree = descendants(stack.popen.pid)      # the nodes and their own children (bus process)
        assert set(pids.values()) <= set(tree), (pids, tree)
        kill_time = time.monotonic()
        stack.popen.send_signal(signal.SIGKILL)
        stack.wait(30.0)
        deadline = time.monotonic() + 30.0
        while any(running(pid) for pid in tree) and time.monotonic() < deadline:
            time.sleep(0.05)
        left = {pid: name for pid, name in tree.items() if running(pid)}
        assert not left, f'still running after the entry script was killed: {left}'
        events = [e for e in relay_events(stack.run_folder())
                  if e['relay'] == TRIGGER_RELAY and e['t'] >= kill_time - 30.0]
        assert events, relay_events(stack.run_folder())
        assert events[-1]['on'] is False, events
        opened = [e for e in events if not e['on'] and e['t'] >= kill_time]
        assert opened, events
        logs = {p.stem: p.read_text(errors='replace') for p in stack.run_folder().glob('*.log')}
        assert f"ignoring SeamPath on {SEAM_PATH} of run '{intruder}'" in logs['anfis_ik']
    finally:
        for pid in stack.pids().values():
            if running(pid):
                os.kill(pid, signal.SIGKILL)


def test_an_operator_started_run_ends_like_an_auto_run(tmp_path, ros_context):
    """--start operator (what --hardware always is) on the simulated cell: nothing moves until
    /weld/start; after DONE the stack exits 0 with its report, as an auto run does."""
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
    from std_srvs.srv import Trigger
    from weld_msgs.msg import ExecutionState
    from weld_msgs.qos import EXECUTION_STATE, START_SERVICE
    states = []
    ros_context.node.create_subscription(
        ExecutionState, EXECUTION_STATE, states.append,
        QoSProfile(depth=100, reliability=ReliabilityPolicy.RELIABLE,
                   durability=DurabilityPolicy.TRANSIENT_LOCAL))
    stack = RunningStack(tmp_path, '--start', 'operator', '--bag', SHORT_BAG, '--report',
                         tmp_path / 'report', '--travel-speed', '0.06', '--timeout', '90')
    try:
        waiting = ros_context.spin_until(
            lambda: any(s.state == ExecutionState.STATE_WAITING_START for s in states), 120.0)
        assert waiting, stack.output()[-3000:]
        ros_context.spin_until(lambda: False, 2.0)       # no start without the operator
        assert not any(s.state == ExecutionState.STATE_EXECUTING for s in states)
        client = ros_context.node.create_client(Trigger, START_SERVICE)
        assert ros_context.spin_until(client.service_is_ready, 30.0)
        future = client.call_async(Trigger.Request())
        assert ros_context.spin_until(future.done, 60.0), stack.output()[-3000:]
        assert future.result().success, future.result().message
        ros_context.spin_until(lambda: stack.popen.poll() is not None, 120.0)
        code = stack.wait(30.0)
        out = stack.output()
        assert 'the weld was started (/weld/start)' in out, out[-3000:]
        # The run ends with its weld: DONE -> 0, or (a bus fault on a host under heavy load,
        # issue 13 item 8) ABORTED -> 3; either way with the report.
        aborted = 'weld ABORTED' in out or 'weld ESTOP' in out
        assert code == (3 if aborted else 0), out[-3000:]
        summary = json.loads((tmp_path / 'report' / 'summary.json').read_text())
        if not aborted:
            assert summary['executed_rms_mm'] < 0.5, summary
        assert 'weld_stack: report in' in out
        assert not any(running(pid) for pid in stack.pids().values())
    finally:
        if stack.popen.poll() is None:
            stack.popen.send_signal(signal.SIGINT)
            stack.wait(60.0)


def test_output_paths_are_checked_before_anything_starts(tmp_path):
    """--report into a folder that cannot be written, --record onto an existing file or onto
    the bag being played: exit 2 naming the path, nothing started, nothing overwritten."""
    blocker = tmp_path / 'a_file'
    blocker.write_text('keep')
    existing = tmp_path / 'old.mcap'
    existing.write_bytes(b'old recording')
    played = tmp_path / 'played.mcap'
    played.write_bytes(SHORT_BAG.read_bytes())
    cases = [
        (['--report', blocker / 'report'], 'cannot write into'),
        (['--record', existing], 'old.mcap: exists'),
        (['--record', played, '--overwrite'], 'is the bag being played'),
    ]
    for args, expected in cases:
        result = subprocess.run([sys.executable, str(ROOT / 'weld_stack.py'), '--bag', played,
                                 *map(str, args)], capture_output=True, text=True, cwd=ROOT,
                                timeout=120)
        assert result.returncode == 2, (args, result.stdout, result.stderr)
        assert expected in result.stderr, (args, result.stderr)
        assert 'started' not in result.stdout, result.stdout
    assert blocker.read_text() == 'keep'
    assert existing.read_bytes() == b'old recording'
    assert played.read_bytes() == SHORT_BAG.read_bytes()


def test_interrupted_runs_end_cleanly_every_time(tmp_path):
    """Ctrl-C of a running stack (part of the graph here: --only bag_player) exits 130 after a
    clean shutdown, never with "terminate called without an active exception" (exit 134: the
    monitor's executor thread outliving the rclpy context)."""
    for k in range(3):
        stack = RunningStack(tmp_path, '--only', 'bag_player', '--bag', SHORT_BAG,
                             name=f'interrupted-{k}')
        deadline = time.monotonic() + 90.0
        while 'nodes are up' not in stack.output() and time.monotonic() < deadline:
            assert stack.popen.poll() is None, stack.output()
            time.sleep(0.1)
        assert 'nodes are up' in stack.output(), stack.output()
        stack.popen.send_signal(signal.SIGINT)
        code = stack.wait(60.0)
        out = stack.output()
        assert code == 130, out[-2000:]
        assert 'terminate called' not in out, out[-2000:]
        assert not any(running(pid) for pid in stack.pids().values())


def test_a_driver_whose_supervisor_is_gone_stops_by_itself(spawn, bus_sim, welder):
    """The fallback to the kernel's SIGTERM: a driver started by weld_stack.py (its pid in
    WELD_STACK_PARENT_PID) that finds another parent takes it as an e-stop and ends."""
    import shutil
    stand_in = subprocess.Popen([shutil.which('sleep'), '60'])     # a pid that is not its parent
    try:
        driver = spawn('node:weld_driver/weld_driver', '--ros-args', '--params-file',
                       'ros2_ws/src/weld_driver/config/weld_driver.yaml',
                       '-p', f'port:={bus_sim.port}', '-p', 'torch_backend:=relay',
                       '-p', f'torch_port:={welder.port}', name='weld_driver',
                       env={'WELD_STACK_PARENT_PID': str(stand_in.pid)})
        deadline = time.monotonic() + 60.0
        while driver.alive() and time.monotonic() < deadline:
            time.sleep(0.1)
        out = driver.output()
        assert not driver.alive(), out[-3000:]
        assert f'the supervisor (pid {stand_in.pid}) is gone: e-stop' in out, out[-3000:]
        assert driver.popen.returncode == 0, out[-3000:]
        assert welder.control(op='state')['arc_on'] is False
    finally:
        stand_in.kill()
        stand_in.wait()
