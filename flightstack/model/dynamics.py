"""Rotational dynamics in the thesis's Euler angles, exact (docs/errata.md item 3).

With Omega = W(theta, psi) eta_dot, Euler's equation J Omega_dot + Omega x (J Omega) = tau
gives the exact form of eq. 1.2::

    tau = J (W eta_ddot + W_dot eta_dot) + Omega x (J Omega)

The thesis writes tau = J W_n eta_ddot + J W_n_dot eta_dot (eq. 1.2) with the Z-Y-X map
W_n of eq. 1.4 and no gyroscopic term; ``torque_thesis_form`` reproduces it, for
comparison only.

The two inverse forms broadcast: euler, euler_rate and euler_acc of shape (..., 3) give
results of shape (..., 3), so the flatness map can check a whole trajectory at once.
"""

from __future__ import annotations

import numpy as np

from flightstack import compiled
from flightstack.model.attitude import (
    euler_rate_matrix,
    euler_rate_matrix_dot,
    singular,
    thesis_rate_matrix,
    thesis_rate_matrix_dot,
)


def _matvec(M: np.ndarray, v: np.ndarray) -> np.ndarray:
    """M @ v for stacked matrices (..., 3, 3) and vectors (..., 3)."""
    return (M @ v[..., None])[..., 0]


def gyroscopic(inertia: np.ndarray, omega: np.ndarray) -> np.ndarray:
    """Omega x (J Omega) [N m] for Omega (..., 3) (written out: numpy's cross costs ~10 us on 3-vectors)."""
    h = omega @ inertia.T
    w0, w1, w2 = omega[..., 0], omega[..., 1], omega[..., 2]
    return np.stack([w1 * h[..., 2] - w2 * h[..., 1], w2 * h[..., 0] - w0 * h[..., 2], w0 * h[..., 1] - w1 * h[..., 0]],
                    axis=-1)


def _inverse_dynamics(inertia, W, W_dot, euler_rate, euler_acc, gyro: bool):
    omega = _matvec(W, euler_rate)
    omega_dot = _matvec(W, euler_acc) + _matvec(W_dot, euler_rate)
    tau = omega_dot @ inertia.T
    if gyro:
        tau = tau + gyroscopic(inertia, omega)
    return tau, omega, omega_dot


def torque_from_euler(
    inertia: np.ndarray, euler: np.ndarray, euler_rate: np.ndarray, euler_acc: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Inverse dynamics: (tau [N m], Omega [rad/s], Omega_dot [rad/s^2]), all body FLU."""
    theta, psi = euler[..., 1], euler[..., 2]
    W = euler_rate_matrix(theta, psi)
    W_dot = euler_rate_matrix_dot(theta, psi, euler_rate[..., 1], euler_rate[..., 2])
    return _inverse_dynamics(inertia, W, W_dot, euler_rate, euler_acc, gyro=True)


def torque_thesis_form(
    inertia: np.ndarray, euler: np.ndarray, euler_rate: np.ndarray, euler_acc: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. 1.2 as printed: (tau, W_n eta_dot, W_n eta_ddot + W_n_dot eta_dot), docs/errata.md items 2-3 uncorrected."""
    phi, theta = euler[..., 0], euler[..., 1]
    Wn = thesis_rate_matrix(phi, theta)
    Wn_dot = thesis_rate_matrix_dot(phi, theta, euler_rate[..., 0], euler_rate[..., 1])
    return _inverse_dynamics(inertia, Wn, Wn_dot, euler_rate, euler_acc, gyro=False)


def euler_acc_from_torque(
    inertia: np.ndarray, euler: np.ndarray, euler_rate: np.ndarray, torque: np.ndarray,
    inertia_inv: np.ndarray | None = None,
) -> np.ndarray:
    """Forward dynamics: eta_ddot = W^-1 (J^-1 (tau - Omega x J Omega) - W_dot eta_dot), one sample.

    Written out in scalars and compiled (``compiled.euler_acc_from_torque``: the delay
    compensation runs it every tick); tests/model/test_dynamics.py checks that it inverts the
    broadcasting ``torque_from_euler``. ``inertia_inv`` (J^-1, if the caller keeps it) saves a
    solve per call. Raises ValueError at the rate map's singularity."""
    J = np.asarray(inertia, dtype=float)
    Ji = np.linalg.inv(J) if inertia_inv is None else np.asarray(inertia_inv, dtype=float)
    euler = np.asarray(euler, dtype=float)
    out = np.empty(3)
    if not compiled.euler_acc_from_torque(J, Ji, euler, np.asarray(euler_rate, dtype=float),
                                          np.asarray(torque, dtype=float), out):
        raise singular(float(euler[1]))
    return out
