"""Rotor allocation: eq. 1.10, its inverse (eq. 2.18), and per-rotor limits.

Rotor numbering and geometry follow eq. 1.10: rotors 1 and 2 on the body y axis
(1 at y = -l, 2 at y = +l), rotors 3 and 4 on the x axis (3 at x = +l, 4 at x = -l);
rotors 1, 2 give a yaw reaction torque -b w^2, rotors 3, 4 give +b w^2::

    [F, tau_x, tau_y, tau_z] = M @ [w1^2, w2^2, w3^2, w4^2]
    M = [[ k,    k,    k,    k  ],
         [-l k,  l k,  0,    0  ],
         [ 0,    0,   -l k,  l k],
         [-b,   -b,    b,    b  ]]

A rotor spins one way only, so each w_i^2 lies in [0, w_max^2] (ERRATA 5).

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
        """Rotor commands within [0, w_max] with the documented priority."""
        W = self.omega_sq_max
        f0_req = thrust / (4 * self.k)
        f0 = min(max(f0_req, 0.0), W)
        dA = torque[0] / (2 * self.l * self.k)
        dB = torque[1] / (2 * self.l * self.k)
        t_req = -torque[2] / (4 * self.b)

        spread = abs(dA) + abs(dB)
        s = 1.0
        tol = 1e-12 * W
        for num, den in ((W, 2 * abs(dA)), (W, 2 * abs(dB)), (2 * f0, spread), (2 * (W - f0), spread)):
            # skips den below tol (a demand that small moves no rotor by more than tol: in denormal floats the
            # ratio itself is noise) and rounding-level excess
            if den > tol and num < s * den * (1.0 - 1e-12):
                s = num / den
        s = max(s, 0.0)
        a, bb = s * abs(dA), s * abs(dB)
        lo = max(a - f0, f0 + bb - W)
        hi = min(W - f0 - a, f0 - bb)
        t = (lo + hi) / 2 if lo > hi else min(max(t_req, lo), hi)

        sq = np.array([f0 - s * dA + t, f0 + s * dA + t, f0 - s * dB - t, f0 + s * dB - t])
        np.clip(sq, 0.0, W, out=sq)
        F, tau = self.wrench(sq)
        return MixerOutput(
            rotor_speed_sq=sq,
            rotor_speed=np.sqrt(sq),
            thrust=F,
            torque=tau,
            thrust_limited=f0 != f0_req,
            roll_pitch_scale=s,
            yaw_limited=abs(t - t_req) > tol,
            rotor_at_min=sq <= tol,
            rotor_at_max=sq >= W - tol,
        )
