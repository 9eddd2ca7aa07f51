"""Differential flatness: from a flat sample to attitude, thrust, torque and rotor speeds.

Corrected eq. 3.10 (docs/errata.md item 7), derived from eq. 1.5. With the thrust acceleration
a = acc + g e_z (world ENU) the body z axis is a / |a| = [sin th, -sin ph cos th,
cos ph cos th], so, for theta in [-pi/2, pi/2]::

    phi   = atan2(-a_y, a_z)
    theta = atan2(a_x, rho),  rho = sqrt(a_y^2 + a_z^2)
    F     = m |a|

which equals phi = atan(-y_dd / (z_dd + g)), theta = atan(x_dd cos phi / (z_dd + g)),
F = m (z_dd + g) / (cos th cos ph) wherever z_dd + g > 0. With a_dot = jerk and
a_ddot = snap, every derivative below is the quotient rule applied to atan2(N, D):

    d/dt atan2(N, D)     = (N' D - N D') / S,                         S = N^2 + D^2
    d2/dt2 atan2(N, D)   = (N'' D - N D'') / S - (N' D - N D') 2 (N N' + D D') / S^2

Yaw and its derivatives come from the sample. Then Omega = W eta_dot,
Omega_dot = W eta_ddot + W_dot eta_dot, tau exact (see model/dynamics.py) and the
rotor speeds from the inverse mixer (eq. 2.18). No numerical differentiation.
"""

from __future__ import annotations

from types import MappingProxyType

import numpy as np

from flightstack.messages import FlatSample, Reference
from flightstack.model.dynamics import torque_from_euler, torque_thesis_form
from flightstack.model.mixer import Mixer
from flightstack.params import VehicleParams

MIN_THRUST_ACC = 1e-6
"""|(a_y, a_z)| [m/s^2] below this (free fall, or thrust horizontal): attitude singular."""


def _atan2_derivatives(N, Nd, Ndd, D, Dd, Ddd):
    S = N * N + D * D
    num = Nd * D - N * Dd
    rate = num / S
    acc = (Ndd * D - N * Ddd) / S - num * 2.0 * (N * Nd + D * Dd) / (S * S)
    return np.arctan2(N, D), rate, acc


def _norm_derivatives(a: np.ndarray, ad: np.ndarray, add: np.ndarray):
    """|a| and its first two time derivatives along the last axis; derivatives 0 where |a| vanishes."""
    n = np.sqrt((a * a).sum(axis=-1))
    vanishing = n < MIN_THRUST_ACC
    safe = n + vanishing  # 1 added where |a| vanishes, so nothing divides by zero
    nd = (a * ad).sum(axis=-1) / safe * ~vanishing
    ndd = (((ad * ad).sum(axis=-1) + (a * add).sum(axis=-1)) / safe - nd * nd / safe) * ~vanishing
    return n, nd, ndd


def _stack(*components) -> np.ndarray:
    """Components of shape () or (N,) stacked along a new last axis."""
    return np.moveaxis(np.array(components), 0, -1)


TORQUE_MODELS = MappingProxyType({"exact": torque_from_euler, "thesis": torque_thesis_form})
"""``exact``: corrected W and the gyroscopic term (the default); ``thesis``: eq. 1.2 as
printed, for reproducing the thesis's error."""


class FlatnessMap:
    """Maps flat samples to full references for one vehicle (its model, not the truth)."""

    def __init__(self, params: VehicleParams, mixer: Mixer | None = None, torque_model: str = "exact"):
        if torque_model not in TORQUE_MODELS:
            raise ValueError(f"torque_model must be one of {', '.join(TORQUE_MODELS)}, got {torque_model!r}")
        self.params = params
        self.mixer = mixer if mixer is not None else Mixer(params)
        self.inertia = params.inertia_kg_m2
        self._torque = TORQUE_MODELS[torque_model]

    def reference(self, sample: FlatSample) -> Reference:
        """The reference for one sample, or for a stacked series (fields gain a leading axis)."""
        g, m = self.params.gravity_m_s2, self.params.mass_kg
        a = np.asarray(sample.acc, dtype=float) + np.array([0.0, 0.0, g])
        ad = np.asarray(sample.jerk, dtype=float)
        add = np.asarray(sample.snap, dtype=float)
        n, nd, ndd = _norm_derivatives(a, ad, add)
        # rho = |(a_y, a_z)| and its derivatives, for theta = atan2(a_x, rho)
        rho, rho_d, rho_dd = _norm_derivatives(a[..., 1:], ad[..., 1:], add[..., 1:])
        if np.any(rho < MIN_THRUST_ACC):
            t = np.broadcast_to(sample.t, np.shape(rho))[rho < MIN_THRUST_ACC].flat[0]
            raise ValueError(f"thrust vanishes or lies horizontal at t = {t:.6f} s: the Euler angles are singular")
        phi, phi_d, phi_dd = _atan2_derivatives(
            -a[..., 1], -ad[..., 1], -add[..., 1], a[..., 2], ad[..., 2], add[..., 2]
        )
        theta, theta_d, theta_dd = _atan2_derivatives(a[..., 0], ad[..., 0], add[..., 0], rho, rho_d, rho_dd)

        zero = 0.0 * phi  # yaw terms take the samples' shape
        euler = _stack(phi, theta, zero + sample.yaw)
        euler_rate = _stack(phi_d, theta_d, zero + sample.yaw_rate)
        euler_acc = _stack(phi_dd, theta_dd, zero + sample.yaw_acc)
        torque, omega, omega_dot = self._torque(self.inertia, euler, euler_rate, euler_acc)
        thrust = m * n
        sq = self.mixer.rotor_speed_sq(thrust, torque)
        scalar = np.ndim(thrust) == 0
        return Reference(
            sample=sample,
            euler=euler,
            euler_rate=euler_rate,
            euler_acc=euler_acc,
            body_rate=omega,
            body_acc=omega_dot,
            thrust=float(thrust) if scalar else thrust,
            thrust_rate=float(m * nd) if scalar else m * nd,
            thrust_acc=float(m * ndd) if scalar else m * ndd,
            torque=torque,
            rotor_speed_sq=sq,
            rotor_speed=np.sqrt(np.maximum(sq, 0.0)),
        )
