"""The input-output model of feedback linearization (thesis 2.3.4), derived by hand.

Extended state x = (xi, xi_dot, eta, eta_dot, F, F_dot) (n = 14 with the dynamic
extension: F and F_dot are integrator states of the controller), new input
u_new = (u_f, eta_ddot) with u_f = F_ddot, outputs y = (xi, psi).

**Thrust direction.** The body z axis in the world, the third column of
R = Rx(phi) Ry(theta) Rz(psi) (eq. 1.5, docs/errata.md item 1), does not depend on psi::

    b(phi, theta) = [sin th, -sin ph cos th, cos ph cos th]

with the partial derivatives (subscripts: d/d phi, d/d theta)::

    b_ph  = [0,       -cos ph cos th,  -sin ph cos th]
    b_th  = [cos th,   sin ph sin th,  -cos ph sin th]
    b_phph = [0,       sin ph cos th,  -cos ph cos th]
    b_phth = [0,       cos ph sin th,   sin ph sin th]
    b_thth = [-sin th, sin ph cos th,  -cos ph cos th]

b, b_ph, b_th are mutually orthogonal, |b| = |b_th| = 1 and |b_ph| = |cos th|.

**Output derivatives** (eq. 2.62 in vector form, differentiated along the extended
dynamics F' = F_dot, F_dot' = u_f, eta' = eta_dot, eta_dot' = eta_ddot)::

    xi^(2) = (F / m) b - g e_z
    xi^(3) = (F_dot b + F b_dot) / m,               b_dot = b_ph ph' + b_th th'
    xi^(4) = (u_f b + 2 F_dot b_dot + F b_ddot) / m,
             b_ddot = b_ph ph'' + b_th th'' + H,     H = b_phph ph'^2 + 2 b_phth ph' th' + b_thth th'^2
    psi^(2) = psi''

so the relative degrees are (4, 4, 4, 2), sum 14 = n, and (eq. 2.55)
[xi^(4); psi^(2)] = F(x) + G(x) u_new with::

    F(x) = [(2 F_dot b_dot + F H) / m;  0]

    G(x) = [[b / m,  F b_ph / m,  F b_th / m,  0],
            [0,      0,           0,           1]]      (columns: u_f, ph'', th'', psi'')

(the thesis's remark under 2.65: the last row of F is zero and of G is [0, 0, 0, 1]).

**Inverse.** The first three columns of the translational block are orthogonal, so
G^-1 is closed form: for d = (v_xi - F_xi(x)),

    u_f = m b . d,   ph'' = m b_ph . d / (F cos^2 th),   th'' = m b_th . d / F,   psi'' = v_psi

and det G = F^2 cos(th) / m^3: G is singular at F = 0 (at any attitude, docs/errata.md item 10) and
at cos th = 0 (where the Euler angles themselves are). The thesis's statement that the
singularity needs phi, theta and F zero together does not survive the derivation;
``tests/control/test_feedback_lin.py`` checks det G and the inverse.

Everything is checked there against central finite differences of xi^(2) =
(F/m) R(eta) e_z - g e_z along the exact extended trajectory (with u_new held, eta(t)
and F(t) are quadratics in t, so xi^(2)(t) is known in closed form).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flightstack import compiled


@dataclass(frozen=True)
class ThrustDirection:
    """b(phi, theta) and its first and second partial derivatives (world ENU, unit-free)."""

    b: np.ndarray
    b_ph: np.ndarray
    b_th: np.ndarray
    b_phph: np.ndarray
    b_phth: np.ndarray
    b_thth: np.ndarray
    cos_theta: float

    def rows(self) -> np.ndarray:
        """(6, 3): b, b_ph, b_th, b_phph, b_phth, b_thth, as the compiled law holds them."""
        return np.array([self.b, self.b_ph, self.b_th, self.b_phph, self.b_phth, self.b_thth])


def _direction(rows: np.ndarray, cos_theta: float) -> ThrustDirection:
    return ThrustDirection(rows[0], rows[1], rows[2], rows[3], rows[4], rows[5], cos_theta)


def thrust_direction(phi: float, theta: float) -> ThrustDirection:
    """b = [sin th, -sin ph cos th, cos ph cos th] and its partials (compiled: ``compiled.thrust_direction``)."""
    rows = np.empty((6, 3))
    return _direction(rows, compiled.thrust_direction(float(phi), float(theta), rows))


@dataclass(frozen=True)
class OutputDerivatives:
    """What the model says about the outputs at an extended state x (world ENU)."""

    acc: np.ndarray
    """xi^(2) [m/s^2], (3,)"""
    jerk: np.ndarray
    """xi^(3) [m/s^3], (3,)"""
    drift: np.ndarray
    """F(x) [m/s^4 | rad/s^2], (4,): the part of (xi^(4), psi^(2)) without the input"""
    direction: ThrustDirection


def output_derivatives(mass_kg: float, gravity_m_s2: float, euler: np.ndarray, euler_rate: np.ndarray,
                       thrust_n: float, thrust_rate_n_s: float) -> OutputDerivatives:
    """xi^(2), xi^(3) and F(x) of the extended model (module docstring; compiled:
    ``compiled.output_derivatives``), with b_dot = b_ph ph' + b_th th' and
    H = b_phph ph'^2 + 2 b_phth ph' th' + b_thth th'^2."""
    rows, acc, jerk, drift = np.empty((6, 3)), np.empty(3), np.empty(3), np.empty(4)
    ct = compiled.output_derivatives(float(mass_kg), float(gravity_m_s2), np.asarray(euler, dtype=float),
                                     np.asarray(euler_rate, dtype=float), float(thrust_n), float(thrust_rate_n_s),
                                     rows, acc, jerk, drift)
    return OutputDerivatives(acc, jerk, drift, _direction(rows, ct))


def decoupling_matrix(mass_kg: float, direction: ThrustDirection, thrust_n: float) -> np.ndarray:
    """G(x) (4, 4), columns (u_f, phi'', theta'', psi''), rows (x, y, z, psi)."""
    G = np.zeros((4, 4))
    G[:3, 0] = direction.b / mass_kg
    G[:3, 1] = thrust_n * direction.b_ph / mass_kg
    G[:3, 2] = thrust_n * direction.b_th / mass_kg
    G[3, 3] = 1.0
    return G


def solve_decoupling(mass_kg: float, direction: ThrustDirection, thrust_n: float, rhs: np.ndarray) -> np.ndarray:
    """G(x)^-1 rhs in closed form (module docstring); ``thrust_n`` must be nonzero and cos theta too (compiled:
    ``compiled.solve_decoupling``)."""
    out = np.empty(4)
    compiled.solve_decoupling(float(mass_kg), direction.rows(), direction.cos_theta, float(thrust_n),
                              np.asarray(rhs, dtype=float), out)
    return out
