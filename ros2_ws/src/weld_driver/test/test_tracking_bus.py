"""Seam tracking in the bus process: servo_bus_sim and welder_sim on ptys, the bus process
started by 'spawn', corrections computed by plan_correction as the node does. No DDS."""

from __future__ import annotations

import time

import numpy as np
import pytest
from weld_geometry.forward_kinematics import forward_position

from weld_driver import plan_correction as pc
from weld_driver import plan_executor as ex
from weld_driver.bus_process import BusClient, BusConfig

OFFSET = 0.002        # [m] the seam measured 2 mm to the left of the plan


def wait(predicate, timeout: float = 30.0, step: float = 0.01) -> bool:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(step)
    return bool(predicate())


@pytest.fixture
def bus(bus_sim, welder):
    logs = []
    config = BusConfig(
        arm_file='', port=bus_sim.port, baud_rate=1_000_000, servo_model='XM430-W350',
        latency_timer_ms=16.0, bus_retries=2, torch_backend='relay', torch_port=welder.port,
        control_rate_hz=200.0, publish_rate_hz=50.0, postflow_time=0.1,
        executor=ex.ExecutorParams(watchdog_timeout=0.5, preflow_time=0.1, auto_start=True))
    client = BusClient(config, log=lambda lvl, text: logs.append((lvl, text)))
    client.logs = logs
    yield client
    if client.alive():
        client.stop(torque_off=True)


def state(bus):
    bus.send('heartbeat')
    return bus.state


def measured_seam(geo: pc.PlanGeometry, offset: float) -> np.ndarray:
    """The plan's weld path shifted sideways by offset [m] (left +), on the plate plane, every
    ~1 mm: what the detector would report for a seam that moved."""
    idx = geo.weld_index[::max(1, len(geo.weld_index) // 40)]
    xy = geo.tool[idx, :2] + offset * geo.normal[idx]
    return np.column_stack([xy, np.zeros(len(xy))])


def test_a_correction_mid_plan_moves_the_measured_path_and_a_jump_is_refused(
        bus, welder, arm, make_plan):
    assert wait(lambda: (s := state(bus)) is not None and s.bus_ready
                and s.positions is not None), bus.logs
    plan = make_plan(duration=8.0, stamp=(3, 0), start=state(bus).positions)
    assert bus.send('plan', plan)
    assert wait(lambda: state(bus).torch_state.arc_on), bus.logs
    tracker = pc.SeamTracker(plan, arm, pc.TrackingLimits())
    geo = tracker.geometry
    # a correction before any: a profile that steps is refused, nothing changes
    s = state(bus)
    t_now = s.time_from_start + (time.monotonic() - s.stamp)
    jump = pc.CorrectionProfile(plan.stamp, 1, plan.times.copy(),
                                np.full((len(plan.times), 3), 0.01), t_now)
    ok, text, t_wall = bus.correct(jump)
    assert not ok and 'discontinuous' in text, text
    assert t_wall > 0
    # wait until the plan is in its weld phase, then the seam is measured 2 mm to the left
    assert wait(lambda: state(bus).time_from_start > plan.weld_start_time + 0.5)
    samples = []                       # (plan time, measured joint angles)

    def record(until: float):
        while True:
            s = state(bus)
            if s.state != ex.EXECUTING or s.time_from_start >= until:
                return s
            if s.positions is not None:
                samples.append((s.time_from_start, s.positions.copy()))
            time.sleep(0.02)
    s = state(bus)
    t_now = s.time_from_start + (time.monotonic() - s.stamp)
    decision = tracker.on_seam(measured_seam(geo, OFFSET), t_now)
    assert decision.kind == pc.CORRECT, decision.reason
    sent = time.time()
    ok, text, t_wall = bus.correct(decision.profile)
    assert ok, text
    assert sent <= t_wall <= time.time()
    print(f'correction taken {(t_wall - sent) * 1000:.2f} ms after it was sent')
    tracker.accepted(decision)
    assert wait(lambda: state(bus).corrections == 1)
    # a second measurement of the same seam: continuous with the first, taken too
    s = state(bus)
    again = tracker.on_seam(measured_seam(geo, OFFSET), s.time_from_start
                            + (time.monotonic() - s.stamp))
    ok, text, _ = bus.correct(again.profile)
    assert ok, text
    tracker.accepted(again)
    t_h = decision.handover_time
    s = record(plan.weld_end_time - 0.5)
    assert s.state == ex.EXECUTING and s.torch_state.arc_on, s.reason
    # the measured tool path: on the plan before the hand-over, 2 mm to its left once the
    # correction has ramped in (1 s at these limits), within the servos' resolution
    t = np.array([x for x, _ in samples])
    q = np.array([y for _, y in samples])
    q_plan = np.stack([np.interp(t, plan.times, plan.positions[:, j]) for j in range(3)], 1)
    normal = np.stack([np.interp(t, geo.times, geo.normal[:, j]) for j in range(2)], 1)
    lateral = np.einsum('ij,ij->i', (forward_position(arm, q) - forward_position(arm, q_plan))
                        [:, :2], normal)
    late = t > t_h + 1.5
    assert late.sum() > 20
    print(f'lateral offset of the measured path: {np.mean(lateral[late]) * 1000:.3f} mm '
          f'(sd {np.std(lateral[late]) * 1000:.3f} mm), before the hand-over '
          f'{np.mean(lateral[t < t_h]) * 1000 if np.any(t < t_h) else 0:.3f} mm')
    assert abs(np.mean(lateral[late]) - OFFSET) < 0.0003
    if np.any(t < t_h):
        assert abs(np.mean(lateral[t < t_h])) < 0.0003
    # tracking ends the weld (e.g. the seam lost): arc off first, then hold, with the reason
    reason = 'tracking: no seam found for 20.1 mm of weld travel (test)'
    t0 = time.monotonic()                     # the welder's event clock
    ok, text, _ = bus.end_weld(plan.stamp, reason)
    assert ok and 'weld ended' in text
    assert wait(lambda: state(bus).state == ex.ABORTED, 10.0)
    assert state(bus).reason == reason
    events = welder.control(op='state')['events']
    off = [e[0] for e in events if e[1] == 1 and not e[2]]
    assert off and off[-1] >= t0 and not welder.control(op='state')['arc_on']
    # and nothing more is taken for that plan
    ok, text, _ = bus.correct(again.profile)
    assert not ok and 'no plan is executing' in text
    ok, text, _ = bus.end_weld(plan.stamp, reason)
    assert not ok
