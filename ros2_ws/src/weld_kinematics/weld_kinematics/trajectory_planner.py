"""The constant-speed weld trajectory planner: a joint path along the seam in, a timed weld out.

Pure numpy (no rclpy): the node ``trajectory_planner_node`` only converts messages and calls
``plan_weld``. The plan, on one uniform time grid of ``sample_period``:

    home --joint quintic--> above the seam start --straight line down--> seam start
    arc-start dwell (arc on, torch still)
    weld: constant torch travel speed along the seam (cubic-smoothstep speed ramps at both ends)
    crater-fill dwell (arc on, torch still at the seam end)
    --straight line up--> above the seam end --joint quintic--> home (arc off)

The seam is the polyline through FK(q) of the joint path's points (the torch goes where the
joints put it, whatever the upstream target was). Each weld sample is the closed-form IK, on
the joint path's own elbow branch, of the point at arc length s(t) on that polyline, so the tool
stays on the seam between path points and its speed, measured by FK, is the travel speed.

Velocities and accelerations are the central differences of the sampled positions, which is
what the driver sees when it interpolates between the points. The free motions get durations
from the joint limits; the weld speed is lowered when it would exceed them (and refused below
``min_travel_speed``).
"""

from __future__ import annotations

import dataclasses
import math
from typing import Callable

import numpy as np
from weld_msgs.set_points import VOLTAGE_RANGE, WIRE_FEED_SPEED_RANGE, set_point_problem
from weld_node.parameters import ParameterSpec, double

from weld_geometry.arm_model import ArmModel
from weld_geometry.forward_kinematics import elbow_height, forward_position, within_limits
from weld_kinematics.errors import JointPathError, PlannerConfigError, PlanningError
from weld_kinematics.kinematics import inverse_position

#: Free motions (approach, descent, lift, return) use this fraction of each joint's velocity and
#: acceleration limit, so that sampling and rounding never push them over the limit.
FREE_MOTION_LIMIT_FRACTION = 0.9
#: The weld speed is lowered to this fraction of the largest speed that the check found feasible.
WELD_LIMIT_FRACTION = 0.98
#: Shortest free-motion segment [s].
MIN_MOVE_DURATION = 0.2
#: Neighbouring path points whose tool positions are closer than this [m] are one point.
DUPLICATE_POINT_DISTANCE = 1e-9
#: Shortest seam that is planned [m].
MIN_SEAM_LENGTH = 1e-4
#: Peak of |ds/du| and |d2s/du2| of the quintic 10u^3 - 15u^4 + 6u^5 on [0, 1].
QUINTIC_PEAK_VELOCITY = 1.875
QUINTIC_PEAK_ACCELERATION = 10.0 / math.sqrt(3.0)


#: Every planner setting, as entries of the trajectory_planner node's parameter table
#: (weld_kinematics.node_parameters): PlannerConfig's defaults and checks, the node's ROS
#: parameters, its --help and config/trajectory_planner.yaml all come from (or are tested
#: against) these.
PARAMETERS: dict[str, ParameterSpec] = {spec.name: spec for spec in (
    double('travel_speed', 0.008, 'm/s', 0.0005, 0.2,
           'torch travel speed along the seam; a JointPath.travel_speed > 0 overrides it'),
    double('min_travel_speed', 0.001, 'm/s', 0.0001, 0.2,
           'refuse the path when the joint limits allow only a slower travel speed than this'),
    double('sample_period', 0.01, 's', 0.001, 0.1, 'time between trajectory points'),
    double('arc_start_dwell', 0.5, 's', 0.0, 10.0,
           'arc on, torch still at the seam start, before it travels'),
    double('crater_fill_dwell', 0.5, 's', 0.0, 10.0,
           'arc on, torch still at the seam end, to fill the crater'),
    double('approach_height', 0.03, 'm', 0.005, 0.2,
           'height above the seam start from which the torch descends straight down'),
    double('retract_height', 0.03, 'm', 0.005, 0.2,
           'height the torch lifts straight up from the seam end'),
    double('max_joint_step', 0.05, 'rad', 0.001, 1.0,
           'largest joint change between neighbouring path points; more is refused as an '
           'elbow branch flip or an IK failure'),
    double('linear_speed', 0.03, 'm/s', 0.001, 0.5,
           'peak tool speed of the straight descent and lift (lowered when a joint limit '
           'needs it)'),
    double('speed_ramp_time', 0.1, 's', 0.0, 2.0,
           'time the torch takes to reach the travel speed at the weld start (and to stop at '
           'the end); smoothstep speed, so the acceleration is continuous'),
    double('wire_feed_speed', 0.08, 'm/s', *WIRE_FEED_SPEED_RANGE,
           'wire feed speed set-point during the weld (the driver accepts the same range)'),
    double('voltage', 18.0, 'V', *VOLTAGE_RANGE,
           'arc voltage set-point during the weld (the driver accepts the same range)'),
)}


@dataclasses.dataclass(frozen=True)
class PlannerConfig:
    """The planner settings (see PARAMETERS for units, ranges and meaning)."""

    travel_speed: float = PARAMETERS['travel_speed'].default
    min_travel_speed: float = PARAMETERS['min_travel_speed'].default
    sample_period: float = PARAMETERS['sample_period'].default
    arc_start_dwell: float = PARAMETERS['arc_start_dwell'].default
    crater_fill_dwell: float = PARAMETERS['crater_fill_dwell'].default
    approach_height: float = PARAMETERS['approach_height'].default
    retract_height: float = PARAMETERS['retract_height'].default
    max_joint_step: float = PARAMETERS['max_joint_step'].default
    linear_speed: float = PARAMETERS['linear_speed'].default
    speed_ramp_time: float = PARAMETERS['speed_ramp_time'].default
    wire_feed_speed: float = PARAMETERS['wire_feed_speed'].default
    voltage: float = PARAMETERS['voltage'].default

    def __post_init__(self):
        for name, spec in PARAMETERS.items():
            problem = spec.problem(getattr(self, name))
            if problem:
                raise PlannerConfigError(problem)

    def replace(self, **changes) -> 'PlannerConfig':
        """A copy with some settings changed (validated)."""
        return dataclasses.replace(self, **changes)


@dataclasses.dataclass(frozen=True)
class Segment:
    """One phase of the plan: name and its times [s] from the trajectory start."""

    name: str
    start_time: float
    end_time: float


@dataclasses.dataclass
class WeldPlan:
    """A time-parameterised weld, sampled every sample_period.

    time (M,) [s]; positions (M, 3) [rad]; velocities (M, 3) [rad/s]; accelerations (M, 3)
    [rad/s^2]; tool_path (M, 3) [m] = FK(positions) in base_link. Event times in [s] from the
    start; speeds in [m/s]; seam_length [m].
    """

    time: np.ndarray
    positions: np.ndarray
    velocities: np.ndarray
    accelerations: np.ndarray
    tool_path: np.ndarray
    segments: tuple[Segment, ...]
    arc_on_time: float
    weld_start_time: float
    weld_end_time: float
    arc_off_time: float
    travel_speed: float
    requested_travel_speed: float
    seam_length: float
    speed_ramp_time: float
    wire_feed_speed: float
    voltage: float
    note: str = ''

    @property
    def duration(self) -> float:
        """[s] time of the last point."""
        return float(self.time[-1])

    def segment(self, name: str) -> Segment:
        return next(s for s in self.segments if s.name == name)

    def tool_speed(self) -> tuple[np.ndarray, np.ndarray]:
        """(mid-times [s], |FK(q[k+1]) - FK(q[k])| / dt [m/s]) between neighbouring points."""
        step = np.linalg.norm(np.diff(self.tool_path, axis=0), axis=1)
        return 0.5 * (self.time[1:] + self.time[:-1]), step / np.diff(self.time)

    def speed_error(self) -> float:
        """Largest |measured / planned - 1| of the tool speed over the constant-speed weld [1].

        Measured by FK between neighbouring points whose interval lies between the end of the
        speed ramp-up and the start of the ramp-down.
        """
        t_mid, speed = self.tool_speed()
        dt = float(self.time[1] - self.time[0])
        lo = self.weld_start_time + self.speed_ramp_time + 0.5 * dt
        hi = self.weld_end_time - self.speed_ramp_time - 0.5 * dt
        inside = (t_mid >= lo) & (t_mid <= hi)
        if not np.any(inside):
            return float('nan')
        return float(np.max(np.abs(speed[inside] / self.travel_speed - 1.0)))


# --- input checks ------------------------------------------------------------------------------

def validate_joint_path(arm: ArmModel, q_path: np.ndarray, max_joint_step: float) -> np.ndarray:
    """Check a joint path and return it as an (N, 3) float array [rad].

    :raises JointPathError: fewer than 2 points, a non-finite angle, an angle outside the joint
        limits, a jump larger than max_joint_step [rad] between neighbours, the elbow below the
        plate, or points on both elbow branches; the text names the index and value
    """
    q = np.asarray(q_path, dtype=float)
    if q.ndim != 2 or q.shape[1] != 3:
        raise JointPathError(f'joint path has shape {q.shape}: expected (N, 3) angles [rad]')
    n = len(q)
    if n < 2:
        raise JointPathError(f'joint path has {n} point(s): at least 2 are needed', index=n)
    names = arm.joint_names
    bad = ~np.isfinite(q)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise JointPathError(f'point {i}: {names[j]} = {q[i, j]} rad is not a finite number',
                             index=int(i), value=float(q[i, j]))
    low, high = arm.lower_limits, arm.upper_limits
    out = (q < low - 1e-9) | (q > high + 1e-9)
    if out.any():
        i, j = np.argwhere(out)[0]
        raise JointPathError(f'point {i}: {names[j]} = {q[i, j]:.4f} rad is outside its limits '
                             f'[{low[j]}, {high[j]}] rad', index=int(i), value=float(q[i, j]))
    step = np.abs(np.diff(q, axis=0))
    jump = step > max_joint_step
    if jump.any():
        i, j = np.argwhere(jump)[0]
        raise JointPathError(
            f'points {i}->{i + 1}: {names[j]} jumps {step[i, j]:.4f} rad ({q[i, j]:.4f} -> '
            f'{q[i + 1, j]:.4f}), more than max_joint_step {max_joint_step} rad (an elbow '
            f'branch flip or an IK failure)', index=int(i + 1), value=float(q[i + 1, j]))
    elbow_z = elbow_height(arm, q)
    low_elbow = elbow_z <= arm.plate_surface_z
    if low_elbow.any():
        i = int(np.argmax(low_elbow))
        raise JointPathError(f'point {i}: elbow height {elbow_z[i]:.4f} m is not above the plate '
                             f'surface {arm.plate_surface_z} m', index=i, value=float(elbow_z[i]))
    up, down = q[:, 2] < 0.0, q[:, 2] > 0.0
    if up.any() and down.any():
        i = int(np.argmax(up != up[0]))
        raise JointPathError(f'point {i}: elbow = {q[i, 2]:.4f} rad changes the elbow branch '
                             f'of point 0 ({q[0, 2]:.4f} rad); the path crosses the stretched-arm '
                             f'singularity', index=i, value=float(q[i, 2]))
    return q


def path_branch(q: np.ndarray) -> str:
    """'up' when the path's elbow angles are <= 0 (as validate_joint_path ensures), else 'down'."""
    return 'down' if np.any(q[:, 2] > 0.0) else 'up'


# --- motion primitives -------------------------------------------------------------------------

def quintic(u: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Rest-to-rest quintic 10u^3 - 15u^4 + 6u^5 and its first two derivatives, u in [0, 1]."""
    u = np.clip(u, 0.0, 1.0)
    u2 = u * u
    return (u2 * u * (10.0 - 15.0 * u + 6.0 * u2), 30.0 * u2 * (1.0 - 2.0 * u + u2),
            60.0 * u * (1.0 - 3.0 * u + 2.0 * u2))


def joint_move_duration(arm: ArmModel, q0: np.ndarray, q1: np.ndarray) -> float:
    """[s] shortest quintic joint move q0 -> q1 within FREE_MOTION_LIMIT_FRACTION of the limits."""
    dq = np.abs(np.asarray(q1, dtype=float) - np.asarray(q0, dtype=float))
    vmax = FREE_MOTION_LIMIT_FRACTION * arm.max_velocities
    amax = FREE_MOTION_LIMIT_FRACTION * arm.max_accelerations
    t_vel = np.max(QUINTIC_PEAK_VELOCITY * dq / vmax)
    t_acc = np.max(np.sqrt(QUINTIC_PEAK_ACCELERATION * dq / amax))
    return float(max(t_vel, t_acc, MIN_MOVE_DURATION))


def line_move_duration(arm: ArmModel, p0: np.ndarray, p1: np.ndarray, branch: str,
                       peak_speed: float, samples: int = 41) -> float:
    """[s] shortest quintic straight-line move p0 -> p1 [m] within peak_speed and joint limits.

    The joints' path derivatives dq/ds and d2q/ds2 along the line (from IK at `samples`
    points) bound their velocity q' s' and acceleration q'' s'^2 + q' s'' for the quintic s(t).
    """
    p0, p1 = np.asarray(p0, dtype=float), np.asarray(p1, dtype=float)
    length = float(np.linalg.norm(p1 - p0))
    if length == 0.0:
        return MIN_MOVE_DURATION
    s = np.linspace(0.0, 1.0, samples)
    ik = _ik_or_raise(arm, p0 + s[:, None] * (p1 - p0), branch, 'straight move')
    dq_ds = np.gradient(ik, s * length, axis=0)
    d2q_ds2 = np.gradient(dq_ds, s * length, axis=0)
    vmax = FREE_MOTION_LIMIT_FRACTION * arm.max_velocities
    amax = FREE_MOTION_LIMIT_FRACTION * arm.max_accelerations
    d1 = np.max(np.abs(dq_ds), axis=0)
    d2 = np.max(np.abs(d2q_ds2), axis=0)
    t_speed = QUINTIC_PEAK_VELOCITY * length / peak_speed
    t_vel = np.max(QUINTIC_PEAK_VELOCITY * length * d1 / vmax)
    t_acc = np.max(np.sqrt((d2 * (QUINTIC_PEAK_VELOCITY * length) ** 2
                            + d1 * QUINTIC_PEAK_ACCELERATION * length) / amax))
    return float(max(t_speed, t_vel, t_acc, MIN_MOVE_DURATION))


def weld_arc_length(t: np.ndarray, length: float, speed: float, ramp: float) -> np.ndarray:
    """Arc length s(t) [m] along a seam of `length` [m] at `speed` [m/s] with speed ramps.

    The speed rises as speed * (3u^2 - 2u^3), u = t / ramp, over `ramp` [s], stays constant, and
    falls symmetrically; the weld lasts length / speed + ramp [s]. t [s] from the weld start.
    """
    total = length / speed + ramp
    t = np.clip(np.asarray(t, dtype=float), 0.0, total)
    if ramp <= 0.0:
        return speed * t
    u = np.clip(t / ramp, 0.0, 1.0)
    w = np.clip((total - t) / ramp, 0.0, 1.0)
    s = speed * (t - 0.5 * ramp)
    s = np.where(t < ramp, speed * ramp * (u ** 3 - 0.5 * u ** 4), s)
    return np.where(t > total - ramp, length - speed * ramp * (w ** 3 - 0.5 * w ** 4), s)


def _ik_or_raise(arm: ArmModel, p: np.ndarray, branch: str, what: str) -> np.ndarray:
    result = inverse_position(arm, p, elbow=branch)
    if not result.all_ok:
        raise PlanningError(f'{what}: {result.first_failure()}')
    return result.q


class _Seam:
    """The polyline through the tool positions of the joint path, by arc length."""

    def __init__(self, arm: ArmModel, q: np.ndarray):
        p = forward_position(arm, q)
        step = np.linalg.norm(np.diff(p, axis=0), axis=1)
        keep = np.concatenate([[True], step > DUPLICATE_POINT_DISTANCE])
        self.points = p[keep]
        self.q = q[keep]
        self.index = np.flatnonzero(keep)   # index in the joint path of each kept point
        self.cumulative = np.concatenate([[0.0], np.cumsum(step[keep[1:]])])
        self.length = float(self.cumulative[-1])

    def at(self, s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(points (K, 3) [m] at arc lengths s (K,) [m], index of the path point before each)."""
        s = np.clip(s, 0.0, self.length)
        i = np.clip(np.searchsorted(self.cumulative, s, side='right') - 1, 0,
                    len(self.points) - 2)
        seg = self.cumulative[i + 1] - self.cumulative[i]
        frac = (s - self.cumulative[i]) / seg
        return self.points[i] + frac[:, None] * (self.points[i + 1] - self.points[i]), i


# --- the plan ----------------------------------------------------------------------------------

Evaluator = Callable[[np.ndarray], np.ndarray]


def _joint_move(q0: np.ndarray, q1: np.ndarray, duration: float) -> Evaluator:
    return lambda t: q0 + quintic(t / duration)[0][:, None] * (q1 - q0)


def _line_move(arm: ArmModel, p0: np.ndarray, p1: np.ndarray, duration: float,
               branch: str, what: str) -> Evaluator:
    return lambda t: _ik_or_raise(arm, p0 + quintic(t / duration)[0][:, None] * (p1 - p0),
                                  branch, what)


def _hold(q: np.ndarray) -> Evaluator:
    return lambda t: np.broadcast_to(q, (len(t), 3))


def _weld_move(arm: ArmModel, seam: _Seam, speed: float, ramp: float,
               branch: str) -> Evaluator:
    def evaluate(t):
        p, _ = seam.at(weld_arc_length(t, seam.length, speed, ramp))
        return _ik_or_raise(arm, p, branch, 'weld')
    return evaluate


def _sample(pieces: list[tuple[Segment, Evaluator]], dt: float, end_q: np.ndarray
            ) -> tuple[np.ndarray, np.ndarray]:
    """Evaluate the pieces on the grid k * dt; the last point holds end_q."""
    end = pieces[-1][0].end_time
    count = int(math.ceil(end / dt - 1e-9)) + 1
    t = np.arange(count) * dt
    q = np.empty((count, 3))
    starts = np.array([seg.start_time for seg, _ in pieces])
    which = np.clip(np.searchsorted(starts, t, side='right') - 1, 0, len(pieces) - 1)
    for k, (seg, evaluate) in enumerate(pieces):
        sel = np.flatnonzero(which == k)
        if len(sel):
            q[sel] = evaluate(np.minimum(t[sel], seg.end_time) - seg.start_time)
    q[t >= end] = end_q
    return t, q


def _differentiate(q: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Central differences [rad/s], [rad/s^2]; zero at both ends (the arm rests at home)."""
    qd = np.zeros_like(q)
    qdd = np.zeros_like(q)
    qd[1:-1] = (q[2:] - q[:-2]) / (2.0 * dt)
    qdd[1:-1] = (q[2:] - 2.0 * q[1:-1] + q[:-2]) / (dt * dt)
    return qd, qdd


def _limit_ratio(arm: ArmModel, qd: np.ndarray, qdd: np.ndarray
                 ) -> tuple[float, float, tuple[int, int], tuple[int, int]]:
    """Largest |qd| / vmax and |qdd| / amax and the (sample, joint) where each is reached."""
    rv = np.abs(qd) / arm.max_velocities
    ra = np.abs(qdd) / arm.max_accelerations
    iv = np.unravel_index(np.argmax(rv), rv.shape)
    ia = np.unravel_index(np.argmax(ra), ra.shape)
    return float(rv[iv]), float(ra[ia]), (int(iv[0]), int(iv[1])), (int(ia[0]), int(ia[1]))


def plan_weld(arm: ArmModel, q_path: np.ndarray, config: PlannerConfig | None = None,
              travel_speed: float = 0.0) -> WeldPlan:
    """Turn a joint path along the seam into a timed weld (see the module docstring).

    :param arm: the arm (limits, home pose, plate height)
    :param q_path: (N, 3) joint angles [rad] of the seam points, weld start to weld end, on one
        elbow branch, about 1 mm apart
    :param config: the settings; None for the defaults
    :param travel_speed: [m/s] > 0 overrides config.travel_speed
    :return: the plan; its travel_speed is below the request (and note says why) when a joint
        velocity or acceleration limit needed it
    :raises JointPathError: the path itself is bad (index and value in the text)
    :raises PlanningError: the plan is impossible (unreachable approach, speed below minimum)
        or its welding set-points are outside what the driver accepts (weld_msgs.set_points)
    """
    config = config or PlannerConfig()
    # The driver's own rule, so that no published plan is one the driver refuses.
    problem = set_point_problem(config.wire_feed_speed, config.voltage)
    if problem:
        raise PlanningError(problem)
    if not math.isfinite(travel_speed) or travel_speed < 0.0:
        raise PlanningError(f'travel_speed = {travel_speed!r} m/s: expected >= 0 (0 = default)')
    requested = travel_speed if travel_speed > 0.0 else config.travel_speed
    if requested < config.min_travel_speed:
        raise PlanningError(f'requested travel speed {requested:.5f} m/s is below '
                            f'min_travel_speed {config.min_travel_speed} m/s')
    q = validate_joint_path(arm, q_path, config.max_joint_step)
    branch = path_branch(q)
    seam = _Seam(arm, q)
    if seam.length < MIN_SEAM_LENGTH:
        raise JointPathError(f'seam length {seam.length:.6f} m (tool positions of the joint '
                             f'path) is shorter than {MIN_SEAM_LENGTH} m', index=len(q) - 1,
                             value=seam.length)
    dt = config.sample_period
    up = np.array([0.0, 0.0, 1.0])
    p_start, p_end = seam.points[0], seam.points[-1]
    p_above = p_start + config.approach_height * up
    p_lift = p_end + config.retract_height * up
    q_above = _ik_or_raise(arm, p_above[None], branch, 'approach point above the seam start')[0]
    q_lift = _ik_or_raise(arm, p_lift[None], branch, 'retract point above the seam end')[0]
    q_start, q_end = seam.q[0], seam.q[-1]
    home = arm.home_position

    t_approach = joint_move_duration(arm, home, q_above)
    t_descend = line_move_duration(arm, p_above, p_start, branch, config.linear_speed)
    t_lift = line_move_duration(arm, p_end, p_lift, branch, config.linear_speed)
    t_return = joint_move_duration(arm, q_lift, home)

    speed, note = requested, ''
    for _ in range(8):
        ramp = min(config.speed_ramp_time, seam.length / speed)
        t_weld = seam.length / speed + ramp
        durations = [('approach', t_approach, _joint_move(home, q_above, t_approach)),
                     ('descend', t_descend,
                      _line_move(arm, p_above, p_start, t_descend, branch, 'descent')),
                     ('arc_start_dwell', config.arc_start_dwell, _hold(q_start)),
                     ('weld', t_weld, _weld_move(arm, seam, speed, ramp, branch)),
                     ('crater_fill_dwell', config.crater_fill_dwell, _hold(q_end)),
                     ('retract', t_lift, _line_move(arm, p_end, p_lift, t_lift, branch, 'lift')),
                     ('return', t_return, _joint_move(q_lift, home, t_return))]
        pieces, clock = [], 0.0
        for name, duration, evaluate in durations:
            pieces.append((Segment(name, clock, clock + duration), evaluate))
            clock += duration
        t, q_all = _sample(pieces, dt, home)
        qd, qdd = _differentiate(q_all, dt)
        weld = pieces[3][0]
        # The weld's own samples and one either side, whose differences reach into the weld.
        in_weld = np.flatnonzero((t >= weld.start_time - dt) & (t <= weld.end_time + dt))
        rv, ra, iv, ia = _limit_ratio(arm, qd[in_weld], qdd[in_weld])
        worst = max(rv, ra)
        if worst <= 1.0:
            break
        # Joint speeds scale with the travel speed; accelerations at least with its square
        # root (ramps and corners: linearly; curvature: quadratically), so this converges.
        scale = min(1.0 / rv if rv > 0 else math.inf, 1.0 / math.sqrt(ra) if ra > 0 else math.inf)
        new_speed = speed * WELD_LIMIT_FRACTION * min(scale, 1.0)
        (k, j), kind, limit = (iv, 'velocity', f'{arm.max_velocities[iv[1]]} rad/s') \
            if rv >= ra else (ia, 'acceleration', f'{arm.max_accelerations[ia[1]]} rad/s^2')
        t_k = t[in_weld[k]:in_weld[k] + 1] - weld.start_time
        p_k, i_k = seam.at(weld_arc_length(t_k, seam.length, speed, ramp))
        cause = (f'{arm.joints[j].name} {kind} limit {limit} near seam point '
                 f'{int(seam.index[i_k[0]])} ({p_k[0, 0]:.4f}, {p_k[0, 1]:.4f}, '
                 f'{p_k[0, 2]:.4f}) m')
        if kind == 'acceleration' and (t_k[0] < ramp or t_k[0] > t_weld - ramp):
            cause += ', in the speed ramp (a longer speed_ramp_time allows more)'
        if new_speed < config.min_travel_speed:
            raise PlanningError(f'travel speed {requested:.5f} m/s needs more than the '
                                f'{cause}; the feasible {new_speed:.5f} m/s is below '
                                f'min_travel_speed {config.min_travel_speed} m/s')
        note = (f'travel speed lowered from {requested:.5f} to {new_speed:.5f} m/s: '
                f'{cause}')
        speed = new_speed
    else:
        raise PlanningError(f'no feasible travel speed found below {requested:.5f} m/s '
                            f'(last tried {speed:.5f} m/s)')

    rv, ra, iv, ia = _limit_ratio(arm, qd, qdd)
    if rv > 1.0 + 1e-9 or ra > 1.0 + 1e-9:
        (k, j) = iv if rv > ra else ia
        raise PlanningError(f'internal: the plan exceeds {arm.joints[j].name} limits at '
                            f't = {t[k]:.3f} s (|v| {rv:.3f}, |a| {ra:.3f} of the limit)')
    if not np.all(within_limits(arm, q_all)):
        k = int(np.argmin(within_limits(arm, q_all)))
        raise PlanningError(f'the plan leaves the joint limits at t = {t[k]:.3f} s: '
                            f'q = {np.round(q_all[k], 4).tolist()} rad')
    tool = forward_position(arm, q_all)
    free = np.flatnonzero((t < pieces[1][0].start_time) | (t > pieces[5][0].end_time))
    low = tool[free, 2] < arm.torch_z - 1e-9
    if low.any():
        k = int(free[np.argmax(low)])
        raise PlanningError(f'free motion at t = {t[k]:.3f} s brings the torch to z = '
                            f'{tool[k, 2]:.4f} m, below the welding height {arm.torch_z} m')
    segments = tuple(seg for seg, _ in pieces)
    weld = segments[3]
    return WeldPlan(
        time=t, positions=q_all, velocities=qd, accelerations=qdd, tool_path=tool,
        segments=segments,
        arc_on_time=segments[2].start_time, weld_start_time=weld.start_time,
        weld_end_time=weld.end_time, arc_off_time=segments[4].end_time,
        travel_speed=speed, requested_travel_speed=requested, seam_length=seam.length,
        speed_ramp_time=min(config.speed_ramp_time, seam.length / speed),
        wire_feed_speed=config.wire_feed_speed, voltage=config.voltage, note=note)
