"""The vehicle's compiled per-tick kernels: the direct estimate, the one-period predictor, the mixer's
allocation and the control laws that are compiled, each the one implementation its Python wrapper calls.

The design stays in Python (python-control's ZOH and dlqr make the gains, ``control/*.py``); what
runs every tick is here, compiled with numba (``@njit(cache=True)``) on fixed-size float64 arrays
and scalars, the way an embedded target runs generated code. With ``NUMBA_DISABLE_JIT=1`` the same
functions run as plain Python and give the same numbers (``tests/test_compiled.py`` compares the
two over whole flights). They live in one file on purpose, as the plant's do (``sitl/physics.py``):
numba's on-disk cache is invalidated per source file, so a kernel that inlines a kernel of another
file could keep running stale machine code after that other file changed.

Conventions (``docs/frames.md``): world ENU, body FLU, the thesis's Euler angles
eta = (phi, theta, psi) with R = Rx(phi) Ry(theta) Rz(psi) and Omega = W(theta, psi) eta_dot::

    W = [[ cos psi cos th, sin psi, 0],        W_dot eta_dot = [(-sp dpsi ct - cp st dth) dphi + cp dpsi dth,
         [-sin psi cos th, cos psi, 0],                         (-cp dpsi ct + sp st dth) dphi - sp dpsi dth,
         [ sin th,         0,       1]]                          ct dth dphi]

Each kernel's derivation is in the module of its wrapper: ``estimation/direct.py`` (the estimate),
``estimation/base.py`` (the predictor), ``model/mixer.py`` (the allocation), ``control/successive.py``
(its law).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

SINGULAR_COS_THETA = 1e-9
"""|cos theta| below this is the Euler rate map's singularity (``model/attitude.py`` has the same)"""


# --- attitude ----------------------------------------------------------------------------------------------------

@njit(cache=True)
def euler_from_quat(q: np.ndarray, out: np.ndarray) -> None:
    """The thesis Euler angles (phi, theta, psi) of the unit quaternion q = (w, x, y, z) (normalized first)
    into ``out`` (3,), theta in [-pi/2, pi/2] (``model.attitude.euler_from_quat``)."""
    n = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    w, x, y, z = q[0] / n, q[1] / n, q[2] / n, q[3] / n
    r02 = 2.0 * (x * z + w * y)
    out[1] = math.asin(max(-1.0, min(1.0, r02)))
    out[0] = math.atan2(-2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y))
    out[2] = math.atan2(-2.0 * (x * y - w * z), 1.0 - 2.0 * (y * y + z * z))


@njit(cache=True)
def euler_rate_from_body_rate(euler: np.ndarray, body_rate: np.ndarray, out: np.ndarray) -> bool:
    """eta_dot = W^-1 Omega into ``out`` (3,); False (``out`` untouched) at the singularity cos theta ~ 0."""
    theta, psi = euler[1], euler[2]
    ct = math.cos(theta)
    if abs(ct) < SINGULAR_COS_THETA:
        return False
    cp, sp, tt = math.cos(psi), math.sin(psi), math.tan(theta)
    wx, wy, wz = body_rate[0], body_rate[1], body_rate[2]
    out[0] = (cp * wx - sp * wy) / ct
    out[1] = sp * wx + cp * wy
    out[2] = -cp * tt * wx + sp * tt * wy + wz
    return True


@njit(cache=True)
def _rate_map(euler: np.ndarray, euler_rate: np.ndarray) -> tuple:
    """(Omega = W eta_dot, W_dot eta_dot) as two 3-tuples, and (cos theta, sin theta, cos psi, sin psi)."""
    theta, psi = euler[1], euler[2]
    dphi, dtheta, dpsi = euler_rate[0], euler_rate[1], euler_rate[2]
    ct, st, cp, sp = math.cos(theta), math.sin(theta), math.cos(psi), math.sin(psi)
    omega = (cp * ct * dphi + sp * dtheta, -sp * ct * dphi + cp * dtheta, st * dphi + dpsi)
    w_dot_eta_dot = ((-sp * dpsi * ct - cp * st * dtheta) * dphi + cp * dpsi * dtheta,
                     (-cp * dpsi * ct + sp * st * dtheta) * dphi - sp * dpsi * dtheta,
                     ct * dtheta * dphi)
    return omega, w_dot_eta_dot, (ct, st, cp, sp)


@njit(cache=True)
def _gyroscopic(J: np.ndarray, w: tuple) -> tuple:
    """Omega x (J Omega) [N m] as a 3-tuple."""
    hx = J[0, 0] * w[0] + J[0, 1] * w[1] + J[0, 2] * w[2]
    hy = J[1, 0] * w[0] + J[1, 1] * w[1] + J[1, 2] * w[2]
    hz = J[2, 0] * w[0] + J[2, 1] * w[1] + J[2, 2] * w[2]
    return w[1] * hz - w[2] * hy, w[2] * hx - w[0] * hz, w[0] * hy - w[1] * hx


@njit(cache=True)
def body_rate_from_euler_rate(euler: np.ndarray, euler_rate: np.ndarray, out: np.ndarray) -> None:
    """Omega = W(theta, psi) eta_dot into ``out`` (3,)."""
    omega, _, _ = _rate_map(euler, euler_rate)
    out[0], out[1], out[2] = omega


@njit(cache=True)
def wrap_angle(a: float) -> float:
    """``a`` [rad] wrapped to (-pi, pi] (``model.attitude.wrap_angle``)."""
    return math.pi - np.mod(math.pi - a, 2.0 * math.pi)


# --- rotational dynamics (model/dynamics.py) ---------------------------------------------------------------------

@njit(cache=True)
def euler_acc_from_torque(inertia: np.ndarray, inertia_inv: np.ndarray, euler: np.ndarray, euler_rate: np.ndarray,
                          torque: np.ndarray, out: np.ndarray) -> bool:
    """Forward dynamics eta_ddot = W^-1 (J^-1 (tau - Omega x J Omega) - W_dot eta_dot) into ``out`` (3,);
    False at the rate map's singularity."""
    omega, wd, _ = _rate_map(euler, euler_rate)
    gyro = _gyroscopic(inertia, omega)
    nx, ny, nz = torque[0] - gyro[0], torque[1] - gyro[1], torque[2] - gyro[2]
    Ji = inertia_inv
    body_acc = np.empty(3)
    for i in range(3):
        body_acc[i] = Ji[i, 0] * nx + Ji[i, 1] * ny + Ji[i, 2] * nz - wd[i]
    return euler_rate_from_body_rate(euler, body_acc, out)


@njit(cache=True)
def torque_from_euler(inertia: np.ndarray, euler: np.ndarray, euler_rate: np.ndarray, euler_acc: np.ndarray,
                      out: np.ndarray) -> None:
    """Inverse dynamics tau = J (W eta_ddot + W_dot eta_dot) + Omega x J Omega [N m] into ``out`` (3,)."""
    omega, wd, (ct, st, cp, sp) = _rate_map(euler, euler_rate)
    ax, ay, az = euler_acc[0], euler_acc[1], euler_acc[2]
    d = (cp * ct * ax + sp * ay + wd[0], -sp * ct * ax + cp * ay + wd[1], st * ax + az + wd[2])  # Omega_dot
    gyro = _gyroscopic(inertia, omega)
    J = inertia
    for i in range(3):
        out[i] = J[i, 0] * d[0] + J[i, 1] * d[1] + J[i, 2] * d[2] + gyro[i]


# --- the predictor (estimation/base.py) --------------------------------------------------------------------------

@njit(cache=True)
def predict(mass: float, gravity: float, inertia: np.ndarray, inertia_inv: np.ndarray, x: np.ndarray,
            thrust: float, torque: np.ndarray, dt: float, out: np.ndarray) -> bool:
    """The model's 12-state x = (xi, xi_dot, eta, eta_dot) ``dt`` [s] later under the held wrench, by the
    second-order Taylor step with the accelerations at the start, into ``out`` (12,); False at the rate map's
    singularity."""
    phi, theta = x[6], x[7]
    f = thrust / mass
    ax = f * math.sin(theta)
    ay = f * (-math.sin(phi) * math.cos(theta))
    az = f * (math.cos(phi) * math.cos(theta)) - gravity
    eta_acc = np.empty(3)
    if not euler_acc_from_torque(inertia, inertia_inv, x[6:9], x[9:12], torque, eta_acc):
        return False
    h = 0.5 * dt * dt
    out[0] = x[0] + x[3] * dt + ax * h
    out[1] = x[1] + x[4] * dt + ay * h
    out[2] = x[2] + x[5] * dt + az * h
    out[3] = x[3] + ax * dt
    out[4] = x[4] + ay * dt
    out[5] = x[5] + az * dt
    for i in range(3):
        out[6 + i] = x[6 + i] + x[9 + i] * dt + eta_acc[i] * h
        out[9 + i] = x[9 + i] + eta_acc[i] * dt
    return True


# --- the mixer (model/mixer.py) ----------------------------------------------------------------------------------

@njit(cache=True)
def allocate(k: float, b: float, arm: float, w_sq_max: float, thrust: float, torque: np.ndarray,
             out_sq: np.ndarray, out_speed: np.ndarray, out_wrench: np.ndarray) -> tuple[bool, float, bool]:
    """Rotor speeds squared and speeds within [0, w_max] for (thrust [N], torque [N m]) with the mixer's
    priority (thrust, then roll and pitch scaled together, then yaw), into ``out_sq`` and ``out_speed`` (4,)
    and the wrench they produce into ``out_wrench`` (4,) = (F, tau); returns (thrust limited, roll-pitch
    scale, yaw limited)."""
    W = w_sq_max
    f0_req = thrust / (4 * k)
    f0 = min(max(f0_req, 0.0), W)
    dA = torque[0] / (2 * arm * k)
    dB = torque[1] / (2 * arm * k)
    t_req = -torque[2] / (4 * b)
    spread = abs(dA) + abs(dB)
    s = 1.0
    tol = 1e-12 * W
    nums = (W, W, 2 * f0, 2 * (W - f0))
    dens = (2 * abs(dA), 2 * abs(dB), spread, spread)
    for i in range(4):
        # skips den below tol (a demand that small moves no rotor by more than tol) and rounding-level excess
        if dens[i] > tol and nums[i] < s * dens[i] * (1.0 - 1e-12):
            s = nums[i] / dens[i]
    s = max(s, 0.0)
    a, bb = s * abs(dA), s * abs(dB)
    lo = max(a - f0, f0 + bb - W)
    hi = min(W - f0 - a, f0 - bb)
    t = (lo + hi) / 2 if lo > hi else min(max(t_req, lo), hi)
    out_sq[0] = f0 - s * dA + t
    out_sq[1] = f0 + s * dA + t
    out_sq[2] = f0 - s * dB - t
    out_sq[3] = f0 + s * dB - t
    for i in range(4):
        out_sq[i] = min(max(out_sq[i], 0.0), W)
        out_speed[i] = math.sqrt(out_sq[i])
    w1, w2, w3, w4 = out_sq[0], out_sq[1], out_sq[2], out_sq[3]
    out_wrench[0] = k * w1 + k * w2 + k * w3 + k * w4
    out_wrench[1] = -arm * k * w1 + arm * k * w2
    out_wrench[2] = -arm * k * w3 + arm * k * w4
    out_wrench[3] = -b * w1 - b * w2 + b * w3 + b * w4
    return f0 != f0_req, s, abs(t - t_req) > tol


# --- successive linearization (control/successive.py) ------------------------------------------------------------

@njit(cache=True)
def feedforward_minus_gain(feedforward: np.ndarray, gain: np.ndarray, error: np.ndarray, out: np.ndarray) -> None:
    """out = feedforward - gain @ error."""
    for i in range(gain.shape[0]):
        acc = 0.0
        for j in range(gain.shape[1]):
            acc += gain[i, j] * error[j]
        out[i] = feedforward[i] - acc


@njit(cache=True)
def successive_law(mass: float, gravity: float, inertia: np.ndarray, k_outer: np.ndarray, k_inner: np.ndarray,
                   x: np.ndarray, ref_pos: np.ndarray, ref_vel: np.ndarray, ref_acc: np.ndarray, ref_yaw: float,
                   ref_euler_rate: np.ndarray, ref_euler_acc: np.ndarray, out_torque: np.ndarray) -> float:
    """(2.13): r = xi_d'' - K e; (2.2, 2.5, 2.7): F and eta_d that make xi'' = r; (2.17): tau~ = eta_ref'' -
    K_eta e_eta; (2.14): the torque by the exact inverse dynamics into ``out_torque``. Returns F [N]."""
    e = np.empty(6)
    for i in range(3):
        e[2 * i] = x[i] - ref_pos[i]
        e[2 * i + 1] = x[3 + i] - ref_vel[i]
    a = np.empty(3)
    feedforward_minus_gain(ref_acc, k_outer, e, a)  # r
    a[2] += gravity
    thrust = mass * math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
    eta_d = np.empty(3)
    eta_d[0] = math.atan2(-a[1], a[2])
    eta_d[1] = math.atan2(a[0], math.hypot(a[1], a[2]))
    eta_d[2] = ref_yaw
    e_eta = np.empty(6)
    for i in range(3):
        e_eta[2 * i] = wrap_angle(x[6 + i] - eta_d[i])
        e_eta[2 * i + 1] = x[9 + i] - ref_euler_rate[i]
    tau_tilde = np.empty(3)
    feedforward_minus_gain(ref_euler_acc, k_inner, e_eta, tau_tilde)
    torque_from_euler(inertia, x[6:9], x[9:12], tau_tilde, out_torque)
    return thrust


# --- geometric tracking on SE(3) (control/geometric.py) ----------------------------------------------------------

@njit(cache=True)
def rotation_from_euler(phi: float, theta: float, psi: float, out: np.ndarray) -> None:
    """R = Rx(phi) Ry(theta) Rz(psi) (eq. 1.3) into ``out`` (3, 3)."""
    cf, sf, ct, st, cp, sp = math.cos(phi), math.sin(phi), math.cos(theta), math.sin(theta), math.cos(psi), \
        math.sin(psi)
    out[0, 0], out[0, 1], out[0, 2] = ct * cp, -ct * sp, st
    out[1, 0], out[1, 1], out[1, 2] = sf * st * cp + cf * sp, -sf * st * sp + cf * cp, -sf * ct
    out[2, 0], out[2, 1], out[2, 2] = -cf * st * cp + sf * sp, cf * st * sp + sf * cp, cf * ct


@njit(cache=True)
def desired_rotation(force: np.ndarray, yaw: float, out: np.ndarray) -> None:
    """R_d = Rx(phi_d) Ry(theta_d) Rz(yaw) whose body z axis is along ``force``, into ``out`` (3, 3)."""
    phi = math.atan2(-force[1], force[2])
    theta = math.atan2(force[0], math.hypot(force[1], force[2]))
    rotation_from_euler(phi, theta, yaw, out)


@njit(cache=True)
def relative_rotation(R: np.ndarray, R_d: np.ndarray, out: np.ndarray) -> None:
    """E = R_d^T R into ``out`` (3, 3)."""
    for i in range(3):
        for j in range(3):
            out[i, j] = R_d[0, i] * R[0, j] + R_d[1, i] * R[1, j] + R_d[2, i] * R[2, j]


@njit(cache=True)
def attitude_error(E: np.ndarray, out: np.ndarray) -> None:
    """e_R = 1/2 vee(E - E^T) of E = R_d^T R into ``out`` (3,)."""
    out[0] = 0.5 * (E[2, 1] - E[1, 2])
    out[1] = 0.5 * (E[0, 2] - E[2, 0])
    out[2] = 0.5 * (E[1, 0] - E[0, 1])


@njit(cache=True)
def geometric_law(mass: float, gravity: float, inertia_diag: np.ndarray, kx: float, kv: float, kR: np.ndarray,
                  kOmega: np.ndarray, x: np.ndarray, body_rate: np.ndarray, ref_pos: np.ndarray,
                  ref_vel: np.ndarray, ref_acc: np.ndarray, ref_yaw: float, ref_body_rate: np.ndarray,
                  ref_body_acc: np.ndarray, out_torque: np.ndarray) -> float:
    """Lee, Leok and McClamroch's law, z up (derivation in ``control/geometric.py``): the thrust [N] returned,
    the body torque [N m] into ``out_torque``."""
    R, R_d, E = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
    rotation_from_euler(x[6], x[7], x[8], R)
    force = np.empty(3)
    for i in range(3):
        weight = mass * gravity if i == 2 else 0.0
        force[i] = mass * ref_acc[i] + weight - kx * (x[i] - ref_pos[i]) - kv * (x[3 + i] - ref_vel[i])
    thrust = force[0] * R[0, 2] + force[1] * R[1, 2] + force[2] * R[2, 2]
    desired_rotation(force, ref_yaw, R_d)
    relative_rotation(R, R_d, E)
    e_R = np.empty(3)
    attitude_error(E, e_R)
    w = body_rate
    w_d, w_dot_d = np.empty(3), np.empty(3)
    for j in range(3):  # R^T R_d Omega_d = E^T Omega_d
        w_d[j] = ref_body_rate[0] * E[0, j] + ref_body_rate[1] * E[1, j] + ref_body_rate[2] * E[2, j]
        w_dot_d[j] = ref_body_acc[0] * E[0, j] + ref_body_acc[1] * E[1, j] + ref_body_acc[2] * E[2, j]
    J = inertia_diag
    h0, h1, h2 = J[0] * w[0], J[1] * w[1], J[2] * w[2]
    gyro = (w[1] * h2 - w[2] * h1, w[2] * h0 - w[0] * h2, w[0] * h1 - w[1] * h0)
    wxwd = (w[1] * w_d[2] - w[2] * w_d[1], w[2] * w_d[0] - w[0] * w_d[2], w[0] * w_d[1] - w[1] * w_d[0])
    for i in range(3):
        out_torque[i] = (-kR[i] * e_R[i] - kOmega[i] * (w[i] - w_d[i]) + gyro[i]
                         - J[i] * (wxwd[i] - w_dot_d[i]))
    return thrust


# --- Jacobian linearization with LQG: the control law (control/lqg.py) -------------------------------------------

@njit(cache=True)
def lqg_law(KT: np.ndarray, inertia: np.ndarray, inertia_inv: np.ndarray, x: np.ndarray, ref_x: np.ndarray,
            ref_thrust: float, ref_torque: np.ndarray, map_yaw: float, out_torque: np.ndarray) -> float:
    """u = u_ref - K T delta~x (2.40, 2.41) with delta~x = x - x_ref (yaw wrapped); the torque channel back from
    the psi = 0 coordinates, tau = tau_ref + N(map_yaw)^-1 du_tau with N^-1 = J W(0, psi) J^-1 (W(0, psi) is
    orthogonal; ``map_yaw`` is the reference's yaw, 0 gives (2.28) as printed). Returns F [N]; the torque [N m]
    into ``out_torque``."""
    d = np.empty(12)
    for i in range(12):
        d[i] = x[i] - ref_x[i]
    d[8] = wrap_angle(d[8])
    du = np.zeros(4)
    for i in range(4):
        acc = 0.0
        for j in range(12):
            acc += KT[i, j] * d[j]
        du[i] = -acc
    v = np.empty(3)  # J^-1 du_tau
    for i in range(3):
        v[i] = inertia_inv[i, 0] * du[1] + inertia_inv[i, 1] * du[2] + inertia_inv[i, 2] * du[3]
    cp, sp = math.cos(map_yaw), math.sin(map_yaw)
    w = (cp * v[0] + sp * v[1], -sp * v[0] + cp * v[1], v[2])  # W(0, psi) v
    for i in range(3):
        out_torque[i] = ref_torque[i] + inertia[i, 0] * w[0] + inertia[i, 1] * w[1] + inertia[i, 2] * w[2]
    return ref_thrust + du[0]


# --- exact feedback linearization (control/feedback_lin_model.py, control/feedback_lin.py) -----------------------

@njit(cache=True)
def thrust_direction(phi: float, theta: float, out: np.ndarray) -> float:
    """b(phi, theta) = R e_z and its partials into the rows of ``out`` (6, 3): b, b_ph, b_th, b_phph, b_phth,
    b_thth; returns cos theta."""
    sf, cf, st, ct = math.sin(phi), math.cos(phi), math.sin(theta), math.cos(theta)
    out[0, 0], out[0, 1], out[0, 2] = st, -sf * ct, cf * ct
    out[1, 0], out[1, 1], out[1, 2] = 0.0, -cf * ct, -sf * ct
    out[2, 0], out[2, 1], out[2, 2] = ct, sf * st, -cf * st
    out[3, 0], out[3, 1], out[3, 2] = 0.0, sf * ct, -cf * ct
    out[4, 0], out[4, 1], out[4, 2] = 0.0, cf * st, sf * st
    out[5, 0], out[5, 1], out[5, 2] = -st, sf * ct, -cf * ct
    return ct


@njit(cache=True)
def output_derivatives(mass: float, gravity: float, euler: np.ndarray, euler_rate: np.ndarray, thrust: float,
                       thrust_rate: float, direction: np.ndarray, out_acc: np.ndarray, out_jerk: np.ndarray,
                       out_drift: np.ndarray) -> float:
    """xi^(2), xi^(3) and F(x) (4,) of the extended model into the ``out_*`` arrays, b and its partials into
    ``direction`` (6, 3); returns cos theta."""
    ct = thrust_direction(euler[0], euler[1], direction)
    ph_d, th_d = euler_rate[0], euler_rate[1]
    for i in range(3):
        b, b_ph, b_th = direction[0, i], direction[1, i], direction[2, i]
        b_dot = b_ph * ph_d + b_th * th_d
        H = direction[3, i] * (ph_d * ph_d) + direction[4, i] * (2.0 * ph_d * th_d) + direction[5, i] * (th_d * th_d)
        out_acc[i] = thrust / mass * b
        out_jerk[i] = (thrust_rate * b + thrust * b_dot) / mass
        out_drift[i] = (2.0 * thrust_rate * b_dot + thrust * H) / mass
    out_acc[2] -= gravity
    out_drift[3] = 0.0
    return ct


@njit(cache=True)
def solve_decoupling(mass: float, direction: np.ndarray, cos_theta: float, thrust: float, rhs: np.ndarray,
                     out: np.ndarray) -> None:
    """G(x)^-1 rhs in closed form into ``out`` (4,) (``thrust`` and cos theta nonzero)."""
    d0, d1, d2 = rhs[0], rhs[1], rhs[2]
    out[0] = mass * (direction[0, 0] * d0 + direction[0, 1] * d1 + direction[0, 2] * d2)
    out[1] = mass * (direction[1, 0] * d0 + direction[1, 1] * d1 + direction[1, 2] * d2) / (thrust * cos_theta ** 2)
    out[2] = mass * (direction[2, 0] * d0 + direction[2, 1] * d1 + direction[2, 2] * d2) / thrust
    out[3] = rhs[3]


@njit(cache=True)
def feedback_lin_error(mass: float, gravity: float, x: np.ndarray, thrust: float, thrust_rate: float,
                       ref_pos: np.ndarray, ref_vel: np.ndarray, ref_acc: np.ndarray, ref_jerk: np.ndarray,
                       ref_yaw: float, ref_yaw_rate: float, direction: np.ndarray, out_drift: np.ndarray,
                       out_e: np.ndarray) -> float:
    """e (14,) of (2.63) into ``out_e`` (with the model's xi'', xi''' at this state), F(x) into ``out_drift``, b and
    its partials into ``direction``; returns cos theta."""
    acc, jerk = np.empty(3), np.empty(3)
    ct = output_derivatives(mass, gravity, x[6:9], x[9:12], thrust, thrust_rate, direction, acc, jerk, out_drift)
    for i in range(3):
        out_e[i] = x[i] - ref_pos[i]
        out_e[3 + i] = x[3 + i] - ref_vel[i]
        out_e[6 + i] = acc[i] - ref_acc[i]
        out_e[10 + i] = jerk[i] - ref_jerk[i]
    out_e[9] = wrap_angle(x[8] - ref_yaw)
    out_e[13] = x[11] - ref_yaw_rate
    return ct


@njit(cache=True)
def feedback_lin_law(mass: float, gravity: float, inertia: np.ndarray, K: np.ndarray, f_min: float, dt: float,
                     thrust_lo: float, thrust_hi: float, x: np.ndarray, thrust_state: np.ndarray,
                     ref_pos: np.ndarray, ref_vel: np.ndarray, ref_acc: np.ndarray, ref_jerk: np.ndarray,
                     ref_snap: np.ndarray, ref_yaw: float, ref_yaw_rate: float, ref_yaw_acc: float,
                     out_torque: np.ndarray, out_v: np.ndarray, out_u: np.ndarray) -> float:
    """One tick of the law (``control/feedback_lin.py``): v = [xi_d^(4); psi_d''] - K e (2.58), u_new =
    G^-1 (v - F(x)) with the singularity guard max(F, f_min) inside G^-1 (2.65), the torque by the inverse
    dynamics into ``out_torque``, and the thrust integrators F, F_dot (``thrust_state``, advanced in place,
    clamped to [thrust_lo, thrust_hi] with anti-windup). v and u_new into ``out_v``, ``out_u``; returns the
    period's mean thrust [N]."""
    F, F_dot = thrust_state[0], thrust_state[1]
    direction, drift, e = np.empty((6, 3)), np.empty(4), np.empty(14)
    ct = feedback_lin_error(mass, gravity, x, F, F_dot, ref_pos, ref_vel, ref_acc, ref_jerk, ref_yaw, ref_yaw_rate,
                            direction, drift, e)
    feedforward = np.empty(4)
    feedforward[0:3] = ref_snap
    feedforward[3] = ref_yaw_acc
    feedforward_minus_gain(feedforward, K, e, out_v)
    rhs = np.empty(4)
    for i in range(4):
        rhs[i] = out_v[i] - drift[i]
    solve_decoupling(mass, direction, ct, max(F, f_min), rhs, out_u)
    torque_from_euler(inertia, x[6:9], x[9:12], out_u[1:4], out_torque)
    u_f = out_u[0]
    mean = min(max(F + F_dot * dt / 2.0 + u_f * dt * dt / 6.0, thrust_lo), thrust_hi)
    F_next = F + F_dot * dt + u_f * dt * dt / 2.0
    F_dot_next = F_dot + u_f * dt
    if F_next >= thrust_hi:
        F_next, F_dot_next = thrust_hi, min(F_dot_next, 0.0)
    elif F_next <= thrust_lo:
        F_next, F_dot_next = thrust_lo, max(F_dot_next, 0.0)
    thrust_state[0], thrust_state[1] = F_next, F_dot_next
    return mean


def kernels_cached() -> bool | None:
    """Whether numba's on-disk cache holds this file's machine code for this source and CPU (then loading it
    takes well under a second; compiling takes several). One kernel stands for all: the cache of a source file
    is invalidated as a whole. None when this numba cannot tell (the check reads the dispatcher's cache, which
    is not public API)."""
    try:
        from numba import typeof

        args = (1.0, 1.0, 1.0, 1.0, 1.0, np.zeros(3), np.zeros(4), np.zeros(4), np.zeros(4))
        return allocate._cache.load_overload(tuple(typeof(a) for a in args), allocate.targetctx) is not None
    except Exception:  # noqa: BLE001 - any change of numba's internals means "cannot tell"
        return None
