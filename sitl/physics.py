"""Compiled truth physics of the plant: motor model, rotor forces, rigid body, integrator.

Everything here is compiled with numba (``cache=True``): the plant evaluates these
functions many times per simulated millisecond, where numpy's per-call overhead on
3-vectors would dominate (see benchmarks/). They live in one file on purpose: numba's
on-disk cache is invalidated per source file, so a kernel that inlines a kernel of
another file could keep running stale machine code after that other file changed.

1. Motor and rotor (eqs. 1.11-1.13)
-----------------------------------

Geometry (``layout.rotor_geometry``): positions and spin senses of eq. 1.10, from which
``plant_wrench`` computes thrust and torque as sum r_i x f_i plus the yaw reactions,
independently of the mixer matrix (tests/sitl/test_rigid_body.py shows the two agree).

Motor (per rotor, speed w >= 0, command w_r held constant over a step, so w_r' = 0)::

    J_act w' = T_mot - b w^2                                        (1.11, 1.12)
    T_mot    = sat_[-T_max, T_max](b w_r^2 + J_act k_c (w_r - w))   (1.13)

Write c = b / J_act, alpha = T_max / J_act, w_max = sqrt(alpha / c), s = c w_max.
Unsaturated, e = w_r - w obeys the Bernoulli equation e' = -A e + c e^2 with
A = 2 c w_r + k_c (1/e then obeys a linear equation), whose solution is::

    e(t) = e0 exp(-A t) / (1 - (c e0 / A) (1 - exp(-A t)))

(the denominator stays >= 1/2 because e0 <= w_r). Saturated high (w below
w_lo = w_r - (alpha - c w_r^2) / k_c) the rotor obeys w' = alpha - c w^2, so
w(t) = w_max tanh(s t + atanh(w0 / w_max)); saturated low (w above
w_hi = w_r + (alpha + c w_r^2) / k_c) it obeys w' = -alpha - c w^2, so
w(t) = w_max tan(atan(w0 / w_max) - s t). Each phase moves monotonically towards w_r,
and a saturated phase ends at w_lo or w_hi, after which the rotor stays unsaturated:
one held command gives at most one switch, at a time found in closed form. The speed
never falls below zero, because w_lo, w_hi and w_r are all >= 0 when reached. With
k_c = 0 the motor never saturates under a held command (T_mot = b w_r^2 <= T_max).

2. Rigid body
-------------

Equations (state layout in ``sitl.layout``; body inertia J diagonal in FLU)::

    p' = v
    m v' = R(q) (0, 0, F) - m g e_z - D v + f_ext
    q' = 1/2 q * (0, Omega)
    J Omega' = tau - Omega x (J Omega)          (Euler's equation, gyroscopic term kept)

F and tau come from the rotor speeds, positions and spin senses
(``plant_wrench``), D is an optional diagonal linear drag [kg/s] on the
ground-relative velocity and f_ext the wind force [N], world ENU. The rotor speeds are
not integrated here: the integrator advances them with their exact solution.
Neglected, as in the thesis: rotor gyroscopic torque, the motor's reaction torque
during rotor acceleration (J_act w'), blade flapping and induced drag.

3. Integration
--------------

One call of :func:`advance` moves the state over ``dt`` in sub-steps. In each
sub-step the rotor speeds follow their exact solution (``rotor_speed_after``:
the ~0.2 ms rotor time constant is resolved exactly at any step size) and the 13 body
states take one classical Runge-Kutta 4 step, with the rotor speeds evaluated exactly
at the stage times t, t + h/2 and t + h. The quaternion is renormalized after every
sub-step.

Why the sub-steps are graded: after a command change the thrust and torques follow
the rotor transient, a near-exponential of rate A = 2 b w / J_act + k_c (up to about
7400 1/s). Runge-Kutta's Simpson-like weights integrate such a forcing well only where
A h is small, and an error there acts like a small change of the rotor lag, which an
open-loop flight amplifies strongly. So the sub-step is set by the time s since the
command last changed: h = min(max(h_min, growth * s), h_max): fine just after a
change, growing geometrically while the transient decays, capped at h_max. The grid is
a deterministic function of the command history, not of error estimates, and halving
(h_min, growth, h_max) halves every step (tests/sitl/test_plant.py does that).

Ground contact is a unilateral constraint at z = 0. A vehicle that reaches z < 0 is put
on the ground (z = 0) with zero velocity and angular velocity and its roll and pitch
levelled, heading kept: an inelastic touchdown on its legs, no sinking and no bounce.
While it rests the body states are held and only the rotors evolve; it lifts off in
the first sub-step in which the upward force exceeds its weight.

4. Sensors
----------

:func:`sample_sensors` is ``sitl/sensors.py``'s sample (its models and defaults are documented
there): the specific force R(q)^T (a + g e_z) from the rigid body's own derivative, the white
noise given as standard normal draws (the generator stays in Python: numba's unboxing of a
numpy Generator costs more than the draws), every sum in the order numpy evaluates the same
expressions, so a sample is bit for bit the one numpy computes (``tests/sitl/test_sensors.py``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from sitl.layout import (
    AUX_CMD,
    AUX_IMPACT,
    AUX_ON_GROUND,
    AUX_SINCE_CHANGE,
    AUX_SIZE,
    BODY_SIZE,
    C_B,
    C_DRAG,
    C_G,
    C_GROWTH,
    C_HMAX,
    C_HMIN,
    C_JXX,
    C_JYY,
    C_JZZ,
    C_K,
    C_KC,
    C_MALPHA,
    C_MASS,
    C_MC,
    C_POS,
    C_WMAX,
    C_YAW,
    CONST_SIZE,
    STATE_SIZE,
)

OK, BAD_COMMAND = 0, 1


# --- 1. motor and rotor ---------------------------------------------------------
@njit(cache=True)
def motor_torque_accel(omega, omega_cmd, c, alpha, k_c):
    """T_mot / J_act [rad/s^2] of eq. 1.13 with w_r' = 0, saturated at +-alpha."""
    demand = c * omega_cmd * omega_cmd + k_c * (omega_cmd - omega)
    return min(max(demand, -alpha), alpha)


@njit(cache=True)
def rotor_accel(omega, omega_cmd, c, alpha, k_c):
    """w' [rad/s^2] of eq. 1.11: (T_mot - b w^2) / J_act."""
    return motor_torque_accel(omega, omega_cmd, c, alpha, k_c) - c * omega * omega


@njit(cache=True)
def _unsaturated(omega0, omega_cmd, t, c, k_c):
    e0 = omega_cmd - omega0
    A = 2.0 * c * omega_cmd + k_c
    x = A * t
    # (1 - exp(-A t)) / A, continuous as A -> 0
    grow = -math.expm1(-x) / A if x > 1e-12 else t
    return omega_cmd - e0 * (1.0 - A * grow) / (1.0 - c * e0 * grow)


@njit(cache=True)
def rotor_speed_after(omega0, omega_cmd, t, c, alpha, k_c):
    """Exact rotor speed [rad/s] after t >= 0 [s] from omega0 >= 0 under a held command.

    ``omega_cmd`` must lie in [0, w_max] (the plant clamps it).
    """
    demand = c * omega_cmd * omega_cmd + k_c * (omega_cmd - omega0)
    if demand > alpha and k_c > 0.0:  # saturated high
        w_max = math.sqrt(alpha / c)
        s = c * w_max
        w_lo = omega_cmd - (alpha - c * omega_cmd * omega_cmd) / k_c
        u0, ul = omega0 / w_max, w_lo / w_max
        # the rotor reaches w_lo at t_sw; with w_r = w_max (w_lo = w_max) never
        arg = (ul - u0) / (1.0 - ul * u0) if ul < 1.0 else 1.0
        t_sw = math.atanh(arg) / s if arg < 1.0 else math.inf
        if t <= t_sw:
            T = math.tanh(s * t)
            return w_max * (T + u0) / (1.0 + T * u0)
        return _unsaturated(w_lo, omega_cmd, t - t_sw, c, k_c)
    if demand < -alpha and k_c > 0.0:  # saturated low (braking)
        w_max = math.sqrt(alpha / c)
        s = c * w_max
        w_hi = omega_cmd + (alpha + c * omega_cmd * omega_cmd) / k_c
        u0, uh = omega0 / w_max, w_hi / w_max
        t_sw = math.atan((u0 - uh) / (1.0 + u0 * uh)) / s
        if t <= t_sw:
            T = math.tan(s * t)
            return w_max * (u0 - T) / (1.0 + u0 * T)
        return _unsaturated(w_hi, omega_cmd, t - t_sw, c, k_c)
    return _unsaturated(omega0, omega_cmd, t, c, k_c)


# --- 2. rigid body --------------------------------------------------------------
@njit(cache=True)
def plant_wrench(omega, consts):
    """(F, tau_x, tau_y, tau_z) of rotor speeds ``omega`` (4,) from the packed geometry."""
    F = 0.0
    tx = 0.0
    ty = 0.0
    tz = 0.0
    k = consts[C_K]
    b = consts[C_B]
    for i in range(4):
        w2 = omega[i] * omega[i]
        f = k * w2
        F += f
        # r_i x (0, 0, f) = (r_y f, -r_x f, 0), plus the yaw reaction s_i b w^2
        tx += consts[C_POS + 3 * i + 1] * f
        ty -= consts[C_POS + 3 * i] * f
        tz += consts[C_YAW + i] * b * w2
    return F, tx, ty, tz


@njit(cache=True)
def body_derivative(x, omega, consts, f_ext, out):
    """Write d/dt of the 13 body states of ``x`` into ``out[:13]`` for rotor speeds ``omega``."""
    F, tx, ty, tz = plant_wrench(omega, consts)
    m = consts[C_MASS]
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    # third column of R(q): the body z axis in the world
    zx = 2.0 * (qx * qz + qw * qy)
    zy = 2.0 * (qy * qz - qw * qx)
    zz = 1.0 - 2.0 * (qx * qx + qy * qy)
    out[0] = x[3]
    out[1] = x[4]
    out[2] = x[5]
    out[3] = (F * zx - consts[C_DRAG] * x[3] + f_ext[0]) / m
    out[4] = (F * zy - consts[C_DRAG + 1] * x[4] + f_ext[1]) / m
    out[5] = (F * zz - consts[C_DRAG + 2] * x[5] + f_ext[2]) / m - consts[C_G]
    wx, wy, wz = x[10], x[11], x[12]
    out[6] = 0.5 * (-qx * wx - qy * wy - qz * wz)
    out[7] = 0.5 * (qw * wx + qy * wz - qz * wy)
    out[8] = 0.5 * (qw * wy - qx * wz + qz * wx)
    out[9] = 0.5 * (qw * wz + qx * wy - qy * wx)
    Jx, Jy, Jz = consts[C_JXX], consts[C_JYY], consts[C_JZZ]
    # J Omega' = tau - Omega x (J Omega)
    out[10] = (tx - (wy * Jz * wz - wz * Jy * wy)) / Jx
    out[11] = (ty - (wz * Jx * wx - wx * Jz * wz)) / Jy
    out[12] = (tz - (wx * Jy * wy - wy * Jx * wx)) / Jz


# --- 3. integration -------------------------------------------------------------
@njit(cache=True)
def _rotors_after(w0, cmd, t, consts, out):
    for i in range(4):
        out[i] = rotor_speed_after(w0[i], cmd[i], t, consts[C_MC], consts[C_MALPHA], consts[C_KC])


@njit(cache=True)
def _touch_down(x):
    """Rest the vehicle on the ground, heading kept; returns the impact speed [m/s]."""
    speed = math.sqrt(x[3] * x[3] + x[4] * x[4] + x[5] * x[5])
    qw, qx, qy, qz = x[6], x[7], x[8], x[9]
    heading = math.atan2(2.0 * (qx * qy + qw * qz), 1.0 - 2.0 * (qy * qy + qz * qz))  # of body x
    x[2] = 0.0
    for i in range(3, 6):
        x[i] = 0.0
    x[6] = math.cos(0.5 * heading)
    x[7] = 0.0
    x[8] = 0.0
    x[9] = math.sin(0.5 * heading)
    for i in range(10, 13):
        x[i] = 0.0
    return speed


@njit(cache=True)
def _rk4_body(x, h, w0, wm, w1, consts, f_ext, k1, k2, k3, k4, xs):
    body_derivative(x, w0, consts, f_ext, k1)
    for i in range(BODY_SIZE):
        xs[i] = x[i] + 0.5 * h * k1[i]
    body_derivative(xs, wm, consts, f_ext, k2)
    for i in range(BODY_SIZE):
        xs[i] = x[i] + 0.5 * h * k2[i]
    body_derivative(xs, wm, consts, f_ext, k3)
    for i in range(BODY_SIZE):
        xs[i] = x[i] + h * k3[i]
    body_derivative(xs, w1, consts, f_ext, k4)
    for i in range(BODY_SIZE):
        x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    n = math.sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9])
    for i in range(6, 10):
        x[i] /= n


@njit(cache=True)
def advance(x, aux, cmd_in, dt, consts, f_ext):
    """Hold rotor command ``cmd_in`` (4,) [rad/s] over ``dt`` [s]; ``x`` and ``aux`` change in place.

    The command is clamped to [0, w_max]; a non-finite command returns BAD_COMMAND and
    changes nothing. ``f_ext`` (3,) is the wind force [N], world ENU, held over the step.
    """
    for i in range(4):
        if not math.isfinite(cmd_in[i]):
            return BAD_COMMAND
    cmd = aux[AUX_CMD]
    changed = False
    for i in range(4):
        c = min(max(cmd_in[i], 0.0), consts[C_WMAX])
        if c != cmd[i]:
            changed = True
        cmd[i] = c
    since_change = 0.0 if changed else aux[AUX_SINCE_CHANGE]
    on_ground = aux[AUX_ON_GROUND] != 0.0
    impact = -1.0
    h_min, growth, h_max = consts[C_HMIN], consts[C_GROWTH], consts[C_HMAX]
    w0 = x[13:17].copy()
    wm = np.empty(4)
    w1 = np.empty(4)
    k1 = np.empty(BODY_SIZE)
    k2 = np.empty(BODY_SIZE)
    k3 = np.empty(BODY_SIZE)
    k4 = np.empty(BODY_SIZE)
    xs = np.empty(BODY_SIZE)
    t = 0.0
    last = False
    while not last:
        h = min(max(h_min, growth * since_change), h_max)
        last = t + h >= dt * (1.0 - 1e-12)
        if last:
            h = dt - t
        _rotors_after(w0, cmd, 0.5 * h, consts, wm)
        _rotors_after(w0, cmd, h, consts, w1)
        if on_ground:
            F, _tx, _ty, _tz = plant_wrench(w0, consts)
            on_ground = F + f_ext[2] <= consts[C_MASS] * consts[C_G]
        if not on_ground:
            _rk4_body(x, h, w0, wm, w1, consts, f_ext, k1, k2, k3, k4, xs)
            if x[2] < 0.0:
                impact = max(impact, _touch_down(x))
                on_ground = True
        for i in range(4):
            w0[i] = w1[i]
        t += h
        since_change += h
    for i in range(4):
        x[13 + i] = w0[i]
    aux[AUX_SINCE_CHANGE] = since_change
    aux[AUX_ON_GROUND] = 1.0 if on_ground else 0.0
    aux[AUX_IMPACT] = impact
    return OK


# --- 4. sensors -------------------------------------------------------------------
SENSOR_NOISES = ("att", "gyro", "accel", "pos", "vel", "rate")
"""the white noises of one sample, in the order they are drawn (3 standard normals each)"""
SAMPLE_GYRO, SAMPLE_ACCEL, SAMPLE_POS, SAMPLE_VEL, SAMPLE_QUAT, SAMPLE_RATE = (
    slice(0, 3), slice(3, 6), slice(6, 9), slice(9, 12), slice(12, 16), slice(16, 19))
SAMPLE_SIZE = 19


@njit(cache=True)
def sample_sensors(x, consts, f_ext, on_ground, stds, draws, gyro_bias, accel_bias, out):
    """One sample of the true state ``x`` into ``out`` (SAMPLE_SIZE): gyro [rad/s] and accelerometer
    (specific force) [m/s^2] body FLU, position [m] and velocity [m/s] world ENU, attitude quaternion
    (w, x, y, z), pose-system body rate [rad/s] FLU.

    ``stds`` (6,) the standard deviations in SENSOR_NOISES order; ``draws`` 3 standard normals for each
    of them that is > 0, in that order (a zero one draws nothing and adds nothing). The accelerometer
    reads R^T (a + g e_z), a = 0 while ``on_ground``; the attitude is perturbed by a small rotation
    dtheta (radians about a body axis): q * (cos |dtheta|/2, sin |dtheta|/2 dtheta/|dtheta|)."""
    noise = np.zeros((6, 3))
    k = 0
    for i in range(6):
        if stds[i] > 0:
            for j in range(3):
                noise[i, j] = 0.0 + stds[i] * draws[k]  # numpy's normal(0, std): loc + scale * z
                k += 1
    acc = np.zeros(BODY_SIZE)
    if not on_ground:
        body_derivative(x, x[13:17], consts, f_ext, acc)
    a0, a1, a2 = acc[3], acc[4], acc[5] + consts[C_G]
    n = math.sqrt(x[6] * x[6] + x[7] * x[7] + x[8] * x[8] + x[9] * x[9])
    w, qx, qy, qz = x[6] / n, x[7] / n, x[8] / n, x[9] / n
    R = ((1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - w * qz), 2 * (qx * qz + w * qy)),
         (2 * (qx * qy + w * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - w * qx)),
         (2 * (qx * qz - w * qy), 2 * (qy * qz + w * qx), 1 - 2 * (qx * qx + qy * qy)))
    for i in range(3):
        force = R[0][i] * a0 + R[1][i] * a1 + R[2][i] * a2
        out[i] = x[10 + i] + gyro_bias[i] + noise[1, i]
        out[3 + i] = force + accel_bias[i] + noise[2, i]
        out[6 + i] = x[i] + noise[3, i]
        out[9 + i] = x[3 + i] + noise[4, i]
        out[16 + i] = x[10 + i] + noise[5, i]
    d = noise[0]
    angle = math.sqrt(d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
    pw, px, py, pz = x[6], x[7], x[8], x[9]
    if angle > 0:
        s = math.sin(angle / 2)
        qw, qx, qy, qz = math.cos(angle / 2), s * d[0] / angle, s * d[1] / angle, s * d[2] / angle
        out[12] = pw * qw - px * qx - py * qy - pz * qz
        out[13] = pw * qx + px * qw + py * qz - pz * qy
        out[14] = pw * qy - px * qz + py * qw + pz * qx
        out[15] = pw * qz + px * qy - py * qx + pz * qw
    else:
        out[12], out[13], out[14], out[15] = pw, px, py, pz


def _warm_up_arguments() -> tuple:
    """Arguments of :func:`advance` with the types the plant passes (a resting vehicle, 1 ms)."""
    x = np.zeros(STATE_SIZE)
    x[6] = 1.0
    return x, np.zeros(AUX_SIZE), np.zeros(4), 1e-3, np.ones(CONST_SIZE), np.zeros(3)


def kernels_cached() -> bool | None:
    """Whether numba's on-disk cache holds the plant's machine code for this source and CPU, so that
    :func:`warm_up` loads it in well under a second instead of compiling for several seconds.

    None when this numba cannot tell (the check reads the dispatcher's cache, which is not
    public API); the caller then says neither."""
    try:
        from numba import typeof

        signature = tuple(typeof(a) for a in _warm_up_arguments())
        return advance._cache.load_overload(signature, advance.targetctx) is not None
    except Exception:  # noqa: BLE001 - any change of numba's internals means "cannot tell"
        return None


def warm_up() -> None:
    """Compile or load the cached machine code now, so the first real step (and sample) is not slow."""
    x, aux, cmd, dt, consts, f_ext = _warm_up_arguments()
    advance(x, aux, cmd, dt, consts, f_ext)
    sample_sensors(x, consts, f_ext, False, np.ones(6), np.zeros(18), np.zeros(3), np.zeros(3), np.empty(SAMPLE_SIZE))
