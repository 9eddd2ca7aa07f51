"""The input-output model of feedback linearization (thesis 2.3.4), derived by hand.

Extended state x = (xi, xi_dot, eta, eta_dot, F, F_dot) (n = 14 with the dynamic
extension: F and F_dot are integrator states of the controller), new input
u_new = (u_f, eta_ddot) with u_f = F_ddot, outputs y = (xi, psi).

**Thrust direction.** The body z axis in the world, the third column of
R = Rx(phi) Ry(theta) Rz(psi) (eq. 1.5, ERRATA 1), does not depend on psi::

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

and det G = F^2 cos(th) / m^3: G is singular at F = 0 (at any attitude, ERRATA 10) and
at cos th = 0 (where the Euler angles themselves are). The thesis's statement that the
singularity needs phi, theta and F zero together does not survive the derivation;
``tests/control/test_feedback_lin.py`` checks det G and the inverse.

Everything is checked there against central finite differences of xi^(2) =
(F/m) R(eta) e_z - g e_z along the exact extended trajectory (with u_new held, eta(t)
and F(t) are quadratics in t, so xi^(2)(t) is known in closed form).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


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


def thrust_direction(phi: float, theta: float) -> ThrustDirection:
    sf, cf, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    return ThrustDirection(
        b=np.array([st, -sf * ct, cf * ct]),
        b_ph=np.array([0.0, -cf * ct, -sf * ct]),
        b_th=np.array([ct, sf * st, -cf * st]),
        b_phph=np.array([0.0, sf * ct, -cf * ct]),
        b_phth=np.array([0.0, cf * st, sf * st]),
        b_thth=np.array([-st, sf * ct, -cf * ct]),
        cos_theta=ct,
    )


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
    """xi^(2), xi^(3) and F(x) of the extended model (module docstring)."""
    d = thrust_direction(float(euler[0]), float(euler[1]))
    ph_d, th_d = float(euler_rate[0]), float(euler_rate[1])
    b_dot = d.b_ph * ph_d + d.b_th * th_d
    H = d.b_phph * (ph_d * ph_d) + d.b_phth * (2.0 * ph_d * th_d) + d.b_thth * (th_d * th_d)
    acc = thrust_n / mass_kg * d.b
    acc[2] -= gravity_m_s2
    jerk = (thrust_rate_n_s * d.b + thrust_n * b_dot) / mass_kg
    drift = np.zeros(4)
    drift[:3] = (2.0 * thrust_rate_n_s * b_dot + thrust_n * H) / mass_kg
    return OutputDerivatives(acc, jerk, drift, d)


def decoupling_matrix(mass_kg: float, direction: ThrustDirection, thrust_n: float) -> np.ndarray:
    """G(x) (4, 4), columns (u_f, phi'', theta'', psi''), rows (x, y, z, psi)."""
    G = np.zeros((4, 4))
    G[:3, 0] = direction.b / mass_kg
    G[:3, 1] = thrust_n * direction.b_ph / mass_kg
    G[:3, 2] = thrust_n * direction.b_th / mass_kg
    G[3, 3] = 1.0
    return G


def solve_decoupling(mass_kg: float, direction: ThrustDirection, thrust_n: float, rhs: np.ndarray) -> np.ndarray:
    """G(x)^-1 rhs in closed form (module docstring); ``thrust_n`` must be nonzero and cos theta too."""
    d3 = rhs[:3]
    return np.array([
        mass_kg * float(direction.b @ d3),
        mass_kg * float(direction.b_ph @ d3) / (thrust_n * direction.cos_theta**2),
        mass_kg * float(direction.b_th @ d3) / thrust_n,
        float(rhs[3]),
    ])
