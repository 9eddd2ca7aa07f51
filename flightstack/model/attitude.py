"""The thesis's attitude convention and the maps between attitude representations.

Rotation: ``R_world_body = Rx(phi) @ Ry(theta) @ Rz(psi)`` (eq. 1.3), world ENU, body FLU.
Its third column is ``[sin th, -sin ph cos th, cos ph cos th]`` (eq. 1.5), so yaw does
not enter the translational dynamics.

Rate map: the body angular velocity is ``Omega = W(theta, psi) @ eta_dot`` with::

    W = [[ cos psi cos th,  sin psi, 0],
         [-sin psi cos th,  cos psi, 0],
         [ sin th,          0,       1]]

(docs/errata.md item 2: the thesis's eq. 1.4 is the map of the Z-Y-X sequence.) Derivation: for
R = Rx Ry Rz, R^T dR/dt = Rz^T Ry^T [phi_dot e_x]x Ry Rz + Rz^T [th_dot e_y]x Rz +
[psi_dot e_z]x, hence Omega = Rz^T Ry^T e_x phi_dot + Rz^T e_y th_dot + e_z psi_dot.
W is singular where cos(theta) = 0.

Quaternions are (w, x, y, z), Hamilton convention, ``q`` rotating body vectors into
the world: ``v_world = R(q) @ v_body``.
"""

from __future__ import annotations

import math

import numpy as np

from flightstack import compiled
from flightstack.compiled import SINGULAR_COS_THETA

__all__ = ["SINGULAR_COS_THETA"]  # and the functions below


def wrap_angle(angle_rad):
    """``angle_rad`` [rad] (scalar or array) wrapped to (-pi, pi]; NaN stays NaN."""
    return np.pi - np.mod(np.pi - np.asarray(angle_rad, dtype=float), 2.0 * np.pi)


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotation_from_euler(euler: np.ndarray) -> np.ndarray:
    """R_world_body = Rx(phi) Ry(theta) Rz(psi) for euler = (phi, theta, psi) [rad]."""
    phi, theta, psi = euler
    return rot_x(phi) @ rot_y(theta) @ rot_z(psi)


def euler_from_rotation(R: np.ndarray) -> np.ndarray:
    """(phi, theta, psi) with theta in [-pi/2, pi/2], inverse of :func:`rotation_from_euler`.

    From R[0,2] = sin th, R[1,2] = -sin ph cos th, R[2,2] = cos ph cos th,
    R[0,0] = cos th cos psi, R[0,1] = -cos th sin psi.
    """
    theta = math.asin(max(-1.0, min(1.0, R[0, 2])))
    phi = math.atan2(-R[1, 2], R[2, 2])
    psi = math.atan2(-R[0, 1], R[0, 0])
    return np.array([phi, theta, psi])


def _matrices(shape: tuple[int, ...], entries: dict[tuple[int, int], object]) -> np.ndarray:
    """Stacked 3x3 matrices of ``shape + (3, 3)``: the given entries, zeros elsewhere."""
    out = np.zeros(shape + (3, 3))
    for (i, j), value in entries.items():
        out[..., i, j] = value
    return out


def euler_rate_matrix(theta, psi) -> np.ndarray:
    """W(theta, psi): Omega_body = W @ eta_dot (docs/errata.md item 2). Arrays give stacked (..., 3, 3)."""
    ct, st, cp, sp = np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    return _matrices(np.shape(ct), {(0, 0): cp * ct, (0, 1): sp, (1, 0): -sp * ct, (1, 1): cp, (2, 0): st, (2, 2): 1.0})


def euler_rate_matrix_dot(theta, psi, theta_dot, psi_dot) -> np.ndarray:
    """dW/dt along (theta_dot, psi_dot)."""
    ct, st, cp, sp = np.cos(theta), np.sin(theta), np.cos(psi), np.sin(psi)
    return _matrices(
        np.shape(ct * theta_dot),
        {
            (0, 0): -sp * psi_dot * ct - cp * st * theta_dot,
            (0, 1): cp * psi_dot,
            (1, 0): -cp * psi_dot * ct + sp * st * theta_dot,
            (1, 1): -sp * psi_dot,
            (2, 0): ct * theta_dot,
        },
    )


def thesis_rate_matrix(phi, theta) -> np.ndarray:
    """W_n of eq. 1.4 as printed: the Z-Y-X rate map, wrong for R = Rx Ry Rz (docs/errata.md item 2).

    Kept only to reproduce the thesis and to show, in tests, what the error costs.
    """
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    return _matrices(
        np.shape(cf * ct), {(0, 0): 1.0, (0, 2): -st, (1, 1): cf, (1, 2): ct * sf, (2, 1): -sf, (2, 2): ct * cf}
    )


def thesis_rate_matrix_dot(phi, theta, phi_dot, theta_dot) -> np.ndarray:
    """dW_n/dt along (phi_dot, theta_dot)."""
    cf, sf, ct, st = np.cos(phi), np.sin(phi), np.cos(theta), np.sin(theta)
    return _matrices(
        np.shape(cf * ct * phi_dot * theta_dot),
        {
            (0, 2): -ct * theta_dot,
            (1, 1): -sf * phi_dot,
            (1, 2): -st * theta_dot * sf + ct * cf * phi_dot,
            (2, 1): -cf * phi_dot,
            (2, 2): -st * theta_dot * cf - ct * sf * phi_dot,
        },
    )


def body_rate_from_euler_rate(euler: np.ndarray, euler_rate: np.ndarray) -> np.ndarray:
    """Omega = W(theta, psi) eta_dot [rad/s], body FLU, one sample (``euler_rate_matrix`` written out, compiled:
    ``compiled.body_rate_from_euler_rate``)."""
    out = np.empty(3)
    compiled.body_rate_from_euler_rate(np.asarray(euler, dtype=float), np.asarray(euler_rate, dtype=float), out)
    return out


def euler_rate_from_body_rate(euler: np.ndarray, body_rate: np.ndarray) -> np.ndarray:
    """eta_dot = W^-1 Omega, closed form; raises ValueError at the singularity cos(theta) = 0.

    W^-1 = [[cos psi / cos th, -sin psi / cos th, 0],
            [sin psi,           cos psi,          0],
            [-cos psi tan th,   sin psi tan th,   1]]
    """
    euler = np.asarray(euler, dtype=float)
    out = np.empty(3)
    if not compiled.euler_rate_from_body_rate(euler, np.asarray(body_rate, dtype=float), out):
        raise singular(float(euler[1]))
    return out


def singular(theta: float) -> ValueError:
    """The error of the rate map's singularity at ``theta`` [rad]."""
    return ValueError(f"Euler rate map singular at theta = {theta:.6f} rad (cos theta = {math.cos(theta):.2e})")


def quat_multiply(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product p * q, (w, x, y, z)."""
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return np.array(
        [
            pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw,
        ]
    )


def rotation_from_quat(q: np.ndarray) -> np.ndarray:
    """Rotation matrix of a unit quaternion (w, x, y, z); q is normalized first."""
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def rotate_by_quat(q, v, inverse: bool = False) -> np.ndarray:
    """R(q) @ v for a unit quaternion q (w, x, y, z) and a 3-vector v (R(q).T @ v with ``inverse``).

    v' = v + 2 w (u x v) + 2 u x (u x v) with u = (x, y, z) (u negated for the inverse): the
    same as ``rotation_from_quat(q) @ v`` for a unit q, in scalar arithmetic (the per-tick
    message conversions use it)."""
    w, x, y, z = np.asarray(q, dtype=float).tolist()
    if inverse:
        x, y, z = -x, -y, -z
    vx, vy, vz = np.asarray(v, dtype=float).tolist()
    tx, ty, tz = 2.0 * (y * vz - z * vy), 2.0 * (z * vx - x * vz), 2.0 * (x * vy - y * vx)
    return np.array([vx + w * tx + y * tz - z * ty, vy + w * ty + z * tx - x * tz, vz + w * tz + x * ty - y * tx])


def quat_from_rotation(R: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) with w >= 0 of a rotation matrix (Shepperd's method)."""
    tr = R[0, 0] + R[1, 1] + R[2, 2]
    diag = (tr, R[0, 0], R[1, 1], R[2, 2])
    i = int(np.argmax(diag))
    if i == 0:
        w = 0.5 * math.sqrt(1.0 + tr)
        q = [w, (R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w)]
    elif i == 1:
        x = 0.5 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [(R[2, 1] - R[1, 2]) / (4 * x), x, (R[0, 1] + R[1, 0]) / (4 * x), (R[0, 2] + R[2, 0]) / (4 * x)]
    elif i == 2:
        y = 0.5 * math.sqrt(1.0 - R[0, 0] + R[1, 1] - R[2, 2])
        q = [(R[0, 2] - R[2, 0]) / (4 * y), (R[0, 1] + R[1, 0]) / (4 * y), y, (R[1, 2] + R[2, 1]) / (4 * y)]
    else:
        z = 0.5 * math.sqrt(1.0 - R[0, 0] - R[1, 1] + R[2, 2])
        q = [(R[1, 0] - R[0, 1]) / (4 * z), (R[0, 2] + R[2, 0]) / (4 * z), (R[1, 2] + R[2, 1]) / (4 * z), z]
    q = np.array(q)
    q /= np.linalg.norm(q)
    return -q if q[0] < 0 else q


def quat_from_euler(euler: np.ndarray) -> np.ndarray:
    """Quaternion of Rx(phi) Ry(theta) Rz(psi): q = qx(phi) * qy(theta) * qz(psi)."""
    phi, theta, psi = euler
    qx = np.array([math.cos(phi / 2), math.sin(phi / 2), 0.0, 0.0])
    qy = np.array([math.cos(theta / 2), 0.0, math.sin(theta / 2), 0.0])
    qz = np.array([math.cos(psi / 2), 0.0, 0.0, math.sin(psi / 2)])
    q = quat_multiply(quat_multiply(qx, qy), qz)
    return -q if q[0] < 0 else q


def euler_from_quat(q: np.ndarray) -> np.ndarray:
    """``euler_from_rotation(rotation_from_quat(q))``, written out and compiled (``compiled.euler_from_quat``)."""
    out = np.empty(3)
    compiled.euler_from_quat(np.asarray(q, dtype=float), out)
    return out
