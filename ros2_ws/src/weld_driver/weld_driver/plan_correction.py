"""Correcting the running weld plan by the seam measured during the weld. Pure (no rclpy).

The seam detector measures the seam ahead of the torch in every camera frame during the weld
(/weld/seam_tracked). From the plan, the arm model and the newest measured seam this module
computes what the bus process adds to the plan's set points: a joint offset profile
(``CorrectionProfile``) over the part of the plan not yet executed, or an end-the-weld
decision, or a refusal, each with its reason (``Decision``).

- Lateral offset only: at each plan sample the signed distance (left of the travel direction
  +) from the planned tool point to the measured seam, in the plate plane. The travel speed
  and the tool height stay those of the plan.
- Where the seam was not measured: ahead of the last measured point the last value holds;
  between the torch and the first measured point (the torch hides it) the measured seam is
  extended backwards along the line fitted to its first ``EXTRAPOLATION_LENGTH`` (as far as
  that length), and beyond that the target blends linearly from the offset applied now.
- The offset applied is a rate- and acceleration-limited follower of that target, run forward
  from the offset and rate applied at the hand-over, so the command never steps and its rate
  never jumps (``follow``). After weld_end_time it follows the offset at the seam end until
  arc_off_time, then returns to zero (rate- and acceleration-limited) during the retract.
- Joint offsets: dq_k = y_k J(q_k)^-1 [n_k, 0], with J the numeric 3x3 position Jacobian of
  weld_geometry's forward kinematics at the plan sample and n_k the lateral unit vector, then
  one Newton step on FK (``joint_offsets``): the tool moves sideways in the plate plane by
  y_k, not up or down and not along the seam (first order alone leaves ~2 um per mm of
  offset). dq_k depends on y_k and k only, so equal lateral offsets give equal joint offsets.
- Limits (``TrackingLimits``): a target offset beyond max_lateral_offset, or no found seam for
  more than max_lost_distance of weld travel, ends the weld (the bus process turns the arc off
  first, then holds).
- Continuity (``continuity_problem``): the bus process takes a new profile only when its
  offset and rate at the plan time now equal those of the profile it runs (within a quarter of
  a servo tick, and a quarter tick per 0.1 s).

Units: m, m/s, m/s^2 for lateral offsets; rad, rad/s for joint offsets; s of plan time (from
the trajectory start) unless named otherwise.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from weld_geometry.arm_model import ArmModel
from weld_geometry.forward_kinematics import forward_position

from weld_driver.errors import DriverError

#: The bus process takes a new profile only when |dq_new - dq_old| at the plan time now is
#: within this many servo ticks ...
CONTINUITY_POSITION_TICKS = 0.25
#: ... and |d(dq_new)/dt - d(dq_old)/dt| within this many ticks per second (a quarter tick per
#: 0.1 s): legitimate profiles agree exactly up to their hand-over (see compute_correction).
CONTINUITY_RATE_TICKS_PER_S = 2.5
#: [s] the hand-over lies this far after the plan time the node estimates for now: the pipe
#: and the wait for the next control period fit in it; a later take-over is still continuous
#: to far less than the tolerances above (the follower changes rate by at most accel x delay).
HANDOVER_LEAD = 0.02
#: [s] the profile starts this long before the estimated plan time now (the plan time the bus
#: process sees when it takes it must lie inside the profile).
PROFILE_HISTORY = 0.1
#: [m] the measured seam is extended backwards (towards the torch) along the line fitted to
#: this much of its first part, and at most this far.
EXTRAPOLATION_LENGTH = 0.02
#: [m] the target offset is smoothed along the seam with a box of this length (detector noise
#: would otherwise ask for accelerations the limits do not allow).
SMOOTHING_LENGTH = 0.002
#: [m] spacing of the coarse plan path that measured points are projected onto.
COARSE_SPACING = 0.0005
#: [m] shortest measured seam (along the plan) that a correction is made from.
MIN_MEASURED_LENGTH = 0.001
#: [m] shortest weld (tool travel) that can be tracked.
MIN_WELD_LENGTH = 0.002
#: [rad/m] joint offset per metre of lateral offset above which the plan is too close to a
#: singularity to be corrected.
MAX_JOINT_GAIN = 100.0
#: Points in TrackingCorrection.tool_path (coarse corrected remaining tool path).
TOOL_PATH_POINTS = 60

#: Decision kinds.
CORRECT, END_WELD, REFUSE, SKIP = 'correct', 'end_weld', 'refuse', 'skip'


class TrackingError(DriverError):
    """A plan cannot be tracked (too short, near a singularity) or a limit is invalid."""


@dataclasses.dataclass(frozen=True)
class TrackingLimits:
    """The tracking limits of the driver's parameter table.

    max_lateral_offset [m]: a measured offset beyond it ends the weld; max_correction_rate
    [m/s] and max_correction_accel [m/s^2]: of the applied lateral offset, along plan time;
    max_lost_distance [m]: of weld travel without a found seam before the weld ends.
    """

    max_lateral_offset: float = 0.005
    max_correction_rate: float = 0.002
    max_correction_accel: float = 0.01
    max_lost_distance: float = 0.02

    def __post_init__(self):
        for f in dataclasses.fields(self):
            value = getattr(self, f.name)
            if not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise TrackingError(f'{f.name} = {value!r}: must be a finite number > 0')


@dataclasses.dataclass
class CorrectionProfile:
    """Joint offsets the bus process adds to the plan's set points (picklable, small).

    plan_stamp: the WeldTrajectory stamp it corrects; seq: the node's number of it; times (K,)
    [s] plan time, increasing; offsets (K, 3) [rad] in the arm's joint order, linearly
    interpolated in between and held beyond both ends; handover_time [s]: from here on it
    differs from the profile it replaces.
    """

    plan_stamp: tuple[int, int]
    seq: int
    times: np.ndarray
    offsets: np.ndarray
    handover_time: float

    def problem(self) -> str:
        """'' when the arrays are usable, else what is wrong with them."""
        t, dq = np.asarray(self.times), np.asarray(self.offsets)
        if t.ndim != 1 or len(t) < 1 or dq.shape != (len(t), 3):
            return f'profile times {t.shape} and offsets {dq.shape}: expected (K,) and (K, 3)'
        if not (np.all(np.isfinite(t)) and np.all(np.isfinite(dq))):
            return 'profile has non-finite times or offsets'
        if len(t) > 1 and np.any(np.diff(t) <= 0):
            return 'profile times do not increase'
        return ''

    def at(self, t: float) -> np.ndarray:
        """(3,) [rad] offset at plan time t (interpolation only: cheap in the 200 Hz loop)."""
        times = self.times
        n = len(times)
        if t <= times[0] or n == 1:
            return self.offsets[0]
        if t >= times[-1]:
            return self.offsets[-1]
        i = int(np.searchsorted(times, t)) - 1
        u = (t - times[i]) / (times[i + 1] - times[i])
        return self.offsets[i] + u * (self.offsets[i + 1] - self.offsets[i])

    def rate(self, t: float) -> np.ndarray:
        """(3,) [rad/s] slope of the offset at plan time t (0 where it is held)."""
        times = self.times
        if len(times) == 1 or t < times[0] or t >= times[-1]:
            return np.zeros(3)
        i = int(np.clip(np.searchsorted(times, t, side='right') - 1, 0, len(times) - 2))
        return (self.offsets[i + 1] - self.offsets[i]) / (times[i + 1] - times[i])


def continuity_problem(old: CorrectionProfile | None, new: CorrectionProfile, t: float,
                       rad_per_tick: float) -> str:
    """'' when new may replace old at plan time t [s] without a jump, else why not.

    No old profile means zero offset. Checked: offset within CONTINUITY_POSITION_TICKS and
    rate within CONTINUITY_RATE_TICKS_PER_S of the old one, on every joint.
    """
    q_old = old.at(t) if old is not None else np.zeros(3)
    r_old = old.rate(t) if old is not None else np.zeros(3)
    dq = np.abs(new.at(t) - q_old)
    dr = np.abs(new.rate(t) - r_old)
    pos_tol = CONTINUITY_POSITION_TICKS * rad_per_tick
    rate_tol = CONTINUITY_RATE_TICKS_PER_S * rad_per_tick
    if np.any(dq > pos_tol):
        j = int(np.argmax(dq))
        return (f'discontinuous at plan time {t:.3f} s: joint {j} offset jumps by '
                f'{dq[j] * 1000:.3f} mrad (tolerance {pos_tol * 1000:.3f} mrad = '
                f'{CONTINUITY_POSITION_TICKS} tick)')
    if np.any(dr > rate_tol):
        j = int(np.argmax(dr))
        return (f'discontinuous at plan time {t:.3f} s: joint {j} offset rate jumps by '
                f'{dr[j] * 1000:.3f} mrad/s (tolerance {rate_tol * 1000:.3f} mrad/s)')
    return ''


def position_jacobians(arm: ArmModel, q: np.ndarray, step: float = 1e-6) -> np.ndarray:
    """(N, 3, 3) numeric position Jacobians d FK / dq [m/rad] at q (N, 3) [rad] (central
    differences of weld_geometry's forward_position)."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    jac = np.empty((len(q), 3, 3))
    for j in range(3):
        dq = np.zeros(3)
        dq[j] = step
        jac[:, :, j] = (forward_position(arm, q + dq) - forward_position(arm, q - dq)) / (
            2.0 * step)
    return jac


class PlanGeometry:
    """What corrections of one plan need, computed once per plan (FK and Jacobians).

    :param plan: the executing plan (plan_executor.Plan: times, positions, weld and arc times)
    :param arm: the arm model
    :raises TrackingError: the weld is too short or the plan passes near a singularity
    """

    def __init__(self, plan, arm: ArmModel):
        self.plan, self.arm = plan, arm
        t = np.asarray(plan.times, dtype=float)
        self.times = t
        self.tool = forward_position(arm, plan.positions)          # (N, 3) [m]
        weld = (t >= plan.weld_start_time) & (t <= plan.weld_end_time)
        idx = np.flatnonzero(weld)
        if len(idx) < 2:
            raise TrackingError(f'the weld phase {plan.weld_start_time:.3f}..'
                                f'{plan.weld_end_time:.3f} s holds {len(idx)} plan samples: '
                                'too few to track')
        xy = self.tool[idx, :2]
        s_weld = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(xy, axis=0), axis=1))])
        self.length = float(s_weld[-1])                             # [m] weld travel
        if self.length < MIN_WELD_LENGTH:
            raise TrackingError(f'the weld travels {self.length * 1000:.2f} mm: too short to '
                                f'track (at least {MIN_WELD_LENGTH * 1000:.1f} mm)')
        # travel s(t) [m] of every sample: 0 before the weld, the weld length after it
        self.travel = np.interp(t, t[idx], s_weld)
        # the coarse weld path, uniform in s, without repeated points (the speed ramps)
        count = max(2, int(math.ceil(self.length / COARSE_SPACING)) + 1)
        self.coarse_s = np.linspace(0.0, self.length, count)
        keep = np.concatenate([[True], np.diff(s_weld) > 1e-12])
        self.coarse = np.stack([np.interp(self.coarse_s, s_weld[keep], xy[keep, 0]),
                                np.interp(self.coarse_s, s_weld[keep], xy[keep, 1])], axis=1)
        tangent = np.gradient(self.coarse, axis=0)
        tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-300)
        self.coarse_normal = np.stack([-tangent[:, 1], tangent[:, 0]], axis=1)
        u = np.stack([np.interp(self.travel, self.coarse_s, tangent[:, 0]),
                      np.interp(self.travel, self.coarse_s, tangent[:, 1])], axis=1)
        u /= np.maximum(np.linalg.norm(u, axis=1, keepdims=True), 1e-300)
        self.normal = np.stack([-u[:, 1], u[:, 0]], axis=1)         # (N, 2) left of travel
        lateral = np.concatenate([self.normal, np.zeros((len(t), 1))], axis=1)
        jac = position_jacobians(arm, plan.positions)
        with np.errstate(all='ignore'):
            try:
                gain = np.linalg.solve(jac, lateral[..., None])[..., 0]
            except np.linalg.LinAlgError:
                gain = np.full((len(t), 3), np.nan)
        bad = ~np.all(np.isfinite(gain), axis=1) | (np.max(np.abs(gain), axis=1)
                                                    > MAX_JOINT_GAIN)
        if np.any(bad):
            k = int(np.argmax(bad))
            raise TrackingError(f'plan sample {k} (t = {t[k]:.3f} s, q = '
                                f'{np.round(plan.positions[k], 4).tolist()} rad) is too close '
                                'to a singularity for lateral corrections')
        self.gain = gain                   # (N, 3) [rad/m]: dq per metre of lateral offset
        self.jacobian_inverse = np.linalg.inv(jac)                  # (N, 3, 3)
        self.weld_index = idx

    def joint_offsets(self, idx: np.ndarray, y: np.ndarray) -> np.ndarray:
        """(K, 3) [rad] joint offsets that move the tool at plan samples idx (K,) sideways by
        y (K,) [m]: the first-order step, then one Newton step on FK (vectorised)."""
        q = self.plan.positions[idx]
        dq = y[:, None] * self.gain[idx]
        want = np.concatenate([y[:, None] * self.normal[idx], np.zeros((len(idx), 1))], axis=1)
        residual = want - (forward_position(self.arm, q + dq) - self.tool[idx])
        return dq + np.einsum('kij,kj->ki', self.jacobian_inverse[idx], residual)

    def travel_at(self, t: float) -> float:
        """[m] weld travel of the plan at plan time t (0 before the weld, length after)."""
        return float(np.interp(t, self.times, self.travel))

    def measure(self, seam_xy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Along-track s [m] and lateral offset l [m] (left +) of measured seam points (M, 2)
        relative to the plan's weld path; points beyond either end of the weld are dropped;
        sorted by s, one point per s."""
        # nearest coarse vertex (one small matrix product), then the better of its two
        # segments: exact for points within the path's radius of curvature of it
        c = self.coarse
        d2 = (np.einsum('ij,ij->i', seam_xy, seam_xy)[:, None] - 2.0 * seam_xy @ c.T
              + np.einsum('ij,ij->i', c, c)[None, :])
        near = np.argmin(d2, axis=1)
        best_d2 = np.full(len(seam_xy), np.inf)
        s = np.zeros(len(seam_xy))
        lateral = np.zeros(len(seam_xy))
        along = np.zeros(len(seam_xy))
        for seg in (np.clip(near - 1, 0, len(c) - 2), np.clip(near, 0, len(c) - 2)):
            a, ab = c[seg], c[seg + 1] - c[seg]
            length = np.maximum(np.linalg.norm(ab, axis=1), 1e-300)
            u = ab / length[:, None]
            rel = seam_xy - a
            x = np.einsum('ij,ij->i', rel, u)                   # along the segment
            x_in = np.clip(x, 0.0, length)
            lat = u[:, 0] * rel[:, 1] - u[:, 1] * rel[:, 0]     # left of travel +
            dist2 = (x - x_in) ** 2 + lat ** 2
            better = dist2 < best_d2
            best_d2 = np.where(better, dist2, best_d2)
            s = np.where(better, self.coarse_s[seg] + x_in, s)
            lateral = np.where(better, lat, lateral)
            along = np.where(better, x - x_in, along)
        # a point past an end of the weld projects onto that end: not a measurement of it
        outside = np.abs(along) > 0.1 * COARSE_SPACING
        s, lateral = s[~outside], lateral[~outside]
        order = np.argsort(s, kind='stable')
        s, lateral = s[order], lateral[order]
        s, first = np.unique(s, return_index=True)
        return s, lateral[first]


@dataclasses.dataclass
class LateralProfile:
    """The lateral offsets [m] of a profile on plan samples first .. first + len(y) - 1 (held
    beyond both ends): the node's record of what the bus process runs."""

    first: int
    y: np.ndarray

    def value(self, k: int) -> float:
        i = min(max(k - self.first, 0), len(self.y) - 1)
        return float(self.y[i])


@dataclasses.dataclass
class Decision:
    """What to do with one measured seam (or with the lack of one).

    kind: CORRECT (send profile), END_WELD (end the weld, arc off first: reason), REFUSE (no
    change: reason), SKIP (nothing to do, e.g. after the weld: reason); handover_time [s];
    measured_offset [m] target at the hand-over; applied_offset [m] command at the hand-over;
    tool_path (P, 3) [m] coarse corrected remaining tool path; lateral: the profile's lateral
    offsets (for the node's record once the bus process took it).
    """

    kind: str
    reason: str = ''
    profile: CorrectionProfile | None = None
    lateral: LateralProfile | None = None
    handover_time: float = 0.0
    measured_offset: float = 0.0
    applied_offset: float = 0.0
    tool_path: np.ndarray = dataclasses.field(default_factory=lambda: np.zeros((0, 3)))


def follow(target: np.ndarray, dt: np.ndarray, y0: float, v0: float, max_rate: float,
           max_accel: float) -> np.ndarray:
    """A rate- and acceleration-limited follower of target, started at (y0, v0).

    :param target: (K,) [m] target at samples 0..K-1 (target[0] is not used: y[0] = y0)
    :param dt: (K - 1,) [s] sample spacing, > 0
    :param y0: [m] value at sample 0; v0: [m/s] rate of the segment before sample 0
    :return: (K,) y with y[0] = y0, |y[k+1] - y[k]| <= max_rate dt[k] and the rate changing by
        at most max_accel dt[k] between neighbouring segments. It brakes towards the target
        with half the acceleration limit (no overshoot from the discrete steps) and lands on
        it exactly when the target itself keeps the limits, then copies it (vectorised) for as
        long as the target does.
    """
    target = np.asarray(target, dtype=float)
    n = len(target)
    y = np.empty(n)
    y[0] = y0
    if n == 1:
        return y
    dt = np.asarray(dt, dtype=float)
    vt = np.diff(target) / dt                       # rate of following the target exactly
    # feasible[k]: moving from target[k] to target[k+1] keeps the rate limit and, after the
    # segment before it, the acceleration limit
    feasible = np.abs(vt) <= max_rate
    feasible[1:] &= np.abs(np.diff(vt)) <= max_accel * dt[1:]
    # next_bad[k]: first index >= k that is not feasible (n - 1 when none)
    bad = np.flatnonzero(~feasible)
    brake = 0.5 * max_accel
    tl, vtl, dtl = target.tolist(), vt.tolist(), dt.tolist()
    yk, v = float(y0), float(v0)
    k = 0
    while k < n - 1:
        h = dtl[k]
        e = tl[k] - yk
        if abs(e) <= 1e-9 and abs(vtl[k] - v) <= max_accel * h and abs(vtl[k]) <= max_rate:
            # on the target: copy it up to its next infeasible segment
            j = int(bad[np.searchsorted(bad, k + 1)]) if len(bad) and bad[-1] >= k + 1 \
                else n - 1
            y[k + 1:j + 1] = target[k + 1:j + 1]
            v = vtl[j - 1]
            yk = tl[j]
            k = j
            continue
        mag = min(math.sqrt(2.0 * brake * abs(e)), abs(e) / h)
        v_des = vtl[k] + (mag if e > 0 else -mag)
        v_des = max(-max_rate, min(max_rate, v_des))
        step = max_accel * h
        v = v + max(-step, min(step, v_des - v))
        yk = yk + v * h
        k += 1
        y[k] = yk
    return y


class SeamTracker:
    """The tracking of one executing plan: the corrections so far and the lost-seam distance.

    :param plan: the executing plan_executor.Plan
    :param arm: the arm model
    :param limits: TrackingLimits
    :raises TrackingError: the plan cannot be tracked (see PlanGeometry)
    """

    def __init__(self, plan, arm: ArmModel, limits: TrackingLimits):
        self.geometry = PlanGeometry(plan, arm)
        self.plan = plan
        self.arm = arm
        self.limits = limits
        self.applied: LateralProfile | None = None     # what the bus process runs now
        self.last_found: float | None = None           # [s] plan time of the last found seam
        self.ended = ''                                # why the weld was ended ('' = not)
        self.seq = 0

    def lost_distance(self, t_now: float) -> float:
        """[m] weld travel since the last found seam (since the weld start before any)."""
        since = self.plan.weld_start_time if self.last_found is None else max(
            self.last_found, self.plan.weld_start_time)
        return max(0.0, self.geometry.travel_at(t_now) - self.geometry.travel_at(since))

    def check_lost(self, t_now: float) -> Decision | None:
        """END_WELD when no seam was found for more than max_lost_distance of weld travel."""
        if self.ended or t_now >= self.plan.weld_end_time:
            return None
        lost = self.lost_distance(t_now)
        if lost <= self.limits.max_lost_distance:
            return None
        when = ('since the weld start' if self.last_found is None
                else f'since plan time {self.last_found:.2f} s')
        return self._end(f'tracking: no seam found for {lost * 1000:.1f} mm of weld travel '
                         f'{when} (tracking_max_lost_distance '
                         f'{self.limits.max_lost_distance * 1000:.1f} mm)', t_now)

    def _end(self, reason: str, t_now: float) -> Decision:
        self.ended = reason
        return Decision(END_WELD, reason, handover_time=t_now,
                        applied_offset=self._applied_at(t_now))

    def _applied_at(self, t: float) -> float:
        if self.applied is None:
            return 0.0
        k = int(np.clip(np.searchsorted(self.geometry.times, t), 0, len(self.geometry.times) - 1))
        return self.applied.value(k)

    def on_seam(self, points: np.ndarray | None, t_now: float, t_image: float | None = None
                ) -> Decision:
        """A tracked seam arrived (points (M, 3) or (M, 2) [m] base_link, weld direction) or
        one that was not found (points None), at estimated plan time t_now [s]; t_image [s]:
        the plan time the image was taken (default t_now)."""
        t_image = t_now if t_image is None else t_image
        if self.ended:
            return Decision(SKIP, f'the weld was ended: {self.ended}')
        if points is None:
            return self.check_lost(t_now) or Decision(SKIP, 'no seam in this frame')
        decision = self._correct(np.asarray(points, dtype=float), t_now)
        if decision.kind == REFUSE:               # not usable: the seam counts as not found
            return self.check_lost(t_now) or decision
        self.last_found = max(self.last_found or -math.inf, t_image)
        return decision

    def on_end_of_seam(self, t_image: float) -> Decision:
        """The detector sees no seam left past the torch (its END_OF_SEAM): nothing to correct,
        and not a lost seam either (the last stretch of the weld is under the torch mask)."""
        if not self.ended:
            self.last_found = max(self.last_found or -math.inf, t_image)
        return Decision(SKIP, 'end of the seam')

    def accepted(self, decision: Decision) -> None:
        """The bus process took decision's profile: it is what runs now."""
        if decision.lateral is not None:
            self.applied = decision.lateral

    def _correct(self, points: np.ndarray, t_now: float) -> Decision:
        geo, plan, lim = self.geometry, self.plan, self.limits
        times = geo.times
        t_h = t_now + HANDOVER_LEAD
        if t_h >= plan.weld_end_time:
            return Decision(SKIP, f'after the weld (plan time {t_now:.3f} s)')
        if points.ndim != 2 or points.shape[1] not in (2, 3) or len(points) < 2:
            return Decision(REFUSE, f'measured seam has shape {points.shape}: expected (M, 3), '
                            'M >= 2')
        if not np.all(np.isfinite(points)):
            return Decision(REFUSE, 'measured seam has non-finite points')
        s_m, l_m = geo.measure(points[:, :2])
        k_h = int(np.searchsorted(times, t_h))
        s_h = float(geo.travel[k_h])
        y_h = self.applied.value(k_h) if self.applied is not None else 0.0
        if len(s_m) < 2 or s_m[-1] - s_m[0] < MIN_MEASURED_LENGTH:
            return Decision(REFUSE, f'measured seam covers {len(s_m)} point(s) along the weld '
                            f'({(s_m[-1] - s_m[0]) * 1000 if len(s_m) else 0.0:.2f} mm): '
                            f'needs {MIN_MEASURED_LENGTH * 1000:.1f} mm',
                            handover_time=t_h, applied_offset=y_h)
        if s_m[-1] < s_h:
            return Decision(REFUSE, f'measured seam ends {(s_h - s_m[-1]) * 1000:.1f} mm behind '
                            'the torch', handover_time=t_h, applied_offset=y_h)
        target_of = _target_function(s_m, l_m, s_h, y_h)
        # the target on every remaining sample: the seam start before the weld, the seam end
        # until the arc is off, then zero
        tail = slice(k_h, len(times))
        target = target_of(geo.travel[tail])
        target[times[tail] >= plan.arc_off_time] = 0.0
        # the limit: the measured offset (extended and smoothed) anywhere ahead of the torch
        extra = np.abs(target) > lim.max_lateral_offset
        if np.any(extra):
            k = int(np.argmax(extra))
            return self._end(f'tracking: measured lateral offset {target[k] * 1000:+.2f} mm at '
                             f'{geo.travel[k_h + k] * 1000:.1f} mm along the seam (plan time '
                             f'{times[k_h + k]:.2f} s) exceeds tracking_max_lateral_offset '
                             f'{lim.max_lateral_offset * 1000:.2f} mm', t_now)
        if k_h > 0 and self.applied is not None:
            v_h = (self.applied.value(k_h) - self.applied.value(k_h - 1)) / (
                times[k_h] - times[k_h - 1])
        else:
            v_h = 0.0
        y_tail = follow(target, np.diff(times[tail]), y_h, v_h, lim.max_correction_rate,
                        lim.max_correction_accel)
        k_first = max(0, min(k_h, int(np.searchsorted(times, t_now - PROFILE_HISTORY)) - 1))
        head = np.array([self.applied.value(k) if self.applied is not None else 0.0
                         for k in range(k_first, k_h)])
        y = np.concatenate([head, y_tail])
        # after the return to zero the profile ends (held at zero beyond its last sample)
        nonzero = np.flatnonzero(y != 0.0)
        k_end = k_first + (int(nonzero[-1]) + 2 if len(nonzero) else 1)
        k_end = min(k_end, len(times))
        y = y[:k_end - k_first]
        idx = np.arange(k_first, k_end)
        dq = geo.joint_offsets(idx, y)
        self.seq += 1
        profile = CorrectionProfile(plan.stamp, self.seq, times[idx].copy(), dq, t_h)
        # the coarse corrected tool path from the hand-over to the weld end
        k_we = int(np.searchsorted(times, plan.weld_end_time, side='right'))
        path_idx = np.unique(np.linspace(k_h, max(k_h, min(k_we, k_end) - 1),
                                         TOOL_PATH_POINTS).astype(int))
        q = plan.positions[path_idx] + dq[path_idx - k_first]
        return Decision(CORRECT, '', profile, LateralProfile(k_first, y), t_h,
                        float(target[0]), y_h, forward_position(self.arm, q))


def _target_function(s_m: np.ndarray, l_m: np.ndarray, s_h: float, y_h: float):
    """target(s) [m] from the measured offsets l_m at along-track s_m (increasing): measured
    in between, the last value ahead, the fitted line backwards as far as EXTRAPOLATION_LENGTH,
    then a linear blend from y_h at the hand-over s_h; smoothed over SMOOTHING_LENGTH."""
    fit = s_m <= s_m[0] + EXTRAPOLATION_LENGTH
    s_f, l_f = s_m[fit], l_m[fit]
    span = float(s_f[-1] - s_f[0])
    if len(s_f) >= 2 and span > 0:
        slope, icpt = np.polyfit(s_f - s_f[0], l_f, 1)
    else:
        slope, icpt = 0.0, float(l_m[0])
    s_e = s_m[0] - span                    # the extrapolation reaches back to here
    l_e = icpt + slope * (s_e - s_f[0])
    knots_s = [s_e] if s_e < s_m[0] else []
    knots_l = [l_e] if s_e < s_m[0] else []
    if s_h < s_e:
        knots_s.insert(0, s_h)
        knots_l.insert(0, y_h)
    ks = np.concatenate([knots_s, s_m])
    kl = np.concatenate([knots_l, l_m])
    lo = min(s_h, ks[0])
    hi = max(ks[-1], lo + COARSE_SPACING)
    grid = np.arange(lo, hi + 0.5 * COARSE_SPACING, 0.25 * COARSE_SPACING)
    values = np.interp(grid, ks, kl)
    width = max(1, int(round(SMOOTHING_LENGTH / (0.25 * COARSE_SPACING))))
    if width > 1 and len(values) > width:
        pad = width // 2
        padded = np.concatenate([np.full(pad, values[0]), values,
                                 np.full(width - pad - 1, values[-1])])
        csum = np.concatenate([[0.0], np.cumsum(padded)])
        values = (csum[width:] - csum[:-width]) / width

    def target(s: np.ndarray) -> np.ndarray:
        return np.interp(s, grid, values)
    return target
