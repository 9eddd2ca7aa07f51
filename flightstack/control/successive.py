"""Successive input/output linearization with LQR (thesis 2.1), in discrete time.

**Outer loop (2.1-2.13).** With the auxiliary input r = xi_ddot, the translation is three
double integrators; on the error e = (e_x, e_x', e_y, e_y', e_z, e_z') (2.8-2.10) the gain
K comes from ``dlqr`` on the ZOH-discretized model at the loop rate, and
r = xi_ddot_d - K e (2.13). Then (2.5, 2.7 with docs/errata.md item 7, 2.2)::

    phi_d = atan2(-r_y, r_z + g),  theta_d = atan2(r_x, sqrt(r_y^2 + (r_z + g)^2)),  F = m |r + g e_z|

(the atan2 forms equal the thesis's arctangents wherever r_z + g > 0 and stay defined
beyond), psi_d from the reference.

**Inner loop (2.14-2.17).** eta_ddot = tau_tilde by the exact inverse (2.14, corrected):
tau = J (W tau_tilde + W_dot eta_dot) + Omega x J Omega (docs/errata.md items 2-3). On the angle error
e_eta = (e_phi, e_phi', e_theta, e_theta', e_psi, e_psi') the auxiliary input is
tau_tilde = eta_ddot_d - K_eta e_eta (2.17). eta_d is the outer loop's command; its
derivatives are the flatness reference's (the feedforward of the trajectory; the outer
loop's feedback part is not differentiated).

**Inner gain.** By default the thesis's rule (2.15): with the outer velocity gains k_2
(settling times t_ss = 10 / k_2), k_2,eta = 10 / (rho min t_ss) = max(k_2) / rho. The rule
as printed then sets k_1,eta = sqrt(k_2,eta / 2), which is not dimensionally consistent
(k_1 is in 1/s^2, k_2 in 1/s) and makes the inner loop slower than the outer one
(``tests/control/test_successive.py`` shows its slow pole); the damping it evidently
aims at, zeta = 1/sqrt(2), needs k_1,eta = k_2,eta^2 / 2, which is what is used.
``inner="lqr"`` designs K_eta with ``dlqr`` on the ZOH model instead (weights q_eta, r_eta).
"""

from __future__ import annotations

import numpy as np

from flightstack import compiled
from flightstack.control.base import Controller, Wrench
from flightstack.control.discretize import DiscreteDesign, dlqr_zoh, zoh
from flightstack.messages import Reference, State
from flightstack.params import VehicleParams

DOUBLE_INTEGRATORS_A = np.kron(np.eye(3), np.array([[0.0, 1.0], [0.0, 0.0]]))
"""(2.10): three double integrators, state (e_x, e_x', e_y, e_y', e_z, e_z')"""
DOUBLE_INTEGRATORS_B = np.kron(np.eye(3), np.array([[0.0], [1.0]]))

DEFAULT_Q = (100.0, 20.0, 100.0, 20.0, 100.0, 20.0)
"""outer-loop weights xi_1..xi_6 on (e_x, e_x', e_y, e_y', e_z, e_z'); with R = I this gives
k_1 = 10 1/s^2 and k_2 = 6.3 1/s per axis (natural frequency 3.2 rad/s, damping 1.0)"""
DEFAULT_R = (1.0, 1.0, 1.0)
"""outer-loop weights mu_1..mu_3 on r_hat [per (m/s^2)^2]"""
DEFAULT_RHO = 0.2
"""inner loop 1 / rho = 5 times faster than the outer (k_2,eta = 31.6 1/s, 22 rad/s)"""


def inner_gain_rule(outer_K: np.ndarray, rho: float) -> np.ndarray:
    """K_eta (3, 6) from the outer gain by rule (2.15), with k_1 = k_2^2 / 2 (see the module docstring)."""
    k2 = 10.0 / (rho * min(10.0 / outer_K[i, 2 * i + 1] for i in range(3)))
    return np.kron(np.eye(3), np.array([[k2**2 / 2.0, k2]]))


class SuccessiveLinearization(Controller):
    name = "successive"

    def __init__(self, params: VehicleParams, rate_hz: float, *, q=DEFAULT_Q, r=DEFAULT_R, rho: float = DEFAULT_RHO,
                 inner: str = "rule", q_eta=(1e4, 1e2) * 3, r_eta=(1.0, 1.0, 1.0)):
        super().__init__(params, rate_hz)
        if not rho > 0:
            raise ValueError(f"rho must be positive, got {rho!r}")
        self.outer: DiscreteDesign = dlqr_zoh(DOUBLE_INTEGRATORS_A, DOUBLE_INTEGRATORS_B, np.diag(q), np.diag(r),
                                              self.period_s)
        if inner == "rule":
            K_eta = inner_gain_rule(self.outer.K, rho)
            Ad, Bd = zoh(DOUBLE_INTEGRATORS_A, DOUBLE_INTEGRATORS_B, self.period_s)
            poles = np.linalg.eigvals(Ad - Bd @ K_eta)
            self.inner = DiscreteDesign(Ad, Bd, K_eta, poles)
            if self.inner.spectral_radius >= 1.0:
                raise ValueError(f"inner loop unstable at {rate_hz} Hz with rho = {rho}: lower the rate or raise rho")
        elif inner == "lqr":
            self.inner = dlqr_zoh(DOUBLE_INTEGRATORS_A, DOUBLE_INTEGRATORS_B, np.diag(q_eta), np.diag(r_eta),
                                  self.period_s)
        else:
            raise ValueError(f"inner must be 'rule' or 'lqr', got {inner!r}")
        self.inertia = params.inertia_kg_m2

    def control(self, state: State, reference: Reference) -> Wrench:
        """(2.13) r = xi_d'' - K e, (2.2, 2.5, 2.7) F and eta_d of r, (2.17)
        tau~ = eta_ref'' - K_eta e_eta, (2.14) the torque by the exact inverse dynamics; compiled
        (``compiled.successive_law``)."""
        s = reference.sample
        x = state.vector()
        torque = np.empty(3)
        p = self.params
        thrust = compiled.successive_law(p.mass_kg, p.gravity_m_s2, self.inertia, self.outer.K, self.inner.K, x,
                                         s.pos, s.vel, s.acc, float(s.yaw), reference.euler_rate,
                                         reference.euler_acc, torque)
        return thrust, torque
