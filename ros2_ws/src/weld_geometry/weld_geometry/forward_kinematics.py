"""Forward kinematics of the 3-DOF weld arm (ArmModel), vectorised over configurations.

The arm of AL-Karkhi et al. 2022: base yaw theta1 about z, shoulder theta2 and elbow theta3
about horizontal axes, standard DH parameters (eq. 16-20):

    link  theta    d    a    alpha
    1     theta1   d1   0    pi/2
    2     theta2   0    a2   0
    3     theta3   0    a3   0

so that with r = a2 cos theta2 + a3 cos(theta2 + theta3):

    x = cos theta1 * r,  y = sin theta1 * r,  z = d1 + a2 sin theta2 + a3 sin(theta2 + theta3).

The driver (tool pose from the servo readings), the report, the ANFIS and the planner use these;
the inverse kinematics and the Jacobian are the planner's (weld_kinematics.kinematics). Also the
arm-file checks any stage needs on a configuration: joint limits, elbow height, reach.
Shapes: q is (..., 3) [rad], p is (..., 3) [m] in base_link. Pure numpy.
"""

from __future__ import annotations

import numpy as np

from weld_geometry.arm_model import ArmModel
from weld_geometry.rotations import quaternion_multiply


def dh_transform(theta: np.ndarray, d: float, a: float, alpha: float) -> np.ndarray:
    """Standard DH link transform Rz(theta) Tz(d) Tx(a) Rx(alpha), shape (..., 4, 4)."""
    theta = np.asarray(theta, dtype=float)
    ct, st = np.cos(theta), np.sin(theta)
    ca, sa = np.cos(alpha), np.sin(alpha)
    out = np.zeros(theta.shape + (4, 4))
    out[..., 0, 0] = ct
    out[..., 0, 1] = -st * ca
    out[..., 0, 2] = st * sa
    out[..., 0, 3] = a * ct
    out[..., 1, 0] = st
    out[..., 1, 1] = ct * ca
    out[..., 1, 2] = -ct * sa
    out[..., 1, 3] = a * st
    out[..., 2, 1] = sa
    out[..., 2, 2] = ca
    out[..., 2, 3] = d
    out[..., 3, 3] = 1.0
    return out


def forward_transform(arm: ArmModel, q: np.ndarray) -> np.ndarray:
    """Full pose of tool0 in base_link (eq. 20): T = A1 A2 A3, shape (..., 4, 4).

    :param q: joint angles [rad], shape (..., 3)
    """
    q = np.asarray(q, dtype=float)
    a1 = dh_transform(q[..., 0], arm.d1, 0.0, np.pi / 2)
    a2 = dh_transform(q[..., 1], 0.0, arm.a2, 0.0)
    a3 = dh_transform(q[..., 2], 0.0, arm.a3, 0.0)
    return a1 @ a2 @ a3


def forward_position(arm: ArmModel, q: np.ndarray) -> np.ndarray:
    """Position of tool0 in base_link [m], shape (..., 3), from joint angles q [rad] (..., 3)."""
    q = np.asarray(q, dtype=float)
    t1, t2, t3 = q[..., 0], q[..., 1], q[..., 2]
    r = arm.a2 * np.cos(t2) + arm.a3 * np.cos(t2 + t3)
    z = arm.d1 + arm.a2 * np.sin(t2) + arm.a3 * np.sin(t2 + t3)
    return np.stack([np.cos(t1) * r, np.sin(t1) * r, z], axis=-1)


def tool_quaternion(arm: ArmModel, q: np.ndarray) -> np.ndarray:
    """Orientation of tool0 in base_link as unit quaternions (..., 4), x, y, z, w order.

    The rotation of forward_transform, Rz(theta1) Rx(pi/2) Rz(theta2 + theta3), composed
    directly (as geometry_msgs/Quaternion wants it), without building matrices.
    """
    q = np.asarray(q, dtype=float)
    half1 = 0.5 * q[..., 0]
    half23 = 0.5 * (q[..., 1] + q[..., 2])
    zeros = np.zeros_like(half1)
    yaw = np.stack([zeros, zeros, np.sin(half1), np.cos(half1)], axis=-1)
    pitch = np.stack([zeros, zeros, np.sin(half23), np.cos(half23)], axis=-1)
    tilt = np.array([np.sin(np.pi / 4), 0.0, 0.0, np.cos(np.pi / 4)])
    return quaternion_multiply(quaternion_multiply(yaw, tilt), pitch)


def elbow_height(arm: ArmModel, q: np.ndarray) -> np.ndarray:
    """Height of the elbow axis in base_link [m], shape (...,)."""
    q = np.asarray(q, dtype=float)
    return arm.d1 + arm.a2 * np.sin(q[..., 1])


def within_limits(arm: ArmModel, q: np.ndarray, tol: float = 1e-9) -> np.ndarray:
    """True where every joint angle of q (..., 3) lies inside the arm's limits, shape (...,)."""
    q = np.asarray(q, dtype=float)
    return np.all((q >= arm.lower_limits - tol) & (q <= arm.upper_limits + tol), axis=-1)


def reach_margin(arm: ArmModel, p: np.ndarray) -> np.ndarray:
    """Distance [m] from p (..., 3) to the edge of the reachable shell; negative when outside."""
    p = np.asarray(p, dtype=float)
    dist = np.hypot(np.hypot(p[..., 0], p[..., 1]), p[..., 2] - arm.d1)
    return np.minimum(arm.a2 + arm.a3 - dist, dist - abs(arm.a2 - arm.a3))
