#!/usr/bin/env python3
"""Fault and load benchmarks of the stack: one function per measurement, each returning its
JSON keys; main() runs the ones asked for (all by default) and prints one JSON object last.

- ``demo_success_under_load``: the demo (weld_stack.py on the default bag, every node its own
  process) N times with two CPU hogs (``yes > /dev/null``) beside it on the host's cores;
  how many runs finish their weld (exit code 0). Goal: 5 of 5.
- ``arc_off_ms_after_servo_loss_hw_latency``: servo 2 stops answering mid-weld; time from the
  fault to the trigger relay opening, through the driver's bus process (its own process, as in
  the stack) with the hardware setting: USB latency timer 1 ms, 1 retry. Goal: <= 15 ms.

The machine is shared (2 cores, other work running): timings are noisy, the tail most of all.
"""

from __future__ import annotations

import argparse
import json
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import time

ROOT = pathlib.Path(__file__).resolve().parents[1]
DEFAULT_BAG = ROOT / 'bags' / 'oblique.mcap'     # weld_stack.py's default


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
    codes, seconds, failures = [], [], []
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
            if out.returncode != 0:
                tail = (out.stdout + out.stderr).strip().splitlines()[-8:]
                failures.append({'run': k, 'exit': out.returncode, 'tail': tail})
            print(f'demo run {k + 1}/{runs} beside {hogs} CPU hogs: exit {out.returncode} '
                  f'in {seconds[-1]} s', file=sys.stderr)
    finally:
        stop(load)
    for f in failures:
        print(f'run {f["run"]} exit {f["exit"]}:\n  ' + '\n  '.join(f['tail']), file=sys.stderr)
    return {'demo_success_under_load': sum(c == 0 for c in codes),
            'demo_runs_under_load': runs, 'demo_cpu_hogs': hogs,
            'demo_exit_codes_under_load': codes, 'demo_seconds_under_load': seconds,
            'demo_travel_speed_m_per_s': travel_speed,
            'host_cpus': os.cpu_count()}


def arc_off_ms_after_servo_loss_hw_latency(repeats: int = 7) -> dict:
    """Servo 2 silent mid-weld -> trigger relay open [ms], latency timer 1 ms, 1 retry, through
    the driver's bus process (spawned, real-time where allowed) on the software bus."""
    import numpy as np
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


MEASUREMENTS = {
    'demo_success_under_load': demo_success_under_load,
    'arc_off_ms_after_servo_loss_hw_latency': arc_off_ms_after_servo_loss_hw_latency,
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
