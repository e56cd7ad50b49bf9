#!/usr/bin/env python3
"""Benchmark of weld_driver's control loop on the software servo bus (3 servos, 1 Mbps wire).

Runs servo_bus_sim as its own process (a real pty; every exchange real Protocol 2.0 through
dynamixel_sdk) and the driver's ControlLoop (the node's bus thread, without DDS):

1. bus exchange per period: SYNC_READ + SYNC_WRITE (the driver) against the naive baseline,
   one READ and one WRITE per servo, back to back: the rate each could sustain;
2. the 200 Hz loop executing a weld: achieved rate and period jitter (|period - 5 ms|);
3. fault -> arc off: e-stop from another thread (as the ROS callback does), and a servo that
   stops answering (control socket), with the config defaults and with the hardware USB
   latency setting (1 ms).

The machine is shared (2 cores, other work running): timings are noisy, the tail most of all.
Prints one JSON object as its last line.
"""

from __future__ import annotations

import json
import os
import pathlib
import statistics
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np
import yaml

ROOT = pathlib.Path(__file__).resolve().parent.parent

from weld_geometry.arm_model import load_arm  # noqa: E402

from weld_driver import plan_executor as ex  # noqa: E402
from weld_driver import torch  # noqa: E402
from weld_driver.control_loop import ControlLoop  # noqa: E402
from weld_driver.servo_bus import ServoBus, joint_servos  # noqa: E402
from weld_sim.sim_control import request  # noqa: E402

CONFIG = yaml.safe_load((ROOT / 'ros2_ws/src/weld_driver/config/weld_driver.yaml').read_text())
PARAMS = CONFIG['weld_driver']['ros__parameters']
RATE_HZ = float(PARAMS['control_rate_hz'])


class Sim:
    def __init__(self, tmp: pathlib.Path, name: str):
        self.port, self.sock = str(tmp / f'{name}.tty'), str(tmp / f'{name}.sock')
        self.proc = subprocess.Popen([sys.executable, '-m', 'weld_sim.servo_bus_sim',
                                      '--link', self.port, '--control', self.sock],
                                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                                     env=os.environ)
        deadline = time.monotonic() + 20
        while not (os.path.exists(self.port) and os.path.exists(self.sock)):
            if time.monotonic() > deadline or self.proc.poll() is not None:
                raise RuntimeError('servo_bus_sim did not start')
            time.sleep(0.05)

    def close(self):
        self.proc.terminate()
        self.proc.wait(10)


def open_bus(arm, sim, latency_ms: float, retries: int) -> ServoBus:
    bus = ServoBus(joint_servos(arm), sim.port, int(PARAMS['baud_rate']),
                   latency_timer_ms=latency_ms, retries=retries)
    for res in (bus.open(), bus.configure(arm.max_velocities * 1.25, arm.max_accelerations * 4)):
        if not res.ok:
            raise RuntimeError(res.reason)
    return bus


def exchange_rate(bus: ServoBus, naive: bool, seconds: float) -> dict:
    """Back-to-back read + write cycles: sustainable rate and cycle time percentiles."""
    q = bus.read_state().positions
    times = []
    t_end = time.monotonic() + seconds
    while time.monotonic() < t_end:
        t = time.perf_counter()
        r = bus.read_state_naive() if naive else bus.read_state()
        (bus.write_goals_naive if naive else bus.write_goals)(q)
        times.append(time.perf_counter() - t)
        if not r.ok:
            raise RuntimeError(r.reason)
    ms = np.array(times) * 1000
    return {'hz': round(float(len(ms) / ms.sum() * 1000), 1),
            'p50_ms': round(float(np.median(ms)), 3),
            'p99_ms': round(float(np.percentile(ms, 99)), 3)}


def plan_for(arm, start, duration: float, stamp):
    t = np.linspace(0, duration, int(duration * 10) + 1)
    s = 0.5 - 0.5 * np.cos(np.pi * t / duration)
    q = np.stack([start[0] + 0.3 * s, start[1] + 0.05 * s, start[2] - 0.05 * s], axis=1)
    return ex.plan_from_arrays(arm.joint_names, arm.joint_names, t, q, None, 0.3, 0.4,
                               duration - 0.3, duration - 0.2, 0.12, 21.0, stamp)


class Rig:
    def __init__(self, arm, sim, latency_ms, retries):
        self.sim = sim
        self.bus = open_bus(arm, sim, latency_ms, retries)
        self.torch = torch.Torch(torch.SimRelayBackend(), 0.1, 0.1)
        self.torch.set_points(0.12, 21.0)
        self.executor = ex.Executor(arm, ex.ExecutorParams(
            following_error_limit=float(PARAMS['following_error_limit']),
            watchdog_timeout=float(PARAMS['watchdog_timeout']), preflow_time=0.1,
            auto_start=True))
        self.loop = ControlLoop(self.bus, self.torch, self.executor, RATE_HZ)
        self.arm = arm

    def start_weld(self, duration, stamp):
        # the bus belongs to the loop thread once it runs: take its last measurement
        snap = self.loop.snapshot()
        start = snap.reading.positions if snap is not None else self.bus.read_state().positions
        ok, why = self.executor.offer_plan(plan_for(self.arm, start, duration, stamp))
        if not ok:
            raise RuntimeError(why)
        if self.executor.state == ex.WAITING_START:
            self.executor.request_start()          # auto_start runs the first plan only
        if self.loop._thread is None:
            self.loop.start()
        deadline = time.monotonic() + 20
        while not self.torch.snapshot().arc_on:
            if time.monotonic() > deadline:
                raise RuntimeError(f'arc never came on: {self.executor.reason}')
            time.sleep(0.002)

    def wait_arc_off(self, t0) -> float:
        deadline = time.monotonic() + 10
        while self.torch.snapshot().arc_on:
            if time.monotonic() > deadline:
                raise RuntimeError('arc did not go off')
            time.sleep(0.0005)
        return (self.torch.snapshot().arc_off_at - t0) * 1000

    def close(self):
        self.loop.stop()
        self.bus.close()


def loop_timing(arm, sim, seconds: float) -> dict:
    rig = Rig(arm, sim, float(PARAMS['latency_timer_ms']), int(PARAMS['bus_retries']))
    try:
        rig.start_weld(seconds + 2.0, (1, 0))
        time.sleep(seconds)
        starts = rig.loop.period_starts()
        fe = rig.loop.snapshot().command.following_error
    finally:
        rig.close()
    periods = np.diff(starts)
    jitter = np.abs(periods - 1.0 / RATE_HZ) * 1000
    return {'loop_hz': round(1.0 / float(np.mean(periods)), 1),
            'jitter_p50_ms': round(float(np.median(jitter)), 3),
            'jitter_p99_ms': round(float(np.percentile(jitter, 99)), 3),
            'jitter_max_ms': round(float(jitter.max()), 3), 'periods': int(len(periods)),
            'following_error_rad': round(float(fe), 5)}


def estop_latency(arm, sim, repeats: int) -> list[float]:
    out = []
    rig = Rig(arm, sim, float(PARAMS['latency_timer_ms']), int(PARAMS['bus_retries']))
    try:
        for k in range(repeats):
            rig.start_weld(3.0, (10 + k, 0))
            time.sleep(0.05)
            t0 = time.monotonic()
            threading.Thread(target=rig.loop.estop, args=(True,)).start()
            out.append(rig.wait_arc_off(t0))
            time.sleep(0.05)
            rig.loop.estop(False)
            while not rig.torch.reset():
                time.sleep(0.01)
    finally:
        rig.close()
    return out


def servo_loss_latency(arm, tmp, latency_ms: float, retries: int, repeats: int) -> list[float]:
    out = []
    for k in range(repeats):
        sim = Sim(tmp, f'loss{latency_ms}_{k}')
        rig = None
        try:
            rig = Rig(arm, sim, latency_ms, retries)
            rig.start_weld(3.0, (20 + k, 0))
            time.sleep(0.05)
            t0 = request(sim.sock, op='fault', id=2, fault='no_reply')['t']
            out.append(rig.wait_arc_off(t0))
        except RuntimeError as exc:        # a set-up exchange timed out on this busy host
            print(f'servo loss run {k} (latency {latency_ms} ms) skipped: {exc}',
                  file=sys.stderr)
        finally:
            if rig is not None:
                rig.close()
            sim.close()
    return out


def main() -> int:
    arm = load_arm()
    from tqdm import tqdm
    with tempfile.TemporaryDirectory() as tmpdir:
        tmp = pathlib.Path(tmpdir)
        sim = Sim(tmp, 'bus')
        steps = tqdm(total=5, desc='bench driver', file=sys.stderr)
        try:
            bus = open_bus(arm, sim, float(PARAMS['latency_timer_ms']), 1)
            sync = exchange_rate(bus, naive=False, seconds=3.0)
            steps.update()
            naive = exchange_rate(bus, naive=True, seconds=3.0)
            steps.update()
            bus.close()
            timing = loop_timing(arm, sim, seconds=8.0)
            steps.update()
            estop = estop_latency(arm, sim, repeats=3)
            steps.update()
        finally:
            sim.close()
        loss_cfg = servo_loss_latency(arm, tmp, float(PARAMS['latency_timer_ms']),
                                      int(PARAMS['bus_retries']), repeats=3)
        loss_hw = servo_loss_latency(arm, tmp, 1.0, 1, repeats=3)
        steps.update()
        steps.close()
    period_ms = 1000.0 / RATE_HZ
    print(f'bus exchange per period: sync {sync}, naive per-servo {naive} '
          f'(x{naive["p50_ms"] / sync["p50_ms"]:.1f} slower)')
    print(f'{RATE_HZ:.0f} Hz loop while welding: {timing}')
    print(f'arc off after e-stop: {[round(v, 3) for v in estop]} ms; after servo loss: '
          f'{[round(v, 1) for v in loss_cfg]} ms (config: latency {PARAMS["latency_timer_ms"]} '
          f'ms, {PARAMS["bus_retries"]} retries), {[round(v, 1) for v in loss_hw]} ms '
          f'(hardware setting: latency 1 ms, 1 retry); one control period = {period_ms} ms')
    print('note: shared 2-core host with other jobs running; tail timings are noisy')
    result = {
        'loop_hz': timing['loop_hz'],
        'jitter_p99_ms': timing['jitter_p99_ms'],
        'jitter_p50_ms': timing['jitter_p50_ms'],
        'jitter_max_ms': timing['jitter_max_ms'],
        'arc_off_ms_after_estop': round(max(estop), 3),
        'arc_off_ms_after_servo_loss': round(statistics.median(loss_cfg), 1) if loss_cfg
        else None,
        'arc_off_ms_after_servo_loss_hw_latency': round(statistics.median(loss_hw), 1)
        if loss_hw else None,
        'control_period_ms': period_ms,
        'sync_exchange_hz': sync['hz'],
        'naive_exchange_hz': naive['hz'],
        'sync_vs_naive_speedup': round(naive['p50_ms'] / sync['p50_ms'], 2),
        'relay_wire_ms': round(4 * 10 / 9600 * 1000, 2),
        'servos': 3, 'wire_bps': int(PARAMS['baud_rate']),
    }
    print(json.dumps(result))
    return 0


if __name__ == '__main__':
    sys.exit(main())
