"""Exact feedback linearization with dynamic extension and LQR (thesis 2.3), in discrete time.

**Plant as the controller sees it** (eqs. 1.1, 1.2, corrected: W(theta, psi) and the
gyroscopic term, docs/errata.md items 2-3): xi_ddot = (F/m) R(eta) e_z - g e_z, and eta_ddot is
taken as an input, mapped to the torque by the exact inverse dynamics
tau = J (W eta_ddot + W_dot eta_dot) + Omega x J Omega (``torque_from_euler``, 2.65).

**Dynamic extension (2.62).** The thrust is driven through two integrators,
F' = F_dot, F_dot' = u_f, so the inputs are u_new = (u_f, eta_ddot) and F, F_dot are
states of this controller. With outputs y = (x, y, z, psi) the vector relative degree
is (4, 4, 4, 2), sum 14 = n, and (2.55)::

    [xi^(4); psi^(2)] = F(x) + G(x) u_new,   x = (xi, xi_dot, eta, eta_dot, F, F_dot)

with F(x), G(x) derived in ``feedback_lin_model.py`` (xi^(4) =
(u_f b + 2 F_dot b_dot + F b_ddot) / m, b = R e_z).

**Error system (2.63, 2.64).** e = (e_xi, e_xi', e_xi'', e_psi, e_xi''', e_psi') in the
thesis's order, e^(i) = y^(i) - y_d^(i) (the opposite sign to the thesis's e, so the
feedback below has the minus sign of the other controllers): four chains of
integrators, e' = A e + B v. K comes from ``dlqr`` on its ZOH discretization at the
loop rate (``dlqr_zoh``, weights ``q`` (14,) on e in that order and ``r`` (4,) on v), and
(2.58, 2.65)::

    v     = [xi_d^(4); psi_d^(2)] - K e
    u_new = G(x)^-1 (v - F(x))

xi'' and xi''' of the vehicle in e are the model's, from the measured attitude and
Euler rates and the controller's own F and F_dot (docs/errata.md item 10), never from differencing
measurements. psi errors are wrapped to (-pi, pi].

**Integration of F, F_dot.** Over one period dt with u_f held they are advanced
exactly: F += F_dot dt + u_f dt^2 / 2, F_dot += u_f dt. The plant holds one thrust
over the period (ZOH), so the thrust sent is the period's mean of that quadratic,
F + F_dot dt / 2 + u_f dt^2 / 6 (the velocity change over the period then matches
the controller's continuous F).

**F against the applied thrust.** The mixer changes the collective thrust only when it
leaves [0, 4 f_max] (its first priority; roll, pitch and yaw give way first). So F
stays the thrust actually applied as long as it is kept in that range: when F reaches
a bound it is clamped there and an F_dot pushing outwards is zeroed (anti-windup).
Torque saturation needs nothing: eta and eta_dot are measured, not integrated here.
The pipeline reports the applied wrench to the estimator stage, not to the controller,
so the controller does not rely on it. The F state is the thrust *command*; the true
thrust effect on the vehicle is not measured, so a mass error is not seen by e_xi''
(see ``FeedbackLinearization`` on the steady offset this leaves).

**Singularity (docs/errata.md item 10).** det G = F^2 cos(theta) / m^3: G is singular at F = 0.
Fallback: the F used *inside* G^-1 is max(F, f_min), f_min > 0; near F = 0 this lowers
the attitude gain instead of dividing by zero: |phi''| and |theta''| stay below
m |v - F(x)| / (f_min cos^2 theta), and the translation gets F / f_min of the requested
snap from the tilt (a graceful loss, where holding the last command would leave the
attitude loop open). u_f and F(x) keep the true F. cos(theta) = 0 is the Euler angles' own
singularity, where the estimator already refuses (``euler_rate_from_body_rate``).

**Delay compensation.** The estimator's predictor (``estimation/base.py``) propagates the
measured state by one period under the applied wrench; F and F_dot are already at t_k
(they were advanced when the previous command was made). Under a mass error the
predictor's velocity is off by (F/m - F/m_true) dt, which adds to the steady offset
(``steady_offset`` includes it).

**Reset.** F = m g (hover), F_dot = 0.

**Option beyond docs/errata.md item 10: online mass from the accelerometer** (``mass_tau_s``, off by
default). The estimator stage (``estimation/direct.py``) estimates 1 / m from the IMU's
specific force along body z per newton of the thrust the actuators held at the sample,
low-passed with time constant ``mass_tau_s``; the estimate's ``mass_kg`` replaces the
model's 1 / m in xi'', xi''', F(x), G(x) and the predictor. At rest the
estimate is exact whatever the true thrust, so e_xi'' is the true acceleration error, 0,
and v = 0 forces e_xi = 0: the two thrust integrators then act as integral action on
position. The thesis's simulation had the same through the plant itself: its appendix
feeds the controller the plant's true xi'' and xi''' (A.3.1) and angular acceleration
(A.3.2), which is why it reports that feedback linearization holds position at the end
(docs/thesis.md); the estimate is reported apart from the default. ``mass_tau_s = 1.0`` is the
tested value (``tests/control/test_feedback_lin.py``, and a row of
``python -m benchmarks.closed_loop``); much faster estimates chase the noise of the start
ramp, where the 4 m/s spiral with mass and inertia +50 % needs most of the rotors' thrust.
"""

from __future__ import annotations

import math

import numpy as np

from flightstack import compiled
from flightstack.control.base import Controller, Wrench
from flightstack.control.discretize import DiscreteDesign, dlqr_zoh
from flightstack.estimation.direct import DirectEstimator
from flightstack.messages import Reference, State
from flightstack.params import VehicleParams

N_ERROR = 14
"""dimension of the error system (2.63)"""
ERROR_NAMES = ("e_x", "e_y", "e_z", "e_x'", "e_y'", "e_z'", "e_x''", "e_y''", "e_z''", "e_psi",
               "e_x'''", "e_y'''", "e_z'''", "e_psi'")
"""the order of e in (2.63)"""


def error_system() -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of (2.64): e' = A e + B v, e in ``ERROR_NAMES`` order, v = (v_x, v_y, v_z, v_psi)."""
    A = np.zeros((N_ERROR, N_ERROR))
    I3 = np.eye(3)
    A[0:3, 3:6] = I3        # e_xi'   -> e_xi
    A[3:6, 6:9] = I3        # e_xi''  -> e_xi'
    A[6:9, 10:13] = I3      # e_xi''' -> e_xi''
    A[9, 13] = 1.0          # e_psi'  -> e_psi
    B = np.zeros((N_ERROR, 4))
    B[10:14, :] = np.eye(4)
    return A, B


DEFAULT_Q = (1e6,) * 3 + (5e4,) * 3 + (5e2,) * 3 + (1e3,) + (1.0,) * 3 + (1e2,)
"""weights on e in ``ERROR_NAMES`` order: position [1/m^2], velocity [s^2/m^2], acceleration
[s^4/m^2], yaw [1/rad^2], jerk [s^6/m^2], yaw rate [s^2/rad^2]. With ``DEFAULT_R`` each
translational chain gets (continuous-time) poles -3.2 +- 5.6j and -4.8 +- 1.1j rad/s
(gains 1000, 551, 127, 16.0), yaw -3.4 and -9.4 rad/s."""
DEFAULT_R = (1.0, 1.0, 1.0, 1.0)
"""weights on v = (snap [s^8/m^2] per axis, yaw acceleration [s^4/rad^2])"""

def _thrust_state_element(index: int, doc: str) -> property:
    """A float property reading and writing element ``index`` of the controller's ``_thrust_state`` (F, F_dot)."""

    def get(self) -> float:
        return float(self._thrust_state[index])

    def set_(self, value: float) -> None:
        self._thrust_state[index] = value

    return property(get, set_, doc=doc)


class FeedbackLinearization(Controller):
    """Feedback linearization with dynamic extension (module docstring).

    ``q`` (14,) and ``r`` (4,): diagonal LQR weights on e and v (``DEFAULT_Q``,
    ``DEFAULT_R``). ``f_min`` [N] > 0: the least thrust used inside G^-1 (singularity
    guard); default 10 % of the weight. ``mass_tau_s`` [s] > 0 switches the online mass
    estimate from the accelerometer on, with that filter time constant (module
    docstring); None (default): off, the model's mass throughout (docs/errata.md item 10).
    ``plant_mass_kg`` [kg]: a study option, not a weight: the plant's true mass told to the controller (its
    estimates carry it), so that the acceleration and jerk in e are the plant's own up to the rotors' lag, as
    the thesis's simulation fed them (appendix A.3.1; the true angular acceleration of A.3.2 is not fed here).
    It excludes ``mass_tau_s``; ``sitl reproduce`` flies it to show where the thesis's end-point result
    comes from.

    With the default, a mass error (plant heavier than the model) is not seen by the
    model's e_xi'', so at rest the loop settles where K's position and acceleration
    terms cancel: e_z = -(k_acc / k_pos) (F / m - g), F the thrust that actually holds
    the vehicle, plus the delay predictor's share (it believes the model's acceleration
    F / m - g for one period, so its velocity is off by (F / m - g) dt, weighted by
    k_vel / k_pos): ``steady_offset``.
    """

    name = "feedback_lin"

    def __init__(self, params: VehicleParams, rate_hz: float, *, q=DEFAULT_Q, r=DEFAULT_R,
                 f_min: float | None = None, mass_tau_s: float | None = None, plant_mass_kg: float | None = None):
        super().__init__(params, rate_hz)
        q, r = np.asarray(q, float), np.asarray(r, float)
        if q.shape != (N_ERROR,) or r.shape != (4,):
            raise ValueError(f"q must have {N_ERROR} weights and r 4, got {q.shape} and {r.shape}")
        A, B = error_system()
        self.design: DiscreteDesign = dlqr_zoh(A, B, np.diag(q), np.diag(r), self.period_s)
        self.K = self.design.K
        self.f_min = 0.1 * params.weight_n if f_min is None else float(f_min)
        if not (math.isfinite(self.f_min) and self.f_min > 0):
            raise ValueError(f"f_min must be a positive thrust [N], got {f_min!r}")
        self.thrust_range = (0.0, 4.0 * params.f_max_n)
        """the collective thrust the mixer passes unchanged [N]"""
        if mass_tau_s is not None and not (math.isfinite(mass_tau_s) and mass_tau_s > 0):
            raise ValueError(f"mass_tau_s must be a positive time [s] or None, got {mass_tau_s!r}")
        self.mass_tau_s = mass_tau_s
        """time constant of the online mass estimate [s], None when it is off"""
        if plant_mass_kg is not None and not (math.isfinite(plant_mass_kg) and plant_mass_kg > 0):
            raise ValueError(f"plant_mass_kg must be a positive mass [kg] or None, got {plant_mass_kg!r}")
        if plant_mass_kg is not None and mass_tau_s is not None:
            raise ValueError("plant_mass_kg and mass_tau_s exclude each other: the mass is known or estimated")
        self.plant_mass_kg = plant_mass_kg
        """the plant's mass when a study tells it (``plant_mass_kg``), None otherwise"""
        self.inertia = params.inertia_kg_m2
        self.reset(None)

    def reset(self, state: State | None) -> None:
        """F = m g (hover), F_dot = 0."""
        self._thrust_state = np.array([self.params.weight_n, 0.0])
        """(F [N], F_dot [N/s]), the controller's state (``thrust_n``, ``thrust_rate_n_s``)"""
        self.last_v = np.zeros(4)
        """v of the last tick (for inspection)"""
        self.last_u = np.zeros(4)
        """u_new = (u_f [N/s^2], eta_ddot [rad/s^2]) of the last tick"""

    def estimator(self) -> DirectEstimator:
        """The measurement read directly; with ``mass_tau_s`` the online mass estimate, skipped below ``f_min``."""
        return DirectEstimator(self.params, self.period_s, mass_tau_s=self.mass_tau_s, min_thrust_n=self.f_min,
                               known_mass_kg=self.plant_mass_kg)

    def steady_offset(self, holding_thrust_n: float, delay_compensation: bool = True) -> float:
        """Settled e_z [m] with the model's mass when ``holding_thrust_n`` holds the vehicle at rest (level)."""
        p = self.params
        acc = holding_thrust_n / p.mass_kg - p.gravity_m_s2  # what the model believes
        k = self.K[2]
        dt = self.period_s if delay_compensation else 0.0  # the predictor's model drift over one period
        return -(k[8] * acc + k[5] * acc * dt + k[2] * 0.5 * acc * dt * dt) / k[2]

    def error(self, state: State, reference: Reference) -> np.ndarray:
        """e (14,) in ``ERROR_NAMES`` order, the acceleration and jerk the model's at this state (compiled)."""
        s = reference.sample
        e, direction, drift = np.empty(N_ERROR), np.empty((6, 3)), np.empty(4)
        compiled.feedback_lin_error(_mass(self, state), self.params.gravity_m_s2, state.vector(), self.thrust_n,
                                    self.thrust_rate_n_s, s.pos, s.vel, s.acc, s.jerk, float(s.yaw),
                                    float(s.yaw_rate), direction, drift, e)
        return e

    def control(self, state: State, reference: Reference) -> Wrench:
        """(2.58), (2.65) with the singularity guard, the exact inverse dynamics, and F, F_dot advanced over the
        period (module docstring); compiled (``compiled.feedback_lin_law``). Returns the period's mean thrust."""
        s = reference.sample
        torque, v, u = np.empty(3), np.empty(4), np.empty(4)
        lo, hi = self.thrust_range
        mean = compiled.feedback_lin_law(_mass(self, state), self.params.gravity_m_s2, self.inertia, self.K,
                                         self.f_min, self.period_s, lo, hi, state.vector(), self._thrust_state,
                                         s.pos, s.vel, s.acc, s.jerk, s.snap, float(s.yaw), float(s.yaw_rate),
                                         float(s.yaw_acc), torque, v, u)
        self.last_v, self.last_u = v, u
        return mean, torque

    thrust_n = _thrust_state_element(0, "F [N], controller state: the thrust at the start of the period being "
                                        "commanded")
    thrust_rate_n_s = _thrust_state_element(1, "F_dot [N/s], controller state")


def _mass(controller: Controller, state: State) -> float:
    """The mass [kg] the law uses: the estimate's when it carries one, else the model's."""
    return controller.params.mass_kg if state.mass_kg is None else state.mass_kg
