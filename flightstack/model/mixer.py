"""Rotor allocation: eq. 1.10, its inverse (eq. 2.18), and per-rotor limits.

Rotor numbering and geometry follow eq. 1.10: rotors 1 and 2 on the body y axis
(1 at y = -l, 2 at y = +l), rotors 3 and 4 on the x axis (3 at x = +l, 4 at x = -l);
rotors 1, 2 give a yaw reaction torque -b w^2, rotors 3, 4 give +b w^2::

    [F, tau_x, tau_y, tau_z] = M @ [w1^2, w2^2, w3^2, w4^2]
    M = [[ k,    k,    k,    k  ],
         [-l k,  l k,  0,    0  ],
         [ 0,    0,   -l k,  l k],
         [-b,   -b,    b,    b  ]]

A rotor spins one way only, so each w_i^2 lies in [0, w_max^2] (docs/errata.md item 5).

Saturation priority (``Mixer.allocate``), highest first:

1. collective thrust, clamped to [0, 4 f_max] only if it is itself out of range;
2. roll and pitch torque, scaled down together by the largest factor s in [0, 1]
   for which *some* yaw torque is feasible;
3. yaw torque, moved to the nearest feasible value (given up first).

In pair form, with f0 = F/(4k), dA = tau_x/(2 l k), dB = tau_y/(2 l k) and the yaw
offset t = -tau_z/(4b): w1^2 = f0 - dA + t, w2^2 = f0 + dA + t, w3^2 = f0 - dB - t,
w4^2 = f0 + dB - t. Every bound is linear in s and t, so both steps are closed form.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flightstack import compiled
from flightstack.params import VehicleParams


@dataclass(frozen=True)
class MixerOutput:
    """Rotor commands that respect the per-rotor limits, and what had to give."""

    rotor_speed_sq: np.ndarray
    """w_i^2 [rad^2/s^2], (4,), each in [0, w_max^2]"""
    rotor_speed: np.ndarray
    """w_i [rad/s], (4,)"""
    thrust: float
    """collective thrust the commands produce [N]"""
    torque: np.ndarray
    """body torque the commands produce [N m], body FLU, (3,)"""
    thrust_limited: bool
    """the requested thrust was outside [0, 4 f_max] and was clamped"""
    roll_pitch_scale: float
    """factor applied to the requested roll and pitch torque (1.0: kept)"""
    yaw_limited: bool
    """the requested yaw torque was moved to the nearest feasible value"""
    rotor_at_min: np.ndarray
    """bool (4,): rotor i commanded to 0"""
    rotor_at_max: np.ndarray
    """bool (4,): rotor i commanded to w_max"""

    @property
    def saturated(self) -> bool:
        return self.thrust_limited or self.roll_pitch_scale < 1.0 or self.yaw_limited

    def limits(self) -> list[str]:
        """Which limits bound, highest priority first: 'thrust', 'roll_pitch', 'yaw'."""
        out = []
        if self.thrust_limited:
            out.append("thrust")
        if self.roll_pitch_scale < 1.0:
            out.append("roll_pitch")
        if self.yaw_limited:
            out.append("yaw")
        return out


class Mixer:
    """Eq. 1.10 forward, eq. 2.18 inverse, and the prioritized saturating allocation."""

    def __init__(self, params: VehicleParams):
        k, b, l = params.thrust_coeff_n_s2, params.drag_coeff_nm_s2, params.arm_length_m
        self.k, self.b, self.l = k, b, l
        self.omega_max = params.omega_max_rad_s
        self.omega_sq_max = self.omega_max**2
        self.matrix = np.array(
            [[k, k, k, k], [-l * k, l * k, 0.0, 0.0], [0.0, 0.0, -l * k, l * k], [-b, -b, b, b]]
        )
        f, r, y = 1.0 / (4 * k), 1.0 / (2 * l * k), 1.0 / (4 * b)
        self.inverse = np.array([[f, -r, 0.0, -y], [f, r, 0.0, -y], [f, 0.0, -r, y], [f, 0.0, r, y]])

    def wrench(self, rotor_speed_sq: np.ndarray) -> tuple[float, np.ndarray]:
        """(F [N], tau [N m]) of rotor speeds squared (eq. 1.10)."""
        w = self.matrix @ np.asarray(rotor_speed_sq, dtype=float)
        return float(w[0]), w[1:]

    def rotor_speed_sq(self, thrust: float, torque: np.ndarray) -> np.ndarray:
        """Unconstrained inverse (eq. 2.18); entries may be negative or above w_max^2.

        Broadcasts: thrust (...,) and torque (..., 3) give (..., 4)."""
        torque = np.asarray(torque, dtype=float)
        wrench = np.concatenate([np.broadcast_to(thrust, torque.shape[:-1])[..., None], torque], axis=-1)
        return wrench @ self.inverse.T

    def allocate(self, thrust: float, torque: np.ndarray) -> MixerOutput:
        """Rotor commands within [0, w_max] with the documented priority (compiled: ``compiled.allocate``).

        The roll-pitch scale s is the largest in [0, 1] for which some yaw offset t is feasible; bounds whose
        demand is below 1e-12 w_max^2 (in denormal floats the ratio itself is noise) and rounding-level excess
        are skipped. t is the requested yaw offset moved into [lo, hi], the middle when that is empty."""
        W = self.omega_sq_max
        sq, speed, wrench = np.empty(4), np.empty(4), np.empty(4)
        thrust_limited, s, yaw_limited = compiled.allocate(self.k, self.b, self.l, W, float(thrust),
                                                           np.asarray(torque, dtype=float), sq, speed, wrench)
        tol = 1e-12 * W
        return MixerOutput(
            rotor_speed_sq=sq,
            rotor_speed=speed,
            thrust=float(wrench[0]),
            torque=wrench[1:],
            thrust_limited=thrust_limited,
            roll_pitch_scale=s,
            yaw_limited=yaw_limited,
            rotor_at_min=sq <= tol,
            rotor_at_max=sq >= W - tol,
        )
