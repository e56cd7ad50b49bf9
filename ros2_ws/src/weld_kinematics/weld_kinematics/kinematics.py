"""Inverse kinematics and the Jacobian of the 3-DOF weld arm, vectorised over points.

The arm, its DH parameters and its forward kinematics (x = cos theta1 * r, y = sin theta1 * r,
z = d1 + a2 sin theta2 + a3 sin(theta2 + theta3), r = a2 cos theta2 + a3 cos(theta2 + theta3))
are weld_geometry's (arm_model, forward_kinematics), shared with the driver, the ANFIS and the
report; this module holds what only planning needs.

Inverse kinematics (closed form). With rho = sqrt(x^2 + y^2) and h = z - d1:

    cos theta3 = (rho^2 + h^2 - a2^2 - a3^2) / (2 a2 a3)
    theta3 = -acos(...) for the elbow-up branch, +acos(...) for elbow-down
    theta2 = atan2(h, rho) - atan2(a3 sin theta3, a2 + a3 cos theta3)
    theta1 = atan2(y, x)

The paper's printed eq. 22 swaps the arguments of the second atan2 (it writes
atan2(a2 + a3 cos theta3, a3 sin theta3)), which is the complement of the right angle and puts
the tip off target by up to the full reach; test_kinematics checks the form above by FK.

Shapes: q is (..., 3) [rad], p is (..., 3) [m] in base_link. Pure numpy, no rclpy.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from weld_geometry.arm_model import ArmModel
from weld_geometry.forward_kinematics import elbow_height, forward_position, within_limits

#: Below this |sin theta3| the arm is stretched or folded: a singularity.
SINGULAR_SIN_THETA3 = 1e-3
#: Below this distance [m] from the base axis theta1 is undefined: a singularity.
SINGULAR_RHO = 1e-4


@dataclasses.dataclass
class IKResult:
    """What inverse kinematics found for each target point.

    q: (N, 3) joint angles [rad] (NaN where no solution); success: (N,) bool; residual: (N,)
    |FK(q) - target| [m]; reason: per point, '' on success, otherwise why (with the point).
    """

    q: np.ndarray
    success: np.ndarray
    residual: np.ndarray
    reason: list[str]
    iterations: int = 0

    @property
    def all_ok(self) -> bool:
        return bool(np.all(self.success))

    def first_failure(self) -> str:
        """The first reason of a failed point, or '' when all succeeded."""
        return next((r for r in self.reason if r), '')


def jacobian(arm: ArmModel, q: np.ndarray) -> np.ndarray:
    """Analytic position Jacobian d p / d q (eq. 24), shape (..., 3, 3) [m/rad]."""
    q = np.asarray(q, dtype=float)
    t1, t2, t3 = q[..., 0], q[..., 1], q[..., 2]
    c1, s1 = np.cos(t1), np.sin(t1)
    r = arm.a2 * np.cos(t2) + arm.a3 * np.cos(t2 + t3)
    dr2 = -(arm.a2 * np.sin(t2) + arm.a3 * np.sin(t2 + t3))
    dr3 = -arm.a3 * np.sin(t2 + t3)
    dz2 = arm.a2 * np.cos(t2) + arm.a3 * np.cos(t2 + t3)
    dz3 = arm.a3 * np.cos(t2 + t3)
    jac = np.zeros(q.shape[:-1] + (3, 3))
    jac[..., 0, 0] = -s1 * r
    jac[..., 0, 1] = c1 * dr2
    jac[..., 0, 2] = c1 * dr3
    jac[..., 1, 0] = c1 * r
    jac[..., 1, 1] = s1 * dr2
    jac[..., 1, 2] = s1 * dr3
    jac[..., 2, 1] = dz2
    jac[..., 2, 2] = dz3
    return jac


def manipulability(arm: ArmModel, q: np.ndarray) -> np.ndarray:
    """|det J| = a2 a3 |r sin theta3| [m^3], shape (...,); 0 at a singularity."""
    q = np.asarray(q, dtype=float)
    r = arm.a2 * np.cos(q[..., 1]) + arm.a3 * np.cos(q[..., 1] + q[..., 2])
    return np.abs(arm.a2 * arm.a3 * r * np.sin(q[..., 2]))


def near_singularity(arm: ArmModel, q: np.ndarray) -> np.ndarray:
    """True where q (..., 3) is at or near a singularity of the position Jacobian, shape (...,).

    det J = a2 a3 r sin(theta3) (see manipulability): the arm stretched or folded
    (|sin theta3| < SINGULAR_SIN_THETA3) or the tip over the base axis (r < SINGULAR_RHO [m]).
    """
    q = np.asarray(q, dtype=float)
    r = arm.a2 * np.cos(q[..., 1]) + arm.a3 * np.cos(q[..., 1] + q[..., 2])
    return (np.abs(np.sin(q[..., 2])) < SINGULAR_SIN_THETA3) | (np.abs(r) < SINGULAR_RHO)


def inverse_position(arm: ArmModel, p: np.ndarray, elbow: str | None = None) -> IKResult:
    """Closed-form inverse kinematics for tool0 positions p (N, 3) [m] in base_link.

    :param elbow: 'up' (theta3 <= 0, elbow above the line shoulder-tip) or 'down'; None for the
        arm file's branch
    :return: IKResult; a point out of reach, at a singularity, outside the joint limits or with
        the elbow below the plate surface fails with a reason naming its coordinates
    """
    elbow = elbow or arm.elbow
    if elbow not in ('up', 'down'):
        raise ValueError(f"elbow = {elbow!r}: expected 'up' or 'down'")
    p = np.atleast_2d(np.asarray(p, dtype=float))
    x, y, z = p[:, 0], p[:, 1], p[:, 2]
    rho = np.hypot(x, y)
    h = z - arm.d1
    c3 = (rho ** 2 + h ** 2 - arm.a2 ** 2 - arm.a3 ** 2) / (2.0 * arm.a2 * arm.a3)
    with np.errstate(invalid='ignore'):
        t3 = np.arccos(np.clip(c3, -1.0, 1.0))
    if elbow == 'up':
        t3 = -t3
    t2 = np.arctan2(h, rho) - np.arctan2(arm.a3 * np.sin(t3), arm.a2 + arm.a3 * np.cos(t3))
    t1 = np.arctan2(y, x)
    q = np.stack([t1, t2, t3], axis=-1)
    residual = np.linalg.norm(forward_position(arm, q) - p, axis=-1)

    finite = np.all(np.isfinite(p), axis=-1)
    reachable = finite & (np.abs(c3) <= 1.0 + 1e-12)
    singular = near_singularity(arm, q)
    in_limits = within_limits(arm, q)
    elbow_clear = elbow_height(arm, q) > arm.plate_surface_z
    success = reachable & ~singular & in_limits & elbow_clear
    # Only failed points get a text: a Python loop over every point would cost more than the
    # vectorised solution itself.
    reasons = [''] * len(p)
    for i in np.flatnonzero(~success):
        where = f'point {i} ({x[i]:.4f}, {y[i]:.4f}, {z[i]:.4f}) m'
        if not finite[i]:
            reasons[i] = f'{where}: not a finite position'
        elif not reachable[i]:
            dist = np.hypot(rho[i], h[i])
            reasons[i] = (f'{where}: out of reach ({dist:.4f} m from the shoulder, reach '
                          f'{abs(arm.a2 - arm.a3):.4f}..{arm.a2 + arm.a3:.4f} m)')
        elif singular[i]:
            reasons[i] = f'{where}: at a singularity (arm stretched, folded, or over the base)'
        elif not in_limits[i]:
            bad = [f'{j.name}={q[i, k]:.4f} rad not in [{j.min_position}, {j.max_position}]'
                   for k, j in enumerate(arm.joints)
                   if not j.min_position <= q[i, k] <= j.max_position]
            reasons[i] = f'{where}: outside joint limits: {", ".join(bad)}'
        else:
            reasons[i] = (f'{where}: elbow below the plate surface '
                          f'({elbow_height(arm, q[i]):.4f} m)')
    q = np.where(reachable[:, None], q, np.nan)
    residual = np.where(reachable, residual, np.nan)
    return IKResult(q=q, success=success, residual=residual, reason=reasons)


def refine_dls(arm: ArmModel, q: np.ndarray, p: np.ndarray, steps: int,
               damping: float = 1e-6) -> np.ndarray:
    """Damped-least-squares Jacobian steps that bring FK(q) onto targets p, vectorised.

    dq = J^T (J J^T + lambda^2 I)^-1 (p - FK(q)), repeated `steps` times.

    :param q: initial joint angles (N, 3) [rad]
    :param p: targets (N, 3) [m]
    :param steps: number of steps; 0 returns q unchanged
    :param damping: lambda [m]
    :return: refined joint angles (N, 3) [rad]
    """
    q = np.array(q, dtype=float, copy=True)
    p = np.asarray(p, dtype=float)
    eye = np.eye(3) * damping ** 2
    for _ in range(steps):
        err = p - forward_position(arm, q)
        jac = jacobian(arm, q)
        jjt = jac @ np.swapaxes(jac, -1, -2) + eye
        q += np.einsum('nji,nj->ni', jac, np.linalg.solve(jjt, err[..., None])[..., 0])
    return q
