"""Typed messages passed between the stages of the stack.

Every field names its unit and frame. Frames are the thesis's: world ENU (x east,
y north, z up, gravity -g along z) and body FLU (x forward, y left, z up). Euler
angles are the thesis's, R_world_body = Rx(phi) Ry(theta) Rz(psi); see docs/frames.md.
Times inside computations are float seconds; ``time_usec`` stamps are integers.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class FlatSample:
    """What a trajectory returns: the flat outputs and their derivatives.

    For one time ``t`` is a float, vectors are (3,) and yaw terms floats. A trajectory
    sampled at N times returns the same fields stacked: ``t`` (N,), vectors (N, 3),
    yaw terms (N,). The flatness map accepts both.
    """

    t: float
    """time [s] since the trajectory's start"""
    pos: np.ndarray
    """position [m], world ENU, (3,)"""
    vel: np.ndarray
    """velocity [m/s], world ENU, (3,)"""
    acc: np.ndarray
    """acceleration [m/s^2], world ENU, (3,)"""
    jerk: np.ndarray
    """jerk [m/s^3], world ENU, (3,)"""
    snap: np.ndarray
    """snap [m/s^4], world ENU, (3,)"""
    yaw: float
    """thesis yaw psi [rad] (about world z, from east)"""
    yaw_rate: float
    """d psi / dt [rad/s]"""
    yaw_acc: float
    """d^2 psi / dt^2 [rad/s^2]"""


@dataclass(frozen=True)
class Reference:
    """A flat sample with everything the flatness map derives from it (eq. 3.10, corrected).

    Shapes as documented for one sample; a stacked ``FlatSample`` of N times gives every
    field a leading axis of N.
    """

    sample: FlatSample
    euler: np.ndarray
    """thesis Euler angles (phi, theta, psi) [rad], (3,)"""
    euler_rate: np.ndarray
    """their time derivative [rad/s], (3,)"""
    euler_acc: np.ndarray
    """their second time derivative [rad/s^2], (3,)"""
    body_rate: np.ndarray
    """angular velocity Omega [rad/s], body FLU, (3,)"""
    body_acc: np.ndarray
    """d Omega / dt [rad/s^2], body FLU, (3,)"""
    thrust: float
    """collective thrust F [N] along body z"""
    thrust_rate: float
    """dF/dt [N/s]"""
    thrust_acc: float
    """d^2F/dt^2 [N/s^2]"""
    torque: np.ndarray
    """body torque tau [N m], body FLU, (3,), exact (gyroscopic term included)"""
    rotor_speed_sq: np.ndarray
    """omega_i^2 [rad^2/s^2] from the unconstrained inverse mixer (2.18), (4,); may be negative"""
    rotor_speed: np.ndarray
    """omega_i [rad/s] = sqrt(max(omega_i^2, 0)), (4,)"""


@dataclass(frozen=True)
class SensorData:
    """One sensor sample as the plant reports it (measured, with noise and bias)."""

    time_usec: int
    """sample time [us] since the simulation's start"""
    gyro: np.ndarray
    """IMU angular rate [rad/s], body FLU, (3,)"""
    accel: np.ndarray
    """IMU specific force [m/s^2], body FLU, (3,) (reads +g along body z at rest)"""
    pos: np.ndarray
    """measured position [m], world ENU, (3,)"""
    vel: np.ndarray
    """measured velocity [m/s], world ENU, (3,)"""
    quat: np.ndarray
    """measured attitude, unit quaternion (w, x, y, z) of R_world_body (ENU <- FLU)"""
    body_rate: np.ndarray
    """measured angular velocity [rad/s], body FLU, (3,) (the pose/twist system's, not the IMU's)"""
    mag: np.ndarray | None = None
    """magnetometer [gauss], body FLU, (3,); None when no new magnetometer sample came with this one"""
    baro: BaroSample | None = None
    """the barometer's sample; None when no new one came with this one"""


@dataclass(frozen=True)
class BaroSample:
    """One barometer sample (the HIL_SENSOR fields ``abs_pressure``, ``pressure_alt``, ``temperature``)."""

    pressure_hpa: float
    """static pressure [hPa]"""
    altitude_m: float
    """pressure altitude [m] above mean sea level (ISA: 101325 Pa at 0 m, 15 C, lapse 6.5 K/km)"""
    temperature_c: float
    """temperature [degC]"""


@dataclass(frozen=True)
class GpsFix:
    """One GPS receiver solution (HIL_GPS on the sitl link)."""

    time_usec: int
    """time [us] since the start at which the receiver measured it (it arrives ``latency`` later)"""
    fix_type: int
    """GPS_FIX_TYPE: 0 no GPS, 1 no fix, 2 2D, 3 3D, ..."""
    lat_deg: float
    """latitude [deg] WGS-84"""
    lon_deg: float
    """longitude [deg] WGS-84"""
    alt_m: float
    """altitude [m] above mean sea level (taken as the ellipsoid height, as ``mission/geodesy.py`` does)"""
    vel: np.ndarray
    """velocity [m/s], world ENU, (3,)"""
    hdop: float
    """horizontal dilution of precision [-]"""
    vdop: float
    """vertical dilution of precision [-]"""
    satellites: int
    """satellites used"""


@dataclass(frozen=True)
class BatteryStatus:
    """The battery as its monitor measures it (BATTERY_STATUS on the sitl link)."""

    time_usec: int
    """time [us] since the start of the measurement"""
    voltage_v: float
    """pack voltage at the terminals [V] (under load: the open-circuit voltage less the internal drop)"""
    current_a: float
    """current drawn [A] (positive discharging)"""
    consumed_mah: float
    """charge drawn since the start [mAh]"""
    consumed_j: float
    """energy drawn since the start [J]"""
    remaining: float
    """state of charge [0..1]"""
    cells: int
    """cells in series"""


@dataclass(frozen=True)
class State:
    """The estimate the controllers see (never the plant's truth)."""

    time_usec: int
    """time [us] the estimate refers to"""
    pos: np.ndarray
    """position [m], world ENU, (3,)"""
    vel: np.ndarray
    """velocity [m/s], world ENU, (3,)"""
    euler: np.ndarray
    """thesis Euler angles (phi, theta, psi) [rad], R_world_body = Rx Ry Rz, (3,)"""
    euler_rate: np.ndarray
    """their time derivative [rad/s], (3,)"""
    body_rate: np.ndarray
    """angular velocity Omega [rad/s], body FLU, (3,) (= W(theta, psi) euler_rate)"""
    mass_kg: float | None = None
    """the vehicle's mass [kg] as estimated online (``estimation/direct.py``), None: the model's"""

    def vector(self) -> np.ndarray:
        """x = (xi, xi_dot, eta, eta_dot) (12,), the state the controllers' models and kernels take."""
        return np.concatenate([self.pos, self.vel, self.euler, self.euler_rate])


@dataclass(frozen=True)
class Command:
    """What the controller sends to the actuators for one control period."""

    time_usec: int
    """time [us] from which the command is applied (held until the next one)"""
    thrust: float
    """collective thrust [N] the rotor commands produce (after the mixer's limits)"""
    torque: np.ndarray
    """body torque [N m], body FLU, (3,), that the rotor commands produce"""
    rotor_speed: np.ndarray
    """rotor speed commands omega_i [rad/s], (4,), each within [0, omega_max]"""
    saturated: bool
    """the mixer had to clamp or scale the request"""
