"""The executor state machine and interlocks (pure), then the control loop on the real bus."""

import threading
import time

import numpy as np
import pytest

from weld_driver import plan_executor as ex
from weld_driver import torch
from weld_driver.control_loop import ControlLoop
from weld_driver.errors import PlanError
from weld_driver.servo_bus import ServoBus, joint_servos


def run(executor, plan_start, t0=0.0, dt=0.005, until=None, measured_fn=None, steps=2000):
    """Step the executor with perfect tracking (measured = last goal); return the commands."""
    q = np.array(plan_start, dtype=float)
    cmds = []
    for k in range(steps):
        now = t0 + k * dt
        m = measured_fn(now, q) if measured_fn else q
        cmd = executor.step(now, m)
        cmds.append((now, cmd))
        if cmd.goal is not None:
            q = cmd.goal.copy()
        if until and until(cmd):
            break
    return cmds


# --- plans and validation ----------------------------------------------------------------------

def test_valid_plan_passes(arm, make_plan):
    assert ex.validate_plan(make_plan(), arm) == ''
    assert ex.validate_plan(make_plan(velocities=True), arm) == ''


@pytest.mark.parametrize('mutate, words', [
    (lambda p: setattr(p, 'positions', p.positions[:1]) or setattr(p, 'times', p.times[:1]),
     'needs at least 2'),
    (lambda p: p.positions.__setitem__((3, 1), np.nan), 'positions[3] is not finite'),
    (lambda p: p.positions.__setitem__((4, 1), 2.5), 'outside the joint limits'),
    (lambda p: p.times.__setitem__(5, p.times[4]), 'times must increase'),
    (lambda p: setattr(p, 'arc_off_time', 99.0), 'arc_off'),
    (lambda p: setattr(p, 'arc_on_time', 1.0) or setattr(p, 'weld_start_time', 0.8),
     'arc_on <= weld_start'),
    (lambda p: setattr(p, 'voltage', 0.0), 'voltage'),
    (lambda p: p.positions.__setitem__((10, 0), p.positions[9, 0] + 0.5), 'max_velocity'),
])
def test_invalid_plans_are_rejected_with_the_reason(arm, make_plan, mutate, words):
    plan = make_plan()
    mutate(plan)
    assert words in ex.validate_plan(plan, arm)


def test_plan_from_arrays_reorders_joints_and_names_mismatches(arm):
    names = list(reversed(arm.joint_names))
    q = np.array([[-1.8, 1.2, 0.0], [-1.7, 1.2, 0.1]])
    plan = ex.plan_from_arrays(names, arm.joint_names, [0, 1], q, None, 0, 0, 0.5, 1, 0.1, 20)
    assert np.allclose(plan.positions[0], [0.0, 1.2, -1.8])
    with pytest.raises(PlanError, match='do not match the arm joints'):
        ex.plan_from_arrays(['a', 'b', 'c'], arm.joint_names, [0, 1], q, None, 0, 0, 0.5, 1,
                            0.1, 20)


def test_hermite_interpolation_passes_through_points_and_is_smooth(arm, make_plan):
    plan = make_plan(velocities=True)
    traj = ex.Trajectory(plan, plan.positions[0], arm)
    assert traj.approach == 0.0
    for i in (0, 7, 30):
        q, _ = traj.sample(plan.times[i])
        assert np.allclose(q, plan.positions[i])
    q1, v1 = traj.sample(1.234)
    q2, _ = traj.sample(1.234 + 1e-5)
    assert np.allclose((q2 - q1) / 1e-5, v1, atol=1e-3)


def test_far_start_gets_a_slow_approach_move_with_the_arc_off(arm, make_plan):
    plan = make_plan()
    start = plan.positions[0] + np.array([0.4, -0.3, 0.2])
    traj = ex.Trajectory(plan, start, arm)
    assert traj.approach >= 0.5
    assert np.allclose(traj.sample(0.0)[0], start)
    assert np.allclose(traj.sample(traj.approach)[0], plan.positions[0])
    ts = np.linspace(0, traj.approach, 200)
    vel = np.array([traj.sample(t)[1] for t in ts])
    assert np.all(np.abs(vel) <= arm.max_velocities * 0.5 + 1e-9)
    assert not any(traj.arc_window(t) for t in ts[:-1])


# --- the state machine ---------------------------------------------------------------------------

def test_plan_waits_for_start_then_arc_only_inside_its_window(arm, make_plan):
    e = ex.Executor(arm, ex.ExecutorParams(preflow_time=0.3))
    plan = make_plan()
    assert e.offer_plan(plan) == (True, 'accepted; waiting for /weld/start')
    cmds = run(e, plan.positions[0], steps=20)
    assert all(c.state == ex.WAITING_START and c.goal is None and not c.want_arc
               for _, c in cmds)
    assert e.request_start()[0]
    cmds = run(e, plan.positions[0], t0=1.0, until=lambda c: c.state == ex.DONE)
    assert cmds[0][1].torque is True                      # torque only now
    arc = [(c.time_from_start, c.want_arc, c.want_gas) for _, c in cmds
           if c.state == ex.EXECUTING]
    assert any(a for _, a, _ in arc)
    for tfs, a, g in arc:
        assert a == (plan.arc_on_time <= tfs < plan.arc_off_time)
        if a:
            assert g
    assert any(g and not a for tfs, a, g in arc if tfs < plan.arc_on_time)   # preflow gas
    assert cmds[-1][1].state == ex.DONE and not cmds[-1][1].want_arc
    assert not e.request_start()[0]                       # consumed: never weld twice
    assert e.offer_plan(plan)[0] is False                  # same stamp: already executed


def test_auto_start_runs_the_first_plan_only(arm, make_plan):
    e = ex.Executor(arm, ex.ExecutorParams(auto_start=True))
    assert 'auto_start' in e.offer_plan(make_plan(stamp=(1, 0)))[1]
    run(e, make_plan().positions[0], until=lambda c: c.state == ex.DONE)
    assert e.offer_plan(make_plan(stamp=(2, 0))) == (True, 'accepted; waiting for /weld/start')


def test_new_plan_while_executing_is_ignored(arm, make_plan):
    e = ex.Executor(arm, ex.ExecutorParams(auto_start=True))
    e.offer_plan(make_plan(stamp=(1, 0)))
    run(e, make_plan().positions[0], steps=50)
    assert e.state == ex.EXECUTING
    ok, text = e.offer_plan(make_plan(stamp=(2, 0)))
    assert not ok and 'never switch' in text and e.plan.stamp == (1, 0)


def test_following_error_aborts_with_the_arc_off(arm, make_plan):
    e = ex.Executor(arm, ex.ExecutorParams(auto_start=True, following_error_limit=0.05))
    plan = make_plan()
    e.offer_plan(plan)

    def measured(now, q):       # from t = 1.2 s the base lags its goal by 0.06 rad
        m = q.copy()
        if now > 1.2:
            m[0] -= 0.06
        return m
    cmds = run(e, plan.positions[0], measured_fn=measured, until=lambda c: c.state == ex.ABORTED)
    last = cmds[-1][1]
    assert last.state == ex.ABORTED and 'following error' in last.reason
    assert 'base_yaw' in last.reason and last.fault and not last.want_arc
    assert last.goal is not None                           # hold_on_fault: hold position


def test_estop_latches_holds_and_clears(arm, make_plan):
    e = ex.Executor(arm, ex.ExecutorParams(auto_start=True))
    plan = make_plan()
    e.offer_plan(plan)
    cmds = run(e, plan.positions[0], steps=300)
    assert cmds[-1][1].want_arc
    q_now = cmds[-1][1].goal
    assert e.set_estop(True)
    cmd = e.step(10.0, q_now)
    assert cmd.state == ex.ESTOP and not cmd.want_arc and cmd.fault
    assert np.allclose(cmd.goal, q_now)                    # stopped where it is
    assert np.allclose(e.step(10.5, q_now + 0.01).goal, q_now)
    assert not e.request_start()[0] and not e.offer_plan(make_plan(stamp=(5, 0)))[0]
    assert e.set_estop(False)
    assert e.step(11.0, q_now).state == ex.IDLE


def test_watchdog_gap_aborts(arm, make_plan):
    e = ex.Executor(arm, ex.ExecutorParams(auto_start=True, watchdog_timeout=0.1))
    plan = make_plan()
    e.offer_plan(plan)
    cmds = run(e, plan.positions[0], steps=150)
    q = cmds[-1][1].goal
    cmd = e.step(cmds[-1][0] + 0.25, q)                    # a 250 ms hole in the loop
    assert cmd.state == ex.ABORTED and 'watchdog' in cmd.reason and not cmd.want_arc


def test_a_late_period_resumes_the_plan_where_it_was_instead_of_jumping_ahead(arm, make_plan):
    """A 60 ms stall (a busy host, short of the watchdog) moves the set point by at most
    max_plan_step of the plan, so the servos are not left 60 ms behind; the plan then runs
    to its end, later by the stall."""
    params = ex.ExecutorParams(auto_start=True, watchdog_timeout=0.1, max_plan_step=0.015)
    e = ex.Executor(arm, params)
    plan = make_plan()
    e.offer_plan(plan)
    cmds = run(e, plan.positions[0], steps=150)
    now, q = cmds[-1][0], cmds[-1][1].goal
    before = e.trajectory.sample(e._t_exec)[0]
    cmd = e.step(now + 0.06, q)
    assert cmd.state == ex.EXECUTING and cmd.following_error < 1e-9
    moved = np.max(np.abs(cmd.goal - before))
    expected = np.max(np.abs(e.trajectory.sample(e._t_exec)[0] - before))
    assert moved == pytest.approx(expected) and e._t_exec == pytest.approx(149 * 0.005 + 0.015)
    rest = run(e, cmd.goal, t0=now + 0.065, until=lambda c: c.state == ex.DONE, steps=5000)
    assert rest[-1][1].state == ex.DONE
    assert rest[-1][0] == pytest.approx(plan.duration + 0.045, abs=0.011)


def test_a_silent_bus_period_holds_the_plan_and_keeps_the_torch_requests(arm, make_plan):
    """hold(): the period the control loop could not read (no servo answered) writes nothing,
    stops the plan's clock and keeps the arc as it was; the next period is not a watchdog gap."""
    e = ex.Executor(arm, ex.ExecutorParams(auto_start=True, watchdog_timeout=0.1))
    plan = make_plan()
    e.offer_plan(plan)
    cmds = run(e, plan.positions[0], steps=150)
    now, last = cmds[-1]
    t_exec = e._t_exec
    for k in range(1, 4):                        # 3 held periods, 30 ms apart: 90 ms in all
        held = e.hold(now + 0.03 * k)
        assert held.goal is None and held.torque is None and held.state == ex.EXECUTING
        assert (held.want_gas, held.want_arc) == (last.want_gas, last.want_arc) == (True, True)
        assert e._t_exec == t_exec
    cmd = e.step(now + 0.095, last.goal)
    assert cmd.state == ex.EXECUTING and e._t_exec == pytest.approx(t_exec + 0.005)
    e.set_estop(True)
    assert e.hold(now + 0.1) is None             # an e-stop is step()'s to handle


def test_bus_fault_aborts_and_torque_off_without_hold(arm, make_plan):
    e = ex.Executor(arm, ex.ExecutorParams(auto_start=True, hold_on_fault=False))
    plan = make_plan()
    e.offer_plan(plan)
    cmds = run(e, plan.positions[0], steps=100)
    cmd = e.step(cmds[-1][0] + 0.005, None, bus_fault='servo 2: no status packet')
    assert cmd.state == ex.ABORTED and cmd.torque is False and cmd.goal is None
    assert 'servo 2' in cmd.reason and cmd.fault
    assert e.step(cmds[-1][0] + 0.01, None, bus_fault='servo 3: other').reason == cmd.reason


def test_a_fault_while_idle_after_done_latches_nothing(arm, make_plan):
    """A late period or a failed read after DONE has nothing to stop: the state stays DONE."""
    e = ex.Executor(arm, ex.ExecutorParams(auto_start=True))
    plan = make_plan()
    e.offer_plan(plan)
    cmds = run(e, plan.positions[0], until=lambda c: c.state == ex.DONE)
    now, last = cmds[-1][0], cmds[-1][1]
    assert last.state == ex.DONE and not e.busy
    e.abort('watchdog: control loop stalled for 180 ms')        # the supervisor, idle
    cmd = e.step(now + 0.3, last.goal, bus_fault='servo 2: There is no status packet!')
    assert cmd.state == ex.DONE and not cmd.fault and np.allclose(cmd.goal, last.goal)
    assert e.step(now + 0.305, last.goal).state == ex.DONE
    # a start that is requested while the bus fails is refused with the reason
    e.offer_plan(make_plan(stamp=(2, 0), start=last.goal))
    assert e.request_start()[0] and e.busy
    cmd = e.step(now + 0.31, None, bus_fault='servo 2: There is no status packet!')
    assert cmd.state == ex.ABORTED and 'servo 2' in cmd.reason


def test_measured_outside_limits_refuses_to_start(arm, make_plan):
    e = ex.Executor(arm, ex.ExecutorParams(auto_start=True))
    e.offer_plan(make_plan())
    cmd = e.step(0.0, np.array([0.0, 2.6, -1.0]))
    assert cmd.state == ex.ABORTED and 'outside its joint limits' in cmd.reason
    assert cmd.torque is None


def test_torch_not_ready_refuses_to_start(arm, make_plan):
    e = ex.Executor(arm, ex.ExecutorParams(auto_start=True), torch_ready=lambda: 'gas closing')
    plan = make_plan()
    e.offer_plan(plan)
    cmd = e.step(0.0, plan.positions[0])
    assert cmd.state == ex.ABORTED and 'torch not ready: gas closing' in cmd.reason


# --- the control loop on the software bus: every fault ends with the arc off ------------------

class Rig:
    """servo_bus_sim + ServoBus + torch (sim relay) + executor + ControlLoop."""

    def __init__(self, bus_sim, arm, **params):
        self.sim, self.arm = bus_sim, arm
        self.bus = ServoBus(joint_servos(arm), bus_sim.port, latency_timer_ms=16.0, retries=1)
        assert self.bus.open().ok
        assert self.bus.configure(arm.max_velocities * 1.25, arm.max_accelerations * 4).ok
        self.backend = torch.SimRelayBackend()
        self.torch = torch.Torch(self.backend, 0.1, 0.1)
        self.torch.set_points(0.1, 20.0)
        self.executor = ex.Executor(arm, ex.ExecutorParams(auto_start=True, **params))
        self.logs = []
        self.loop = ControlLoop(self.bus, self.torch, self.executor, 200.0,
                                log=lambda lvl, text: self.logs.append((lvl, text)))

    def wait(self, predicate, timeout=20.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if predicate():
                return True
            time.sleep(0.005)
        return predicate()

    def weld_until_arc(self, make_plan):
        reading = self.bus.read_state()
        plan = make_plan(duration=8.0, start=reading.positions)
        assert self.executor.offer_plan(plan)[0]
        self.loop.start()
        assert self.wait(lambda: self.torch.snapshot().arc_on), self.logs
        assert all(s['torque_enable'] == 1
                   for s in self.sim.control(op='state')['servos'].values())

    def arc_off_after(self, t_fault):
        assert self.wait(lambda: not self.torch.snapshot().arc_on)
        off = self.torch.snapshot().arc_off_at
        assert off >= t_fault
        return off - t_fault

    def close(self):
        self.loop.stop()
        self.bus.close()


@pytest.fixture
def rig(bus_sim, arm):
    r = Rig(bus_sim, arm)
    yield r
    r.close()


def test_startup_torque_and_arc_off_until_commanded(rig):
    rig.loop.start()
    time.sleep(0.3)
    assert all(s['torque_enable'] == 0 for s in rig.sim.control(op='state')['servos'].values())
    assert rig.backend.relays == {1: False, 2: False}
    snap = rig.loop.snapshot()
    assert snap.reading.ok and snap.command.state == ex.IDLE and not snap.torque_on


@pytest.mark.parametrize('fault, dxl_id, words', [('no_reply', 2, 'status packet'),
                                                  ('bad_crc', 2, 'Incorrect status packet'),
                                                  ('overload', 2, 'hardware error overload'),
                                                  ('jam', 1, 'following error')])
def test_servo_faults_turn_the_arc_off_then_hold(rig, make_plan, fault, dxl_id, words):
    rig.weld_until_arc(make_plan)
    t_fault = rig.sim.control(op='fault', id=dxl_id, fault=fault)['t']
    latency = rig.arc_off_after(t_fault)
    assert rig.wait(lambda: rig.executor.state == ex.ABORTED)
    assert words in rig.executor.reason, rig.executor.reason
    assert rig.torch.snapshot().state == torch.FAULT
    # arc first: the trigger opened before the abort was logged and before any hold write
    assert any(lvl == 'error' and 'arc off' in text for lvl, text in rig.logs)
    print(f'{fault}: fault -> arc off {latency * 1000:.1f} ms')
    # hold: torque stays on and the goals stop changing on the servos that still listen
    a = rig.sim.control(op='state')['servos']
    time.sleep(0.2)
    b = rig.sim.control(op='state')['servos']
    assert a['3']['goal_position'] == b['3']['goal_position'] and b['3']['torque_enable'] == 1


def test_without_hold_on_fault_torque_goes_off_after_the_arc(bus_sim, arm, make_plan):
    rig = Rig(bus_sim, arm, hold_on_fault=False)
    try:
        rig.weld_until_arc(make_plan)
        t_fault = bus_sim.control(op='fault', id=3, fault='no_reply')['t']
        rig.arc_off_after(t_fault)
        assert rig.wait(lambda: not rig.loop.torque_on)
        servos = bus_sim.control(op='state')['servos']
        assert servos['1']['torque_enable'] == 0 and servos['2']['torque_enable'] == 0
    finally:
        rig.close()


def test_a_torch_fault_mid_weld_aborts_the_plan(rig, make_plan):
    rig.weld_until_arc(make_plan)

    def unplugged(relay, on):
        raise torch.TorchError('relay board unplugged')
    rig.backend.set = unplugged
    rig.torch.update(time.monotonic(), True, False)      # the next switch fails
    assert rig.wait(lambda: rig.executor.state == ex.ABORTED)
    assert 'torch fault' in rig.executor.reason and 'unplugged' in rig.executor.reason


def test_estop_from_another_thread_is_arc_off_at_once(rig, make_plan):
    rig.weld_until_arc(make_plan)
    t0 = time.monotonic()
    threading.Thread(target=rig.loop.estop, args=(True,)).start()
    latency = rig.arc_off_after(t0)
    assert rig.wait(lambda: rig.loop.snapshot().command.state == ex.ESTOP)
    goal = rig.sim.control(op='state')['servos']['1']['goal_position']
    time.sleep(0.2)
    assert rig.sim.control(op='state')['servos']['1']['goal_position'] == goal
    print(f'e-stop -> arc off {latency * 1000:.2f} ms')
    rig.loop.estop(False)
    assert rig.wait(lambda: rig.loop.snapshot().command.state == ex.IDLE)


def test_a_silent_bus_short_of_the_watchdog_holds_then_the_weld_goes_on(
        bus_sim, arm, make_plan):
    """No servo answers for 120 ms (what a busy host does to a serial port's bytes): the loop
    holds, says so, and goes on welding; watchdog_timeout 0.3 s here."""
    rig = Rig(bus_sim, arm, watchdog_timeout=0.3)
    try:
        rig.weld_until_arc(make_plan)
        assert rig.sim.control(op='stall', s=0.12)['ok']
        assert rig.wait(lambda: rig.loop.longest_silence > 0, 5.0), rig.logs
        assert rig.executor.state == ex.EXECUTING and rig.torch.snapshot().arc_on, rig.logs
        assert rig.loop.silent_periods >= 2 and 0.1 <= rig.loop.longest_silence <= 0.3
        assert any(lvl == 'warn' and 'the bus was silent for' in text for lvl, text in rig.logs)
        assert rig.wait(lambda: rig.loop.snapshot().reading.ok)
    finally:
        rig.close()


def test_a_silent_bus_past_the_watchdog_is_a_fault_arc_off(bus_sim, arm, make_plan):
    rig = Rig(bus_sim, arm, watchdog_timeout=0.3)
    try:
        rig.weld_until_arc(make_plan)
        t_fault = rig.sim.control(op='stall', s=2.0)['t']
        latency = rig.arc_off_after(t_fault)
        assert rig.wait(lambda: rig.executor.state == ex.ABORTED)
        assert 'no servo answered for' in rig.executor.reason, rig.executor.reason
        assert 0.25 <= latency <= 1.0, latency     # the limit, plus at most a read or two
        print(f'silent bus -> arc off {latency * 1000:.0f} ms (limit 300 ms)')
    finally:
        rig.close()


def test_a_stalled_loop_is_caught_by_the_supervisor(rig, make_plan):
    rig.weld_until_arc(make_plan)
    stall = threading.Event()
    real_read = rig.bus.read_state

    def hanging_read():                 # the bus call never returns (driver bug, kernel hang)
        stall.wait(2.0)
        return real_read()
    rig.bus.read_state = hanging_read
    t0 = time.monotonic()
    assert rig.wait(lambda: rig.loop.supervise() != '', timeout=5.0)
    latency = rig.arc_off_after(t0)
    assert 'watchdog' in rig.torch.snapshot().fault
    stall.set()
    assert rig.wait(lambda: rig.executor.state == ex.ABORTED)
    assert 'watchdog' in rig.executor.reason
    print(f'loop stall -> arc off {latency * 1000:.1f} ms')


def test_stop_turns_the_arc_off_first_then_torque(rig, make_plan):
    rig.weld_until_arc(make_plan)
    n = len(rig.backend.events)
    rig.loop.stop()
    assert rig.backend.events[n][1:] == (1, False)
    assert all(s['torque_enable'] == 0 for s in rig.sim.control(op='state')['servos'].values())
