"""Fixtures of weld_driver's tests: small weld plans (the simulators are in the root conftest)."""

from __future__ import annotations

import pathlib
import time

import numpy as np
import pytest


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
    from weld_driver.plan_executor import plan_from_arrays

    def make(duration: float = 3.0, stamp=(1, 0), start=None, velocities=False):
        t, q, on, ws, we, off = weld_plan_arrays(arm, duration, start=start)
        vel = np.gradient(q, t, axis=0) if velocities else None
        return plan_from_arrays(arm.joint_names, arm.joint_names, t, q, vel, on, ws, we, off,
                                0.12, 21.0, stamp)
    return make
