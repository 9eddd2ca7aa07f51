"""Geometric tracking control on SE(3), the baseline beside the thesis's controllers.

After T. Lee, M. Leok and N. H. McClamroch, "Geometric tracking control of a quadrotor
UAV on SE(3)", 49th IEEE Conference on Decision and Control, 2010, pp. 5420-5425
(arXiv:1003.2005), with the flatness feedforward of this stack.

**Frames.** The paper's inertial e_3 points down and the thrust acts along -R e_3:
m x_ddot = m g e_3 - f R e_3. Here the world is ENU (z up) and the thrust acts along
+body z (FLU): m x_ddot = f R e_3 - m g e_3. Flipping the sign of e_3 in the paper's
law gives, with e_x = x - x_d and e_v = v - v_d (world ENU)::

    F_d  = -k_x e_x - k_v e_v + m g e_3 + m x_ddot_d      (desired force, world ENU)
    f    = F_d . R e_3                                     (collective thrust [N])
    b3_d = F_d / |F_d|

The rotational law lives in the body frame and needs no change (body FLU)::

    e_R     = 1/2 vee(R_d^T R - R^T R_d)
    e_Omega = Omega - R^T R_d Omega_d
    M       = -k_R e_R - k_Omega e_Omega + Omega x J Omega
              - J (hat(Omega) R^T R_d Omega_d - R^T R_d Omega_dot_d)

**Desired rotation and yaw.** The paper completes b3_d to R_d = [b2_d x b3_d, b2_d, b3_d]
with b2_d = b3_d x b1_c / |b3_d x b1_c| from a heading b1_c. Here R_d keeps the thesis's
convention R = Rx(phi) Ry(theta) Rz(psi): the third column [sin th, -sin ph cos th,
cos ph cos th] fixes the tilts by the flatness formulas (``model/flatness.py``)::

    phi_d = atan2(-b3_y, b3_z),  theta_d = atan2(b3_x, sqrt(b3_y^2 + b3_z^2)),
    R_d   = Rx(phi_d) Ry(theta_d) Rz(psi_ref)

so the Euler angles of R_d are exactly (phi_d, theta_d, psi_ref), whatever the tilt, and at
zero tracking error R_d is the reference's own attitude. This is the paper's construction
with b1_c = Rx(phi_d) Ry(theta_d) (cos psi_ref, sin psi_ref, 0), which is already normal to
b3_d. (Note the thesis's psi turns about the *body* z axis after the tilts; it is not the
heading of the nose projected on the ground, though the two agree when level.) It is
undefined only where b3_d = +-e_x (theta_d = +-pi/2, phi_d arbitrary: atan2(0, 0) = 0 is
taken), and where F_d = 0 (then R_d is level, and f = 0 anyway).

**Feedforward.** Omega_d and Omega_dot_d are the flatness reference's body rate and
acceleration (analytic, from jerk and snap), not the derivatives of R_d: the feedback
part of F_d is not differentiated (as in ``successive.py``). At zero error (state on the
reference) R_d equals the reference attitude, e_R = e_Omega = 0, and the law returns the
reference's thrust m |x_ddot_d + g e_3| and torque J Omega_dot_d + Omega_d x J Omega_d.

**Gains** (defaults; the paper's example scales k_x, k_v with the mass; the attitude gains
here scale with J, so both loops are second-order with a chosen frequency and damping)::

    k_x     = m w_x^2        k_v     = 2 zeta_x m w_x     w_x = 4 rad/s,  zeta_x = 0.7
    k_R     = J w_R^2        k_Omega = 2 zeta_R J w_R     w_R = 20 rad/s, zeta_R = 0.8

The position values are the paper's example (k_x = 16 m, k_v = 5.6 m). The attitude loop
is five times faster than the position loop. The paper's attitude gains, scaled to this J
(k_R / J ~ 107 1/s^2, k_Omega / J ~ 31 1/s), put a slow pole near k_R / k_Omega ~ 3.5 rad/s,
below the position loop, which is why they are not the default.
k_R, k_Omega are per body axis (diagonal), since J_zz ~ 1.8 J_xx. For the thesis vehicle
(m = 0.468 kg, J = diag(4.856, 4.856, 8.801) 1e-3 kg m^2): k_x = 7.49 N/m, k_v = 2.62 N s/m,
k_R = (1.94, 1.94, 3.52) 1e-1 N m/rad, k_Omega = (1.55, 1.55, 2.82) 1e-1 N m s/rad.

The law has no integral action: a mass error dm leaves a steady height error of about
dm g / k_x at hover (0.31 m for +50 %).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from flightstack import compiled
from flightstack.control.base import Controller, Wrench
from flightstack.messages import Reference, State
from flightstack.params import VehicleParams

POSITION_FREQUENCY_RAD_S = 4.0
"""w_x: natural frequency of the default position loop (the paper's k_x = 16 m)"""
POSITION_DAMPING = 0.7
"""zeta_x: damping of the default position loop (the paper's k_v = 5.6 m)"""
ATTITUDE_FREQUENCY_RAD_S = 20.0
"""w_R: natural frequency of the default attitude loop (small-angle, per body axis)"""
ATTITUDE_DAMPING = 0.8
"""zeta_R: damping of the default attitude loop"""

Gain = float | Sequence[float] | np.ndarray
"""a scalar gain, or three per body axis (a diagonal gain matrix)"""


def hat(v: np.ndarray) -> np.ndarray:
    """The skew matrix hat(v) with hat(v) w = v x w."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


def vee(S: np.ndarray) -> np.ndarray:
    """The inverse of :func:`hat` on the skew part: (S[2,1], S[0,2], S[1,0])."""
    return np.array([S[2, 1], S[0, 2], S[1, 0]])


def desired_rotation(force: np.ndarray, yaw: float) -> np.ndarray:
    """R_d = Rx(phi_d) Ry(theta_d) Rz(yaw) whose body z axis is along ``force`` (world ENU).

    phi_d = atan2(-F_y, F_z), theta_d = atan2(F_x, |(F_y, F_z)|): the thesis's tilts of the
    direction b3_d = F / |F| (scale-free, so F need not be normalized). Compiled
    (``compiled.desired_rotation``, what the law runs).
    """
    out = np.empty((3, 3))
    compiled.desired_rotation(np.asarray(force, dtype=float), float(yaw), out)
    return out


def attitude_error(R: np.ndarray, R_d: np.ndarray) -> np.ndarray:
    """e_R = 1/2 vee(R_d^T R - R^T R_d) [rad-like], body FLU; ~ the rotation vector of R_d^T R when small.
    Compiled (``compiled.relative_rotation`` and ``compiled.attitude_error``, what the law runs)."""
    E, out = np.empty((3, 3)), np.empty(3)
    compiled.relative_rotation(np.asarray(R, dtype=float), np.asarray(R_d, dtype=float), E)
    compiled.attitude_error(E, out)
    return out


def _axis_gain(value: Gain, name: str) -> np.ndarray:
    k = np.broadcast_to(np.asarray(value, dtype=float), (3,)).copy()
    if not np.all(np.isfinite(k) & (k > 0)):
        raise ValueError(f"{name} must be positive and finite (a scalar or three per axis), got {value!r}")
    return k


def _scalar_gain(value: float, name: str) -> float:
    k = float(value)
    if not (math.isfinite(k) and k > 0):
        raise ValueError(f"{name} must be positive and finite, got {value!r}")
    return k


class Geometric(Controller):
    """Lee, Leok and McClamroch's SE(3) tracking law, z up, with flatness feedforward (see the module).

    Gains (``None``: the default of the module docstring, from the model's m and J):

    * ``kx`` [N/m], ``kv`` [N s/m]: position and velocity gains (scalars);
    * ``kR`` [N m/rad], ``kOmega`` [N m s/rad]: attitude and body-rate gains, scalar or per
      body axis (x, y, z).
    """

    name = "geometric"

    def __init__(self, params: VehicleParams, rate_hz: float, *, kx: float | None = None, kv: float | None = None,
                 kR: Gain | None = None, kOmega: Gain | None = None):
        super().__init__(params, rate_hz)
        m = params.mass_kg
        J = np.diag(params.inertia_kg_m2).copy()  # VehicleParams' inertia is diagonal (principal axes)
        wx, zx = POSITION_FREQUENCY_RAD_S, POSITION_DAMPING
        wR, zR = ATTITUDE_FREQUENCY_RAD_S, ATTITUDE_DAMPING
        self.kx = _scalar_gain(m * wx**2 if kx is None else kx, "kx")
        self.kv = _scalar_gain(2.0 * zx * m * wx if kv is None else kv, "kv")
        self.kR = _axis_gain(J * wR**2 if kR is None else kR, "kR")
        self.kOmega = _axis_gain(2.0 * zR * J * wR if kOmega is None else kOmega, "kOmega")
        self.mass = m
        self.inertia_diag = J

    def control(self, state: State, reference: Reference) -> Wrench:
        """The law of the module docstring, compiled (``compiled.geometric_law``)."""
        s = reference.sample
        x = state.vector()
        torque = np.empty(3)
        thrust = compiled.geometric_law(self.mass, self.params.gravity_m_s2, self.inertia_diag, self.kx, self.kv,
                                        self.kR, self.kOmega, x, np.asarray(state.body_rate, dtype=float), s.pos,
                                        s.vel, s.acc, float(s.yaw), reference.body_rate, reference.body_acc, torque)
        return thrust, torque
