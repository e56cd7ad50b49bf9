"""Rotations: rotation matrix <-> unit quaternion, quaternion product, axis-angle.

Pure numpy, vectorised over leading axes. Quaternions are stored x, y, z, w, the order of
geometry_msgs/Quaternion; rotation matrices are (..., 3, 3), acting on column vectors.
"""

from __future__ import annotations

import numpy as np

from weld_geometry.errors import GeometryError


def quaternion_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a * b of quaternions (..., 4), x, y, z, w: rotation b, then a."""
    ax, ay, az, aw = np.moveaxis(np.asarray(a, dtype=float), -1, 0)
    bx, by, bz, bw = np.moveaxis(np.asarray(b, dtype=float), -1, 0)
    return np.stack([aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw,
                     aw * bw - ax * bx - ay * by - az * bz], axis=-1)


def axis_angle_to_quaternion(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4) of rotations by angle [rad] (...) about axis (3,) or (..., 3).

    :raises GeometryError: for an axis of no length
    """
    axis = np.asarray(axis, dtype=float)
    norm = np.linalg.norm(axis, axis=-1, keepdims=True)
    if np.any(norm < 1e-12):
        raise GeometryError(f'rotation axis {axis.tolist()} has no length')
    half = 0.5 * np.asarray(angle, dtype=float)[..., None]
    return np.concatenate([axis / norm * np.sin(half), np.cos(half)], axis=-1)


def matrix_to_quaternion(rot: np.ndarray) -> np.ndarray:
    """Unit quaternions (..., 4), x, y, z, w with w >= 0, of rotation matrices (..., 3, 3).

    Shepperd's method: each quaternion is computed from the largest of its four squared
    components, so it stays accurate near half-turns, where a formula based on the trace alone
    loses the signs. The result is normalised (a matrix a little off orthonormal gives the
    nearest rotation's quaternion, to first order).
    :raises GeometryError: for a shape that is not (..., 3, 3) or a non-finite entry
    """
    r = np.asarray(rot, dtype=float)
    if r.shape[-2:] != (3, 3):
        raise GeometryError(f'rotation matrix of shape {r.shape}: expected (..., 3, 3)')
    if not np.all(np.isfinite(r)):
        raise GeometryError('rotation matrix has a NaN or infinite entry')
    m00, m11, m22 = r[..., 0, 0], r[..., 1, 1], r[..., 2, 2]
    # 4 x^2, 4 y^2, 4 z^2, 4 w^2 (up to the matrix's departure from orthonormal)
    sq = np.stack([1.0 + m00 - m11 - m22, 1.0 - m00 + m11 - m22,
                   1.0 - m00 - m11 + m22, 1.0 + m00 + m11 + m22], axis=-1)
    best = np.argmax(sq, axis=-1)
    d21, d02, d10 = r[..., 2, 1] - r[..., 1, 2], r[..., 0, 2] - r[..., 2, 0], \
        r[..., 1, 0] - r[..., 0, 1]
    s21, s02, s10 = r[..., 2, 1] + r[..., 1, 2], r[..., 0, 2] + r[..., 2, 0], \
        r[..., 1, 0] + r[..., 0, 1]
    # each row: 4 * k * (x, y, z, w) for the largest component k
    cand = np.stack([np.stack([sq[..., 0], s10, s02, d21], axis=-1),
                     np.stack([s10, sq[..., 1], s21, d02], axis=-1),
                     np.stack([s02, s21, sq[..., 2], d10], axis=-1),
                     np.stack([d21, d02, d10, sq[..., 3]], axis=-1)], axis=-2)
    quat = np.take_along_axis(cand, best[..., None, None], axis=-2)[..., 0, :]
    quat = quat / np.linalg.norm(quat, axis=-1, keepdims=True)
    return np.where(quat[..., 3:] < 0.0, -quat, quat)


def quaternion_to_matrix(quat: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) of quaternions (..., 4), x, y, z, w (normalised first).

    :raises GeometryError: for a quaternion of no length or a non-finite component
    """
    q = np.asarray(quat, dtype=float)
    if q.shape[-1:] != (4,):
        raise GeometryError(f'quaternion of shape {q.shape}: expected (..., 4)')
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    if not np.all(np.isfinite(q)) or np.any(norm < 1e-12):
        raise GeometryError('quaternion has no length or a NaN or infinite component')
    x, y, z, w = np.moveaxis(q / norm, -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
    ], axis=-2)
