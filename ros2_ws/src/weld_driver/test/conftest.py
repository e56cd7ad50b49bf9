"""Fixtures of weld_driver's tests: the software servo bus and welder as real processes, and
small weld plans."""

from __future__ import annotations

import pathlib
import time

import numpy as np
import pytest


class SimProcess:
    """A running simulator: its pty link, control socket and process."""

    def __init__(self, proc, link: pathlib.Path, sock: pathlib.Path):
        self.proc, self.port, self.sock = proc, str(link), str(sock)

    def control(self, **request) -> dict:
        from weld_driver.sim_control import request as send
        return send(self.sock, **request)


def _wait_for(paths, proc, timeout=20.0):
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if all(p.exists() for p in paths):
            return
        if not proc.alive():
            break
        time.sleep(0.05)
    raise RuntimeError(f'simulator did not come up: {proc.output()[-2000:]}')


@pytest.fixture
def bus_sim(spawn, tmp_path):
    """servo_bus_sim with servos 1,2,3 on tmp_path/ttyWELD0, control tmp_path/bus.sock."""
    link, sock = tmp_path / 'ttyWELD0', tmp_path / 'bus.sock'
    proc = spawn('node:weld_driver/servo_bus_sim', '--link', link, '--control', sock,
                 name='servo_bus_sim')
    _wait_for([link, sock], proc)
    return SimProcess(proc, link, sock)


@pytest.fixture
def welder(spawn, tmp_path):
    """welder_sim on tmp_path/ttyTORCH0, control tmp_path/welder.sock."""
    link, sock = tmp_path / 'ttyTORCH0', tmp_path / 'welder.sock'
    proc = spawn('node:weld_driver/welder_sim', '--link', link, '--control', sock,
                 name='welder_sim')
    _wait_for([link, sock], proc)
    return SimProcess(proc, link, sock)


@pytest.fixture
def arm():
    from weld_kinematics.arm_model import load_arm
    return load_arm()


def weld_plan_arrays(arm, duration: float = 3.0, n: int = 31, start=None):
    """A short weld from `start` (default: home) sweeping the base joint: (times, positions,
    arc_on, weld_start, weld_end, arc_off). Arc window 0.5 .. duration - 0.4 s."""
    q0 = np.asarray(arm.home_position if start is None else start, dtype=float)
    t = np.linspace(0.0, duration, n)
    s = 0.5 - 0.5 * np.cos(np.pi * t / duration)
    q = np.stack([q0[0] + 0.3 * s, q0[1] + 0.05 * s, q0[2] - 0.05 * s], axis=1)
    return t, q, 0.5, 0.7, duration - 0.6, duration - 0.4


@pytest.fixture
def plan_arrays():
    """weld_plan_arrays(arm, duration=3.0, n=31, start=None) as a fixture."""
    return weld_plan_arrays


@pytest.fixture
def make_plan(arm):
    """make_plan(duration=3.0, stamp=(1, 0), start=None) -> executor.Plan."""
    from weld_driver.executor import plan_from_arrays

    def make(duration: float = 3.0, stamp=(1, 0), start=None, velocities=False):
        t, q, on, ws, we, off = weld_plan_arrays(arm, duration, start=start)
        vel = np.gradient(q, t, axis=0) if velocities else None
        return plan_from_arrays(arm.joint_names, arm.joint_names, t, q, vel, on, ws, we, off,
                                0.12, 21.0, stamp)
    return make
