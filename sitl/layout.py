"""Layouts of the flat float64 vectors that cross into the compiled plant code.

Compiled (numba) functions take a few flat arrays instead of many arguments: each
argument costs dispatch time on every call. The names below index them.

State ``x`` (17,)::

    [0:3]   position p [m], world ENU
    [3:6]   velocity v [m/s], world ENU
    [6:10]  attitude q (w, x, y, z), body FLU -> world ENU
    [10:13] angular velocity Omega [rad/s], body FLU
    [13:17] rotor speeds w_i [rad/s]

Auxiliary state ``aux`` (7,): time since the rotor command changed [s], on-ground flag
(0/1), largest impact speed of the last step [m/s] (-1: none), the held command (4,).
"""

from __future__ import annotations

import numpy as np

from flightstack.params import VehicleParams
from sitl.environment import Environment

POS, VEL, QUAT, RATE, ROTOR = slice(0, 3), slice(3, 6), slice(6, 10), slice(10, 13), slice(13, 17)
STATE_SIZE = 17
BODY_SIZE = 13

AUX_SINCE_CHANGE, AUX_ON_GROUND, AUX_IMPACT = 0, 1, 2
AUX_CMD = slice(3, 7)
AUX_SIZE = 7


def rotor_geometry(params: VehicleParams) -> tuple[np.ndarray, np.ndarray]:
    """(positions (4, 3) [m] in body FLU, yaw-reaction signs (4,)) of rotors 1..4.

    From eqs. 1.7-1.9: tau_x = sum r_y f = l (f2 - f1), tau_y = -sum r_x f = l (f4 - f3),
    tau_z = sum s_i b w_i^2 with s = (-1, -1, +1, +1). A rotor whose reaction torque on
    the body is -b w^2 e_z spins about +e_z (counter-clockwise seen from above).
    """
    l = params.arm_length_m
    positions = np.array([[0.0, -l, 0.0], [0.0, l, 0.0], [l, 0.0, 0.0], [-l, 0.0, 0.0]])
    yaw_sign = np.array([-1.0, -1.0, 1.0, 1.0])
    return positions, yaw_sign


def motor_constants(params: VehicleParams) -> tuple[float, float, float]:
    """(c = b / J_act [1/(rad s)], alpha = T_max / J_act [rad/s^2], k_c [1/s])."""
    J = params.rotor_inertia_kg_m2
    return params.drag_coeff_nm_s2 / J, params.motor_torque_max_nm / J, params.esc_gain_1_s


# constants vector
C_MASS, C_G, C_JXX, C_JYY, C_JZZ = 0, 1, 2, 3, 4
C_DRAG = 5  # 3 entries, world x, y, z [kg/s]
C_K, C_B, C_MC, C_MALPHA, C_KC, C_WMAX = 8, 9, 10, 11, 12, 13
C_POS = 14  # 12 entries: rotor i position (x, y, z) at C_POS + 3 i
C_YAW = 26  # 4 entries: yaw reaction sign of rotor i
C_HMIN, C_GROWTH, C_HMAX = 30, 31, 32
CONST_SIZE = 33


def pack_constants(params: VehicleParams, env: Environment, grid: tuple[float, float, float]) -> np.ndarray:
    positions, yaw_sign = rotor_geometry(params)
    c, alpha, k_c = motor_constants(params)
    out = np.empty(CONST_SIZE)
    out[C_MASS], out[C_G] = params.mass_kg, params.gravity_m_s2
    out[C_JXX], out[C_JYY], out[C_JZZ] = params.inertia_xx_kg_m2, params.inertia_yy_kg_m2, params.inertia_zz_kg_m2
    out[C_DRAG : C_DRAG + 3] = env.drag_kg_s
    out[C_K], out[C_B] = params.thrust_coeff_n_s2, params.drag_coeff_nm_s2
    out[C_MC], out[C_MALPHA], out[C_KC], out[C_WMAX] = c, alpha, k_c, params.omega_max_rad_s
    out[C_POS : C_POS + 12] = positions.ravel()
    out[C_YAW : C_YAW + 4] = yaw_sign
    out[C_HMIN], out[C_GROWTH], out[C_HMAX] = grid
    return out
