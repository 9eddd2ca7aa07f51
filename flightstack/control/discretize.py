"""Zero-order-hold discretization and discrete LQR, with the checks every design runs.

Each controller is designed in continuous time as in the thesis, discretized at the loop
rate with ``control.c2d(..., 'zoh')`` and given its gain by ``control.dlqr``. The
closed-loop eigenvalues of A_d - B_d K must lie inside the unit circle; ``dlqr_zoh``
refuses a design that fails this (or whose model is not stabilizable).
"""

from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np


@dataclass(frozen=True)
class DiscreteDesign:
    A: np.ndarray
    """A_d = exp(A dt)"""
    B: np.ndarray
    """B_d = int_0^dt exp(A s) ds B"""
    K: np.ndarray
    """u_k = -K x_k minimizes sum x' Q x + u' R u on the discrete model"""
    poles: np.ndarray
    """eigenvalues of A_d - B_d K"""

    @property
    def spectral_radius(self) -> float:
        return float(np.max(np.abs(self.poles)))


def zoh(A, B, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """(A_d, B_d) of x' = A x + B u with u held over each period dt_s."""
    A = np.atleast_2d(np.asarray(A, float))
    B = np.asarray(B, float).reshape(A.shape[0], -1)
    sys = control.c2d(control.ss(A, B, np.eye(A.shape[0]), np.zeros((A.shape[0], B.shape[1]))), dt_s, "zoh")
    return np.asarray(sys.A), np.asarray(sys.B)


def dlqr_zoh(A, B, Q, R, dt_s: float) -> DiscreteDesign:
    """Discretize (A, B) by ZOH and design the discrete LQR gain; the closed loop must be stable."""
    Ad, Bd = zoh(A, B, dt_s)
    K, _, _ = control.dlqr(Ad, Bd, np.asarray(Q, float), np.asarray(R, float))
    K = np.asarray(K)
    poles = np.linalg.eigvals(Ad - Bd @ K)
    design = DiscreteDesign(Ad, Bd, K, poles)
    if design.spectral_radius >= 1.0:
        raise ValueError(f"discrete closed loop unstable: spectral radius {design.spectral_radius:.6f}")
    return design
