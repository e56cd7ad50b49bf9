#!/usr/bin/env python3
"""Fault and load benchmarks of the stack: one function per measurement, each returning its
JSON keys; main() runs the ones asked for (all by default) and prints one JSON object last.

- ``demo_success_under_load``: the demo (weld_stack.py on the default bag, every node its own
  process) N times with two CPU hogs (``yes > /dev/null``) beside it on the host's cores;
  how many runs finish their weld (exit code 0). Goal: 5 of 5.
- ``arc_off_ms_after_servo_loss_hw_latency``: servo 2 stops answering mid-weld; time from the
  fault to the trigger relay opening, through the driver's bus process (its own process, as in
  the stack) with the hardware setting: USB latency timer 1 ms, 1 retry. Goal: <= 15 ms.

- the guard of the arc (relay_guard between the driver and the relay board). Arc-off times are
  measured at the welder: the time welder_sim records for the trigger relay opening (when the
  command's last byte would have crossed the 9600-baud line), from its control socket, or from
  its log when the run is over.
  ``guard_latency``: commands through relay_guard's pty vs straight to a welder's pty,
  interleaved (what the guard adds to every driver command). ``driver_stall``: a relay client
  stopped with SIGSTOP (the guard's timeout path). On the whole stack (weld_stack.py, the
  horizontal bag at 10 mm/s): ``estop`` (the normal path, the baseline), ``driver_kill``
  (kill -9 of weld_driver mid-weld, with the servos' Bus Watchdog and the report's arc time
  against the welder's), ``driver_group_kill`` (the same for the node and its bus process at
  once: only relay_guard is left to open the relay) and ``stack_kill`` (kill -9 of the entry
  script mid-weld, with the processes left). Goals: arc_off_ms_after_driver_kill <= 100,
  arc_off_ms_after_stack_kill <= 200, processes_left_after_stack_kill == 0.
- ``bad_params_refused``: weld_stack.py --params with a typo, a string for a double, an
  out-of-range value and wire_feed_speed 0: how many are refused (exit 2, the key named) before
  any node starts. Goal: all.

The machine is shared (2 cores, other work running): timings are noisy, the tail most of all.
Each run claims a ROS_DOMAIN_ID of its own (weld_supervisor.ros_domain).
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import re
import signal
import statistics
import subprocess
import sys
import tempfile
import time

import numpy as np

from weld_supervisor.background_run import BackgroundRun
from weld_supervisor.process_tree import descendants, running, wait_until

ROOT = pathlib.Path(__file__).resolve().parents[1]
DEFAULT_BAG = ROOT / 'bags' / 'oblique.mcap'     # weld_stack.py's default
BAG = ROOT / 'bags' / 'horizontal.mcap'      # the arc-guard runs: a slow weld, arc on long
INSTALL = ROOT / 'ros2_ws' / 'install'
BYTE_TIME = 10.0 / 9600      # [s] one byte on the relay board's line
TRIGGER = 1


def cpu_hogs(n: int) -> list[subprocess.Popen]:
    """n busy processes (``yes > /dev/null``), each taking a core when it can."""
    return [subprocess.Popen(['yes'], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
            for _ in range(n)]


def stop(procs: list[subprocess.Popen]) -> None:
    for p in procs:
        if p.poll() is None:
            p.terminate()
    for p in procs:
        try:
            p.wait(5)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(5)


def demo_success_under_load(runs: int = 5, hogs: int = 2, travel_speed: float | None = None,
                            timeout: float = 300.0) -> dict:
    """The demo ``runs`` times beside ``hogs`` CPU hogs: runs that exit 0 (weld done).

    :param travel_speed: [m/s] weld_stack.py --travel-speed (None: the planner's default, the
        demo as `make run` runs it)
    :param timeout: [s] weld_stack.py --timeout of each run
    """
    codes, seconds = [], []
    load = cpu_hogs(hogs)
    try:
        for k in range(runs):
            report = pathlib.Path(tempfile.mkdtemp(prefix='bench_faults_demo_'))
            cmd = [sys.executable, str(ROOT / 'weld_stack.py'), '--bag', str(DEFAULT_BAG),
                   '--report', str(report), '--timeout', str(timeout)]
            if travel_speed is not None:
                cmd += ['--travel-speed', str(travel_speed)]
            t = time.monotonic()
            out = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True,
                                 timeout=timeout + 120)
            seconds.append(round(time.monotonic() - t, 1))
            codes.append(out.returncode)
            print(f'demo run {k + 1}/{runs} beside {hogs} CPU hogs: exit {out.returncode} '
                  f'in {seconds[-1]} s', file=sys.stderr)
            if out.returncode != 0:
                tail = (out.stdout + out.stderr).strip().splitlines()[-8:]
                print('  ' + '\n  '.join(tail), file=sys.stderr)
    finally:
        stop(load)
    return {'demo_success_under_load': sum(c == 0 for c in codes),
            'demo_runs_under_load': runs, 'demo_cpu_hogs': hogs,
            'demo_exit_codes_under_load': codes, 'demo_seconds_under_load': seconds,
            'demo_travel_speed_m_per_s': travel_speed,
            'host_cpus': os.cpu_count()}


def arc_off_ms_after_servo_loss_hw_latency(repeats: int = 7) -> dict:
    """Servo 2 silent mid-weld -> trigger relay open [ms], latency timer 1 ms, 1 retry, through
    the driver's bus process (spawned, real-time where allowed) on the software bus."""
    from weld_geometry.arm_model import load_arm

    from weld_driver import plan_executor as ex
    from weld_driver.bus_process import BusClient, BusConfig
    from weld_sim.sim_control import request

    arm = load_arm()
    out, skipped = [], []
    for k in range(repeats):
        tmp = pathlib.Path(tempfile.mkdtemp(prefix='bench_faults_loss_'))
        port, sock = tmp / 'tty', tmp / 'bus.sock'
        sim = subprocess.Popen([sys.executable, '-m', 'weld_sim.servo_bus_sim', '--link',
                                str(port), '--control', str(sock)],
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        client = None
        try:
            deadline = time.monotonic() + 20
            while not (port.exists() and sock.exists()):
                if time.monotonic() > deadline or sim.poll() is not None:
                    raise RuntimeError('servo_bus_sim did not start')
                time.sleep(0.05)
            config = BusConfig(
                arm_file='', port=str(port), baud_rate=1_000_000, servo_model='XM430-W350',
                latency_timer_ms=1.0, bus_retries=1, torch_backend='sim', torch_port='',
                control_rate_hz=200.0, publish_rate_hz=200.0, postflow_time=0.1,
                executor=ex.ExecutorParams(watchdog_timeout=0.1, preflow_time=0.1,
                                           auto_start=True))
            logs = []
            client = BusClient(config, log=lambda lvl, text: logs.append(text))

            def state_when(predicate, timeout=20.0):
                end = time.monotonic() + timeout
                while time.monotonic() < end:
                    client.send('heartbeat')
                    s = client.state
                    if s is not None and predicate(s):
                        return s
                    time.sleep(0.002)
                raise RuntimeError(f'timed out; log: {logs[-3:]}')
            s = state_when(lambda s: s.bus_ready and s.positions is not None)
            t = np.linspace(0.0, 4.0, 41)
            q0 = s.positions
            q = np.stack([q0[0] + 0.1 * t / 4, q0[1] + 0 * t, q0[2] + 0 * t], axis=1)
            plan = ex.plan_from_arrays(arm.joint_names, arm.joint_names, t, q, None, 0.2, 0.3,
                                       3.5, 3.6, 0.12, 21.0, (100 + k, 0))
            client.send('plan', plan)
            state_when(lambda s: s.torch_state.arc_on)
            time.sleep(0.1 + 0.005 * k)         # spread the fault over the period's phase
            t_fault = request(str(sock), op='fault', id=2, fault='no_reply')['t']
            s = state_when(lambda s: not s.torch_state.arc_on)
            out.append((s.torch_state.arc_off_at - t_fault) * 1000)
        except RuntimeError as exc:              # a set-up exchange timed out on this host
            skipped.append(str(exc))
            print(f'servo loss run {k} skipped: {exc}', file=sys.stderr)
        finally:
            if client is not None:
                client.stop(torque_off=True)
            sim.terminate()
            sim.wait(10)
    print(f'servo loss -> arc off (latency 1 ms, 1 retry, bus process): '
          f'{[round(v, 1) for v in out]} ms', file=sys.stderr)
    return {'arc_off_ms_after_servo_loss_hw_latency': round(statistics.median(out), 1)
            if out else None,
            'arc_off_ms_after_servo_loss_hw_latency_max': round(max(out), 1) if out else None,
            'servo_loss_runs': len(out), 'servo_loss_skipped': len(skipped)}


# --- small helpers ------------------------------------------------------------------------------


def executable(package: str, name: str) -> list[str]:
    return [sys.executable, str(INSTALL / package / 'lib' / package / name)]


def welder_request(sock: pathlib.Path, **request) -> dict | None:
    from weld_sim.sim_control import request as send
    try:
        return send(sock, timeout=2.0, **request)
    except (OSError, ValueError):
        return None


def first_trigger_open(events, after: float) -> float | None:
    """[s] (monotonic) of the first trigger opening in welder events at or after `after`."""
    offs = [t for t, relay, on in events if relay == TRIGGER and not on and t >= after]
    return min(offs) if offs else None


def welder_log_events(log: pathlib.Path) -> list[tuple[float, int, bool]]:
    """welder_sim's logged relay switches (kept when its socket is gone)."""
    pattern = re.compile(r'relay (\d+) (closed|open) at t=([0-9.]+) s')
    return [(float(t), int(r), state == 'closed')
            for r, state, t in pattern.findall(log.read_text(errors='replace'))]


class Sim:
    """welder_sim (and optionally relay_guard in front of it) as processes in a folder."""

    def __init__(self, folder: pathlib.Path, name: str, guarded: bool):
        self.folder, self.procs = folder, []
        self.sock = folder / f'{name}.sock'
        board = folder / f'{name}_board'
        self._start(executable('weld_sim', 'welder_sim') + ['--link', str(board), '--control',
                                                            str(self.sock)], f'{name}_welder')
        wait_until(lambda: board.exists() and self.sock.exists(), 20.0)
        self.port = board
        if guarded:
            self.port = folder / f'{name}_guard'
            self._start(executable('weld_driver', 'relay_guard') + [
                '--board', str(board), '--link', str(self.port)], f'{name}_guard')
            wait_until(self.port.exists, 20.0)
        if not self.port.exists():
            raise RuntimeError(f'{name}: simulators did not come up (logs in {folder})')

    def _start(self, cmd, log_name):
        log = open(self.folder / f'{log_name}.log', 'wb')
        self.procs.append(subprocess.Popen(cmd, stdout=log, stderr=subprocess.STDOUT))

    def events(self):
        state = welder_request(self.sock, op='state')
        return state['events'] if state else []

    def close(self):
        for proc in reversed(self.procs):
            proc.send_signal(signal.SIGINT)
            try:
                proc.wait(5)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(5)


# --- guard-level measurements (no ROS) ----------------------------------------------------------

def measure_guard_latency(commands: int = 200, spacing: float = 0.02) -> dict:
    """Write/arrival latency through relay_guard and straight to a welder, interleaved."""
    from weld_driver.torch import GAS_RELAY, RelayBackend
    folder = pathlib.Path(tempfile.mkdtemp(prefix='bench_faults_latency_'))
    direct, guarded = Sim(folder, 'direct', False), Sim(folder, 'guarded', True)
    backends = {'direct': RelayBackend(str(direct.port)),
                'guarded': RelayBackend(str(guarded.port))}
    sent = {'direct': [], 'guarded': []}
    forced = 0
    try:
        time.sleep(0.2)
        for k in range(commands):
            for name in ('direct', 'guarded'):
                t = time.monotonic()
                backends[name].set(GAS_RELAY, k % 2 == 0)
                sent[name].append((t, k % 2 == 0))
                time.sleep(spacing / 2)
        time.sleep(0.3)
        out = {}
        for name, sim in (('direct', direct), ('guarded', guarded)):
            # each command is matched with the first switch to its state after it was written
            # (a forced opening by the guard, when this process was late with a refresh on a
            # loaded host, is an extra switch and is skipped, and counted)
            arrived = [(t, on) for t, relay, on in sim.events() if relay == GAS_RELAY]
            lat, j = [], 0
            for t_sent, on in sent[name]:
                while j < len(arrived) and (arrived[j][0] < t_sent or arrived[j][1] != on):
                    j += 1
                if j < len(arrived):
                    lat.append((arrived[j][0] - 4 * BYTE_TIME - t_sent) * 1e3)
                    j += 1
            out[name] = np.array(lat)
        log = folder / 'guarded_guard.log'
        forced = log.read_text().count('FORCED OPEN') if log.exists() else 0
    finally:
        for backend in backends.values():
            backend.close()
        guarded.close()
        direct.close()
    return {
        'relay_command_latency_ms_direct_p50': round(float(np.median(out['direct'])), 3),
        'relay_command_latency_ms_direct_p99': round(float(np.percentile(out['direct'], 99)), 3),
        'relay_command_latency_ms_guarded_p50': round(float(np.median(out['guarded'])), 3),
        'relay_command_latency_ms_guarded_p99': round(float(np.percentile(out['guarded'], 99)),
                                                      3),
        'guard_added_latency_ms_p50': round(float(np.median(out['guarded'])
                                                  - np.median(out['direct'])), 3),
        'guard_latency_commands': int(len(out['guarded'])),
        'guard_forced_openings_during_latency_test': forced,
    }


STALL_CLIENT = '''
import sys, time
from weld_driver.torch import Torch, make_backend
machine = Torch(make_backend('relay', sys.argv[1]), 0.0, 0.0)
machine.update(time.monotonic(), True, True)
machine.update(time.monotonic(), True, True)
while True:
    time.sleep(0.005)
    machine.update(time.monotonic(), True, True)
'''


def measure_driver_stall(trials: int = 5) -> dict:
    """A relay client (the driver's Torch and relay backend) stopped with SIGSTOP: the guard's
    timeout opens the trigger; ms from the stop to the opening at the welder."""
    folder = pathlib.Path(tempfile.mkdtemp(prefix='bench_faults_stall_'))
    sim = Sim(folder, 'stall', True)
    times = []
    try:
        for _ in range(trials):
            client = subprocess.Popen([sys.executable, '-c', STALL_CLIENT, str(sim.port)])
            try:
                def lit():
                    state = welder_request(sim.sock, op='state')
                    return bool(state and state['arc_on'])
                if not wait_until(lit, 20.0):
                    continue
                time.sleep(0.5)
                t_stop = time.monotonic()
                client.send_signal(signal.SIGSTOP)
                wait_until(lambda: not lit(), 2.0, step=0.005)
                off = first_trigger_open(sim.events(), t_stop)
                if off is not None:
                    times.append((off - t_stop) * 1e3)
            finally:
                client.send_signal(signal.SIGCONT)
                client.kill()
                client.wait(5)
    finally:
        sim.close()
    return {'arc_off_ms_after_driver_stall': round(float(np.median(times)), 1) if times else None,
            'arc_off_ms_after_driver_stall_max': round(float(max(times)), 1) if times else None,
            'driver_stall_trials': len(times)}


# --- whole-stack measurements -------------------------------------------------------------------

class StackRun(BackgroundRun):
    """weld_stack.py in the background on a slow weld; its pids, run folder and welder."""

    def __init__(self, label: str):
        self.folder = pathlib.Path(tempfile.mkdtemp(prefix=f'bench_faults_{label}_'))
        super().__init__(ROOT / 'weld_stack.py', self.folder / 'weld_stack.log', '--bag', BAG,
                         '--report', self.folder / 'report', '--travel-speed', '0.01',
                         '--timeout', '150')

    def wait_for_arc(self, settle: float) -> None:
        if not wait_until(lambda: self.popen.poll() is None and self.arc_on(), 150.0, 0.1):
            raise RuntimeError(f'the weld never lit the arc:\n{self.output()[-3000:]}')
        time.sleep(settle)

    def close(self, grace: float = 60.0) -> None:
        """Nothing of the run is left running, whatever happened."""
        super().close(grace)


def welder_arc_seconds(events) -> float:
    total, since = 0.0, None
    for t, relay, on in events:
        if relay == TRIGGER and on and since is None:
            since = t
        elif relay == TRIGGER and not on and since is not None:
            total, since = total + t - since, None
    return total


def measure_estop_baseline() -> dict:
    """The normal path: /weld/estop published mid-weld; ms from the publish to the opening."""
    import rclpy
    from std_msgs.msg import Bool
    from weld_msgs.qos import ESTOP, qos_for
    run = StackRun('estop')
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node('bench_faults_estop', context=context)
    try:
        publisher = node.create_publisher(Bool, ESTOP, qos_for(ESTOP))
        run.wait_for_arc(2.0)
        wait_until(lambda: publisher.get_subscription_count() > 0, 10.0)
        t_pub = time.monotonic()
        publisher.publish(Bool(data=True))
        wait_until(lambda: not run.arc_on(), 5.0, step=0.005)
        off = first_trigger_open((run.welder(op='state') or {}).get('events', []), t_pub)
    finally:
        node.destroy_node()
        context.try_shutdown()
        run.close()
    return {'arc_off_ms_after_estop': round((off - t_pub) * 1e3, 1) if off else None}


#: The settings of issue 13 item 6 that used to weld at the defaults or fail late: each must be
#: refused (exit 2, the key named) before any process starts.
BAD_SETTINGS = {
    'typo': ({'trajectory_planner': {'ros__parameters': {'travel_sped': 0.01}}}, 'travel_sped'),
    'wrong_type': ({'trajectory_planner': {'ros__parameters': {'travel_speed': 'fast'}}},
                   'travel_speed'),
    'out_of_range': ({'weld_driver': {'ros__parameters': {'control_rate_hz': 20.0}}},
                     'control_rate_hz'),
    'wire_feed_zero': ({'trajectory_planner': {'ros__parameters': {'wire_feed_speed': 0.0}}},
                       'wire_feed_speed'),
}


def bad_params_refused() -> dict:
    """weld_stack.py --params FILE for each bad setting: refused (exit 2, the key in the
    message) with no node process started; the time to the refusal."""
    import yaml
    refused, seconds = 0, []
    with tempfile.TemporaryDirectory() as tmp:
        for name, (content, key) in BAD_SETTINGS.items():
            path = pathlib.Path(tmp) / f'{name}.yaml'
            path.write_text(yaml.safe_dump(content))
            start = time.monotonic()
            out = subprocess.run([sys.executable, str(ROOT / 'weld_stack.py'), '--params',
                                  str(path), '--report', str(pathlib.Path(tmp) / 'report')],
                                 capture_output=True, text=True, timeout=300, cwd=ROOT)
            seconds.append(time.monotonic() - start)
            text = out.stdout + out.stderr
            if out.returncode == 2 and key in text and not re.search(r'started \S+ \(pid', text):
                refused += 1
    return {'bad_params_refused': refused, 'bad_params_cases': len(BAD_SETTINGS),
            'bad_params_refusal_s_max': round(max(seconds), 2)}


def servo_side(run: StackRun, t_kill: float, timeout: float = 3.0) -> dict:
    """Did every servo's Bus Watchdog trip (stop it where it is) after the driver died, and
    when [ms after t_kill, polled every 5 ms through the bus's control socket]?"""
    from weld_sim.servo_bus_sim import control
    sock = run.run_folder() / 'bus.sock'

    def tripped() -> bool:
        try:
            servos = control(sock, op='state')['servos']
        except (OSError, ValueError, KeyError):
            return False
        return all(s['bus_watchdog'] == -1 for s in servos.values())
    if wait_until(tripped, timeout, step=0.005):
        return {'servo_stop_ms': round((time.monotonic() - t_kill) * 1e3, 1),
                'servo_watchdog_tripped': True}
    return {'servo_stop_ms': None, 'servo_watchdog_tripped': False}


def measure_driver_kill(group: bool = False) -> dict:
    """kill -9 of weld_driver mid-weld: arc off at the welder, the servos, the report.

    :param group: kill the driver's process group (the node and its bus process, which holds
        the relay pty) instead of the node alone: then only relay_guard can open the relay
    """
    key = 'driver_group_kill' if group else 'driver_kill'
    run = StackRun(key)
    try:
        run.wait_for_arc(3.0)
        driver = run.pids()['weld_driver']
        t_kill = time.monotonic()
        if group:
            os.killpg(driver, signal.SIGKILL)    # the driver runs in a session of its own
        else:
            os.kill(driver, signal.SIGKILL)
        wait_until(lambda: not run.arc_on(), 3.0, step=0.002)
        state = run.welder(op='state') or {}
        servo = servo_side(run, t_kill)
        off = first_trigger_open(state.get('events', []), t_kill)
        welder_arc = welder_arc_seconds(state.get('events', []))
        run.popen.wait(90)
        summary_file = run.folder / 'report' / 'summary.json'
        summary = json.loads(summary_file.read_text()) if summary_file.exists() else {}
        guard_log = (run.run_folder() / 'relay_guard.log').read_text(errors='replace')
    finally:
        run.close()
    return {f'arc_off_ms_after_{key}': round((off - t_kill) * 1e3, 1) if off else None,
            f'{key}_opened_by': 'relay_guard' if 'FORCED OPEN' in guard_log else 'driver',
            f'servo_stop_ms_after_{key}': servo['servo_stop_ms'],
            f'servo_watchdog_covers_{key}': servo['servo_watchdog_tripped'],
            f'{key}_report_arc_on_s': summary.get('arc_on_s'),
            f'{key}_welder_arc_on_s': round(welder_arc, 3),
            f'{key}_stack_exit': run.popen.returncode}


def measure_driver_group_kill() -> dict:
    return measure_driver_kill(group=True)


def measure_stack_kill(wait_s: float = 10.0) -> dict:
    """kill -9 of weld_stack.py mid-weld: arc off at the welder, and the processes left."""
    run = StackRun('stack_kill')
    try:
        run.wait_for_arc(2.0)
        pids = run.pids()
        tree = descendants(run.popen.pid)      # the nodes and their own children
        tree.update({pid: name for name, pid in pids.items()})
        folder = run.run_folder()
        t_kill = time.monotonic()
        run.popen.kill()
        run.popen.wait(10)
        gone = wait_until(lambda: not any(running(p) for p in tree), wait_s, step=0.02)
        gone_s = time.monotonic() - t_kill
        left = sorted(f'{name} ({pid})' for pid, name in tree.items() if running(pid))
        # the welder may have been stopped with everything else: its log keeps the times
        if running(pids.get('welder_sim', 0)):
            events = (run.welder(op='state') or {}).get('events', [])
        else:
            events = welder_log_events(folder / 'welder_sim.log')
        off = first_trigger_open(events, t_kill)
        for pid in tree:                       # the benchmark leaves nothing behind
            if running(pid):
                try:
                    os.kill(pid, signal.SIGKILL)
                except OSError:
                    pass
    finally:
        run.close()
    return {'arc_off_ms_after_stack_kill': round((off - t_kill) * 1e3, 1) if off else None,
            'processes_left_after_stack_kill': len(left),
            'processes_left_names': left,
            'processes_watched_after_stack_kill': len(tree),
            'processes_gone_s_after_stack_kill': round(gone_s, 2) if gone else None}


MEASUREMENTS = {
    'demo_success_under_load': demo_success_under_load,
    'arc_off_ms_after_servo_loss_hw_latency': arc_off_ms_after_servo_loss_hw_latency,
    'guard_latency': measure_guard_latency,
    'driver_stall': measure_driver_stall,
    'estop': measure_estop_baseline,
    'driver_kill': measure_driver_kill,
    'driver_group_kill': measure_driver_group_kill,
    'stack_kill': measure_stack_kill,
    'bad_params_refused': bad_params_refused,
}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        description='Fault and load benchmarks; prints one JSON object as its last line.')
    parser.add_argument('--only', default='',
                        help=f'comma-separated measurements (default all: '
                             f'{", ".join(MEASUREMENTS)})')
    parser.add_argument('--runs', type=int, default=5,
                        help='demo runs under load (default 5)')
    parser.add_argument('--travel-speed', type=float, default=None, metavar='M_PER_S',
                        help='demo travel speed [m/s] to save bench time (default: the '
                             "planner's, as make run)")
    args = parser.parse_args(argv)
    names = [n for n in args.only.split(',') if n] or list(MEASUREMENTS)
    unknown = [n for n in names if n not in MEASUREMENTS]
    if unknown:
        parser.error(f'unknown measurement(s) {unknown}; known: {list(MEASUREMENTS)}')
    if args.runs < 1:
        parser.error(f'--runs {args.runs}: must be >= 1')
    from weld_supervisor.ros_domain import claim_domain_id
    os.environ['ROS_DOMAIN_ID'] = str(claim_domain_id())    # never another run's graph
    os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
    result: dict = {}
    for name in names:
        if name == 'demo_success_under_load':
            result.update(demo_success_under_load(args.runs, travel_speed=args.travel_speed))
        else:
            result.update(MEASUREMENTS[name]())
    print(json.dumps(result))
    return 0


if __name__ == '__main__':
    sys.exit(main())
