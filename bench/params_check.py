"""How fast a bad settings file is refused: the entry script's check against the tables.

Three measurements on the same bad ROS parameter file (a typo, "fast" for a double, an
out-of-range value and wire_feed_speed 0.0):

- check_s: weld_node.parameters.check_params_file alone, in this process (median of 20, the
  tables already imported);
- stack_refusal_s: `weld_stack.py --params bad.yaml` from start to its exit 2 (median of 3): the
  refusal now, before any process starts;
- node_refusal_s, the baseline: one node process (trajectory_planner) started with the same bad
  value, until it refuses it (median of 3). Before the check, each node found its own bad value
  only like this, after the whole graph had been started (7 to 9 processes, and the driver's
  wait for a plan that never came).

Prints one JSON object as its last line; ratio = stack_refusal_s / node_refusal_s.
"""

from __future__ import annotations

import json
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

import yaml

ROOT = pathlib.Path(__file__).resolve().parents[1]
BAD = {
    'trajectory_planner': {'ros__parameters': {'travel_sped': 0.01, 'travel_speed': 'fast',
                                               'wire_feed_speed': 0.0}},
    '/weld_driver': {'ros__parameters': {'control_rate_hz': 20.0}},
}
PLANNER = ROOT / 'ros2_ws' / 'install' / 'weld_kinematics' / 'lib' / 'weld_kinematics' / \
    'trajectory_planner'


def timed_run(cmd: list[str], env: dict) -> tuple[float, subprocess.CompletedProcess]:
    start = time.perf_counter()
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=ROOT, env=env)
    return time.perf_counter() - start, out


def main() -> int:
    from weld_node.parameters import check_params_file, node_tables
    from weld_supervisor.ros_domain import claim_domain_id
    env = dict(os.environ, ROS_DOMAIN_ID=str(claim_domain_id()),
               ROS_AUTOMATIC_DISCOVERY_RANGE='LOCALHOST')
    with tempfile.TemporaryDirectory() as tmp:
        path = pathlib.Path(tmp) / 'bad.yaml'
        path.write_text(yaml.safe_dump(BAD))
        tables = node_tables()
        checks, problems = [], []
        for _ in range(20):
            start = time.perf_counter()
            problems = check_params_file(path, tables)
            checks.append(time.perf_counter() - start)
        stack, node = [], []
        for _ in range(3):
            seconds, out = timed_run([sys.executable, str(ROOT / 'weld_stack.py'), '--params',
                                      str(path)], env)
            assert out.returncode == 2 and 'started ' not in out.stdout, out.stderr
            stack.append(seconds)
            seconds, out = timed_run([sys.executable, str(PLANNER), '--ros-args', '-p',
                                      'wire_feed_speed:=0.0'], env)
            assert out.returncode == 2, out.stderr
            node.append(seconds)
    result = {'tables': len(tables), 'parameters': sum(len(t) for t in tables.values()),
              'problems_found': len(problems), 'check_s': statistics.median(checks),
              'stack_refusal_s': statistics.median(stack),
              'node_refusal_s': statistics.median(node),
              'ratio': statistics.median(stack) / statistics.median(node)}
    print(json.dumps(result))
    return 0


if __name__ == '__main__':
    sys.exit(main())
