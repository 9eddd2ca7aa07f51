"""The in-process closed loop as one compiled flight: ``sitl.batch.run_closed_loop``'s flight, glue gone.

``fly_compiled`` flies the flight ``run_closed_loop`` flies with the same arguments, with the same result, in one
``@njit`` call (``_fly``) instead of a Python loop around the kernels: ``benchmarks/batched.py`` measured that
83-91 % of that loop's tick is Python glue. What is set up once stays in Python and is today's code: the
controller (``registry.make_controller``, its gains read from it), the pipeline and its reference table, the
``World`` (truth plant, wind, sensor biases). The loop then calls the existing kernels (``flightstack.compiled``,
``sitl.physics``) on flat arrays; only the LQG's steady Kalman filter, numpy today (``estimation/hover_kalman.py``,
``kalman.py``), is ported here, and feedback linearization's thrust integrators live in the loop's memory.

**Timing** (``batch.py``'s, tick k at t_k = k T, T the pipeline's integer period [us]): record the true state and
the reference at t_k; stop when the position is not finite, the error exceeds ``LOST_ERROR_M``, or the vehicle
rests on the ground after the first tick; sample the sensors; estimate, predict over one period (delay
compensation on), look up the reference for t_{k+1}, control, mix: the answer to the sample at t_k. With a delay of
d samples the plant then runs [t_k, t_{k+1}] under the answer of tick k - d, under the true hover trim while k < d
(d = 0: this tick's answer at once). A controller singularity (the Euler rate map's) and a plant error (a
non-finite command, or any exception raised in a kernel) end the flight as ``completed=False`` with a reason;
nothing raises out of the kernel.

**Random streams.** The ``World`` is built in Python exactly as ``run_closed_loop`` builds it, so its generator
draws the wind's first gust and the sensor biases at construction, in that order. Every later normal comes from
that same generator, drawn before the flight as one block of ``standard_normal`` in the order the Python loop
consumes them: per tick the sensor sample's draws (``SensorModel``), then, with gusts on, the wind's three
(``Wind.advance``). numpy's ``Generator`` gives the same numbers in one block as call by call
(``tests/sitl/test_compiled_loop.py`` checks it), and the arithmetic on them is the Python code's, operation for
operation (the gust's decay and scale are computed in Python, as ``Wind.advance`` computes them).

**Equality.** Successive, feedback linearization and geometric run the same kernels on the same numbers as
today's loop: their flights are bit for bit today's. The LQG's filter is matrix products in numpy, which calls
BLAS; the port calls the same products through numba's ``np.dot``, which calls BLAS too (scipy's), with the same
association, every elementwise step in numpy's order, and the yaw map's cos and sin from libm as numpy's are here:
on this install its flights are bit for bit today's as well. Where numpy's and scipy's BLAS order a sum
differently, or numpy's sin and cos are not libm's (SIMD builds), they differ in the last bits
(``tests/sitl/test_compiled_loop.py`` then tests the measured tolerance). The position-error check sums its
squares in order where numpy's norm calls BLAS; that can only move a stop by a tick when the error is 5 m to the
last bit. Python's ``q ** 2`` is libm's ``pow``, which is not ``q * q`` in about 0.1 % of cases, so the tilt calls
``pow`` with an exponent that arrives at run time (a constant one LLVM would turn into ``q * q``).

**numba's cache.** Every kernel here is cached (``cache=True``: a sweep's worker processes load them in well
under a second). numba invalidates a cache per source file, and these kernels inline the kernels of
``KERNEL_SOURCES`` (``flightstack/compiled.py``, ``sitl/physics.py``) and freeze constants of ``sitl/layout.py``: a
cache keyed on this file alone would keep running stale machine code after those change. So this file's kernels
get their own cache locator (``_KernelSourcesLocator``, the first numba asks): the same place as numba's own
choice, but the source stamp is the content hash of this file and of every file in ``KERNEL_SOURCES``
(``source_stamp``), so a change to any of them recompiles. Anything else a kernel here uses from another file
is passed in at run time, never read as a global. ``kernels_cached`` and ``warm_up`` are what
``flightstack.process.load_kernels`` takes.
"""

from __future__ import annotations

import hashlib
import math
import os
import time
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import numpy as np
from numba import njit
from numba.core import caching

from flightstack import compiled
from flightstack.compiled import (
    allocate,
    body_rate_from_euler_rate,
    euler_from_quat,
    euler_rate_from_body_rate,
    feedback_lin_law,
    geometric_law,
    lqg_law,
    predict,
    successive_law,
    wrap_angle,
)
from flightstack.control.base import Controller
from flightstack.control.pipeline import ControlPipeline
from flightstack.estimation.direct import DirectEstimator
from flightstack.estimation.hover_kalman import KalmanEstimator
from flightstack.estimation.noise import SensorNoise
from flightstack.model.attitude import singular
from flightstack.params import VehicleParams
from flightstack.trajectory.base import Trajectory
from sitl import layout, physics
from sitl.batch import LOST_ERROR_M, RunResult, check_delay, ticks, vehicle_following, world_at_start
from sitl.environment import Environment
from sitl.layout import AUX_ON_GROUND, AUX_SIZE, CONST_SIZE, STATE_SIZE
from sitl.physics import OK, SAMPLE_SIZE, advance, sample_sensors
from sitl.world import World

# --- numba's cache: this file's kernels are stamped with their dependencies too -----------------------------------

KERNEL_SOURCES = tuple(str(Path(m.__file__).resolve()) for m in (compiled, physics, layout))
"""the source files whose kernels this file's kernels inline, or whose constants they freeze"""


def source_stamp() -> tuple[tuple[str, str], ...]:
    """(file name, SHA-256 of its content) of this file and of every file in ``KERNEL_SOURCES``: the source stamp of
    this file's cached kernels, so that a change to any of them makes numba's index miss."""
    return tuple((os.path.basename(path), hashlib.sha256(Path(path).read_bytes()).hexdigest())
                 for path in (__file__, *KERNEL_SOURCES))


def _cache_impl() -> type:
    """numba's cache implementation base, whose ``_locator_classes`` numba asks in order (renamed in numba 0.61)."""
    impl = getattr(caching, "CacheImpl", None)
    return impl if impl is not None else caching._CacheImpl


class _KernelSourcesLocator(caching._CacheLocator):
    """The cache locator of this file's kernels: wherever numba's own locators would put them (the first that
    accepts the function: ``NUMBA_CACHE_DIR``, the ``__pycache__`` beside this file, the user-wide directory), with
    ``source_stamp`` as the source stamp. Other files' functions are left to numba's locators."""

    def __init__(self, inner: caching._CacheLocator):
        self._inner = inner

    def ensure_cache_path(self) -> None:
        self._inner.ensure_cache_path()

    def get_cache_path(self) -> str:
        return self._inner.get_cache_path()

    def get_disambiguator(self) -> str:
        return self._inner.get_disambiguator()

    def get_source_stamp(self) -> tuple[tuple[str, str], ...]:
        return source_stamp()

    @classmethod
    def from_function(cls, py_func, py_file: str) -> _KernelSourcesLocator | None:
        if not (os.path.exists(py_file) and os.path.samefile(py_file, __file__)):
            return None
        for other in _cache_impl()._locator_classes:
            if other is not cls:
                inner = other.from_function(py_func, py_file)
                if inner is not None:
                    return cls(inner)
        return None


def _register_locator() -> None:
    """Put ``_KernelSourcesLocator`` first in numba's list (a reload of this module replaces the old one)."""
    classes = _cache_impl()._locator_classes
    classes[:] = [c for c in classes if (c.__module__, c.__qualname__) != (__name__, "_KernelSourcesLocator")]
    classes.insert(0, _KernelSourcesLocator)


# The module's one piece of mutable state, by necessity: numba picks a cache's locator when a kernel is decorated,
# from a process-wide list, so the locator has to be in it before the first ``@njit(cache=True)`` below.
_register_locator()


# --- the flat arrays the compiled loop takes ----------------------------------------------------------------------

LAW_SUCCESSIVE, LAW_LQG, LAW_FEEDBACK_LIN, LAW_GEOMETRIC = 0, 1, 2, 3
LAWS = MappingProxyType({"successive": LAW_SUCCESSIVE, "lqg": LAW_LQG, "feedback_lin": LAW_FEEDBACK_LIN,
                         "geometric": LAW_GEOMETRIC})
"""controller name -> the law code ``_fly`` dispatches on"""

# scalars (``vec``): the model's (the predictor's and the laws'), the mixer's, each law's, the filter's, the plant's
V_MASS, V_G, V_PERIOD_S, V_WEIGHT_N, V_LAW_MASS = 0, 1, 2, 3, 4
"""model mass [kg], gravity [m/s^2], control period [s], weight [N] (the hover trim), the law's mass [kg]"""
V_MIX_K, V_MIX_B, V_MIX_ARM, V_MIX_W_SQ_MAX = 5, 6, 7, 8
"""the mixer's k [N s^2], b [N m s^2], arm [m], w_max^2 [rad^2/s^2]"""
V_KX, V_KV, V_KR, V_KOMEGA, V_J_DIAG = 9, 10, 11, 14, 17
"""geometric: k_x [N/m], k_v [N s/m], k_R (3) [N m/rad], k_Omega (3) [N m s/rad], diag J (3) [kg m^2]"""
V_F_MIN, V_THRUST_LO, V_THRUST_HI = 20, 21, 22
"""feedback linearization: the singularity guard's thrust, the thrust range the mixer passes [N]"""
V_KF_DT_S, V_KF_DT_SQ = 23, 24
"""the LQG filter's step [s] and its square [s^2] (``ReferencePoint.moved``)"""
V_PLANT_DT_S, V_GUST_DECAY, V_GUST_SCALE, V_LOST_ERROR_M, V_TWO = 25, 26, 27, 28, 29
"""plant step [s], gust factors a and sigma sqrt(1 - a^2) [N], the lost-control error [m], the tilt's exponent 2"""
V_SIZE = 30

# matrices (``mats``, all 2-D; (1, 1) zeros where a law has no use for one)
M_J, M_J_INV, M_LAW_J, M_LAW_J_INV, M_GAIN_1, M_GAIN_2 = 0, 1, 2, 3, 4, 5
"""the model's J, J^-1 (the predictor's); the law's own J, J^-1; its gains: successive's outer and inner K,
feedback linearization's K, the LQG's K T"""
M_KF_A, M_KF_B, M_KF_K, M_KF_J, M_KF_J_INV = 6, 7, 8, 9, 10
"""the LQG filter's A_d, B_d, stationary gain K and its own J, J^-1 (the yaw map's)"""
M_COUNT = 11

# reference rows (``refs``, one per row of the pipeline's reference table): (pos, vel, euler, euler_rate) first,
# the x of the LQG's reference point and the reference state of its law
R_POS, R_VEL, R_EULER, R_EULER_RATE, R_ACC, R_EULER_ACC, R_JERK, R_SNAP = 0, 3, 6, 9, 12, 15, 18, 21
R_BODY_RATE, R_BODY_ACC, R_TORQUE, R_YAW, R_YAW_RATE, R_YAW_ACC, R_THRUST = 24, 27, 30, 33, 34, 35, 36
R_SIZE = 37

POINT_SIZE = 40
"""the LQG filter's reference point: x (12), x_dot (12), x_ddot (12), u (4) (``kalman.ReferencePoint``)"""

COMPLETED, STOP_NOT_FINITE, STOP_LOST, STOP_GROUND, STOP_SINGULAR, STOP_PLANT, STOP_KERNEL = range(7)
"""how a flight ended (``_fly``'s second result)"""

RAD_TO_DEG = 180.0 / math.pi
"""``math.degrees``'s factor"""


# --- the LQG's steady Kalman filter (estimation/hover_kalman.py, kalman.py), numpy's arithmetic -------------------

@njit(cache=True)
def _yaw_map(J: np.ndarray, J_inv: np.ndarray, yaw: float, out: np.ndarray) -> None:
    """N(psi) = (J W(0, psi)^T) J^-1 (3, 3) into ``out`` (``hover_kalman.yaw_map``; each sum in order, which is
    any order's result for a diagonal J: one term of each is nonzero)."""
    c, s = math.cos(yaw), math.sin(yaw)
    wt = np.zeros((3, 3))  # W(0, psi)^T (``euler_rate_matrix(0.0, yaw).T``: cos 0 = 1 and sin 0 = 0 folded)
    wt[0, 0], wt[0, 1], wt[1, 0], wt[1, 1], wt[2, 2] = c, -s, s, c, 1.0
    jw = np.zeros((3, 3))
    for i in range(3):
        for j in range(3):
            for m in range(3):
                jw[i, j] += J[i, m] * wt[m, j]
    for i in range(3):
        for j in range(3):
            acc = 0.0
            for m in range(3):
                acc += jw[i, m] * J_inv[m, j]
            out[i, j] = acc


@njit(cache=True)
def _input_deviation(wrench: np.ndarray, point: np.ndarray, J: np.ndarray, J_inv: np.ndarray,
                     du: np.ndarray) -> None:
    """delta~u (4,) of ``wrench`` (F [N], tau [N m]) relative to ``point``, the torque in the psi = 0 coordinates
    (``KalmanEstimator.input_deviation``)."""
    N = np.empty((3, 3))
    _yaw_map(J, J_inv, point[8], N)
    v = np.empty(3)
    for i in range(3):
        v[i] = wrench[1 + i] - point[37 + i]
    torque = np.empty(3)
    np.dot(N, v, torque)
    du[0] = wrench[0] - point[36]
    du[1:4] = torque


@njit(cache=True)
def _moved(point: np.ndarray, dt: float, dt_sq: float, out: np.ndarray) -> None:
    """The reference state (12,) ``dt`` [s] later by its own Taylor step, x + x_dot dt + (0.5 x_ddot) dt^2
    (``ReferencePoint.moved``; ``dt_sq`` is Python's ``dt ** 2``)."""
    for i in range(12):
        out[i] = (point[i] + point[12 + i] * dt) + (0.5 * point[24 + i]) * dt_sq


@njit(cache=True)
def _reference_point(row: np.ndarray, point: np.ndarray) -> None:
    """``ReferencePoint.from_reference`` of a reference row into ``point`` (POINT_SIZE)."""
    point[0:12] = row[0:12]
    point[12:15] = row[R_VEL:R_VEL + 3]
    point[15:18] = row[R_ACC:R_ACC + 3]
    point[18:21] = row[R_EULER_RATE:R_EULER_RATE + 3]
    point[21:24] = row[R_EULER_ACC:R_EULER_ACC + 3]
    point[24:27] = row[R_ACC:R_ACC + 3]
    point[27:30] = row[R_JERK:R_JERK + 3]
    point[30:33] = row[R_EULER_ACC:R_EULER_ACC + 3]
    point[33:36] = 0.0
    point[36] = row[R_THRUST]
    point[37:40] = row[R_TORQUE:R_TORQUE + 3]


@njit(cache=True)
def _kf_start(x: np.ndarray, weight_n: float, point: np.ndarray, dev: np.ndarray) -> None:
    """``KalmanEstimator._start``: the filter at the 12-state ``x``, relative to the hover trim there
    (``ReferencePoint.hover``)."""
    point[:] = 0.0
    point[0:3] = x[0:3]
    point[8] = x[8]
    point[36] = weight_n
    for i in range(12):
        dev[i] = x[i] - point[i]
    dev[8] = wrap_angle(dev[8])


@njit(cache=True)
def _kf_time_update(held: np.ndarray, new_row: np.ndarray, vec: np.ndarray, mats: tuple, point: np.ndarray,
                    dev: np.ndarray) -> None:
    """``DeviationKalmanFilter.time_update`` (steady) over one step under the wrench ``held``, re-expressed relative
    to the reference point of ``new_row``, which ``point`` becomes."""
    du, a, b, moved, new = np.empty(4), np.empty(12), np.empty(12), np.empty(12), np.empty(POINT_SIZE)
    _input_deviation(held, point, mats[M_KF_J], mats[M_KF_J_INV], du)
    np.dot(mats[M_KF_A], dev, a)
    np.dot(mats[M_KF_B], du, b)
    _moved(point, vec[V_KF_DT_S], vec[V_KF_DT_SQ], moved)
    _reference_point(new_row, new)
    d = np.empty(12)
    for i in range(12):
        d[i] = moved[i] - new[i]
    d[8] = wrap_angle(d[8])
    for i in range(12):
        dev[i] = (a[i] + b[i]) + d[i]
    point[:] = new


@njit(cache=True)
def _kf_measurement_update(y: np.ndarray, K: np.ndarray, point: np.ndarray, dev: np.ndarray) -> None:
    """``DeviationKalmanFilter.measurement_update`` (steady) with y = (xi, xi_dot, eta) (9,), the yaw innovation
    wrapped."""
    z = np.empty(9)
    for i in range(9):
        z[i] = y[i] - point[i]
    z[8] = dev[8] + wrap_angle(z[8] - dev[8])
    for i in range(9):
        z[i] -= dev[i]
    gain = np.empty(12)
    np.dot(K, z, gain)
    for i in range(12):
        dev[i] += gain[i]


@njit(cache=True)
def _kf_predict(x: np.ndarray, applied: np.ndarray, vec: np.ndarray, mats: tuple, point: np.ndarray,
                out: np.ndarray) -> None:
    """``KalmanEstimator.predict``: the filter's mean one period on under ``applied`` from its estimate ``x``."""
    d, du, a, b = np.empty(12), np.empty(4), np.empty(12), np.empty(12)
    for i in range(12):
        d[i] = x[i] - point[i]
    d[8] = wrap_angle(d[8])
    _input_deviation(applied, point, mats[M_KF_J], mats[M_KF_J_INV], du)
    _moved(point, vec[V_KF_DT_S], vec[V_KF_DT_SQ], out)
    np.dot(mats[M_KF_A], d, a)
    np.dot(mats[M_KF_B], du, b)
    for i in range(12):
        out[i] = (out[i] + a[i]) + b[i]
    out[8] = wrap_angle(out[8])


# --- the estimators: the state the law gets ------------------------------------------------------------------------

@njit(cache=True)
def _measured_state(sample: np.ndarray, x: np.ndarray) -> bool:
    """``state_from_measurement``: the 12-state of a sample into ``x``; False at the Euler rate map's singularity."""
    x[0:3] = sample[6:9]
    x[3:6] = sample[9:12]
    euler_from_quat(sample[12:16], x[6:9])
    return euler_rate_from_body_rate(x[6:9], sample[16:19], x[9:12])


@njit(cache=True)
def _direct_state(compensate: bool, sample: np.ndarray, applied: np.ndarray, vec: np.ndarray, mats: tuple,
                  x: np.ndarray, xp: np.ndarray, wp: np.ndarray) -> bool:
    """``DirectEstimator.estimate`` into ``x``, then with ``compensate`` ``predict_state`` under ``applied`` into
    ``xp`` and its body rate into ``wp`` (else the estimate and the measured body rate); False at the singularity."""
    if not _measured_state(sample, x):
        return False
    if not compensate:
        xp[:] = x
        wp[:] = sample[16:19]
        return True
    if not predict(vec[V_MASS], vec[V_G], mats[M_J], mats[M_J_INV], x, applied[0], applied[1:4], vec[V_PERIOD_S],
                   xp):
        return False
    body_rate_from_euler_rate(xp[6:9], xp[9:12], wp)
    return True


@njit(cache=True)
def _lqg_state(first: bool, compensate: bool, sample: np.ndarray, applied: np.ndarray, older: np.ndarray,
               new_row: np.ndarray, vec: np.ndarray, mats: tuple, point: np.ndarray, dev: np.ndarray, x: np.ndarray,
               xp: np.ndarray) -> bool:
    """``KalmanEstimator.estimate`` into ``x`` (at the ``first`` sample the filter starts at it, else a time update
    under ``older``, the wrench held since the last sample, to ``new_row``'s point first), then with ``compensate``
    its ``predict`` under ``applied`` into ``xp``; False at the singularity (the start's measured state only)."""
    y = np.empty(9)
    y[0:6] = sample[6:12]
    euler_from_quat(sample[12:16], y[6:9])
    if first:
        if not _measured_state(sample, x):
            return False
        _kf_start(x, vec[V_WEIGHT_N], point, dev)
    else:
        _kf_time_update(older, new_row, vec, mats, point, dev)
    _kf_measurement_update(y, mats[M_KF_K], point, dev)
    for i in range(12):
        x[i] = point[i] + dev[i]
    x[8] = wrap_angle(x[8])
    if compensate:
        _kf_predict(x, applied, vec, mats, point, xp)
    else:
        xp[:] = x
    return True


# --- one vehicle tick: estimate, predict, control, mix -------------------------------------------------------------

@njit(cache=True)
def _law(law: int, first: bool, x: np.ndarray, w: np.ndarray, r: np.ndarray, vec: np.ndarray, mats: tuple,
         thrust_state: np.ndarray, torque: np.ndarray) -> float:
    """The controller's ``control`` for the state ``x`` (body rate ``w``) and the reference row ``r``: the thrust
    [N] returned, the torque [N m] into ``torque``."""
    if law == LAW_SUCCESSIVE:
        return successive_law(vec[V_LAW_MASS], vec[V_G], mats[M_LAW_J], mats[M_GAIN_1], mats[M_GAIN_2], x,
                              r[R_POS:R_POS + 3], r[R_VEL:R_VEL + 3], r[R_ACC:R_ACC + 3], r[R_YAW],
                              r[R_EULER_RATE:R_EULER_RATE + 3], r[R_EULER_ACC:R_EULER_ACC + 3], torque)
    if law == LAW_GEOMETRIC:
        return geometric_law(vec[V_LAW_MASS], vec[V_G], vec[V_J_DIAG:V_J_DIAG + 3], vec[V_KX], vec[V_KV],
                             vec[V_KR:V_KR + 3], vec[V_KOMEGA:V_KOMEGA + 3], x, w, r[R_POS:R_POS + 3],
                             r[R_VEL:R_VEL + 3], r[R_ACC:R_ACC + 3], r[R_YAW], r[R_BODY_RATE:R_BODY_RATE + 3],
                             r[R_BODY_ACC:R_BODY_ACC + 3], torque)
    if law == LAW_FEEDBACK_LIN:
        if first:  # the controller's reset: F = m g, F_dot = 0
            thrust_state[0] = vec[V_WEIGHT_N]
            thrust_state[1] = 0.0
        v, u = np.empty(4), np.empty(4)
        return feedback_lin_law(vec[V_LAW_MASS], vec[V_G], mats[M_LAW_J], mats[M_GAIN_1], vec[V_F_MIN],
                                vec[V_PERIOD_S], vec[V_THRUST_LO], vec[V_THRUST_HI], x, thrust_state,
                                r[R_POS:R_POS + 3], r[R_VEL:R_VEL + 3], r[R_ACC:R_ACC + 3], r[R_JERK:R_JERK + 3],
                                r[R_SNAP:R_SNAP + 3], r[R_YAW], r[R_YAW_RATE], r[R_YAW_ACC], torque, v, u)
    return lqg_law(mats[M_GAIN_1], mats[M_LAW_J], mats[M_LAW_J_INV], x, r[0:12], r[R_THRUST],
                   r[R_TORQUE:R_TORQUE + 3], r[R_EULER + 2], torque)


@njit(cache=True)
def _vehicle(law: int, first: bool, compensate: bool, sample: np.ndarray, row_now: np.ndarray,
             row_next: np.ndarray, vec: np.ndarray, mats: tuple, memory: tuple, speed: np.ndarray) -> tuple:
    """``ControlPipeline.tick`` of the sample at t_k, the reference rows at t_k and t_{k+1}: the rotor speeds
    [rad/s] into ``speed``. ``memory``: the wrench applied now and the one before it (F, tau) (4,) each,
    feedback linearization's (F, F_dot), the LQG filter's reference point and deviation, and scratch. Returns
    (True, saturated), or (False, theta [rad]) at the Euler rate map's singularity."""
    applied, older, thrust_state, point, dev, x, xp, wp = memory
    if law == LAW_LQG:
        ok = _lqg_state(first, compensate, sample, applied, older, row_now, vec, mats, point, dev, x, xp)
    else:
        ok = _direct_state(compensate, sample, applied, vec, mats, x, xp, wp)
    if not ok:
        return False, x[7]
    torque, sq = np.empty(3), np.empty(4)
    thrust = _law(law, first, xp, wp, row_next, vec, mats, thrust_state, torque)
    older[:] = applied  # the wrench the filter's next time update runs under
    limited, scale, yaw_limited = allocate(vec[V_MIX_K], vec[V_MIX_B], vec[V_MIX_ARM], vec[V_MIX_W_SQ_MAX], thrust,
                                           torque, sq, speed, applied)
    return True, 1.0 if (limited or scale < 1.0 or yaw_limited) else 0.0


# --- the plant side and the flight ---------------------------------------------------------------------------------

@njit(cache=True)
def _tilt_deg(q1: float, q2: float, two: float) -> float:
    """Tilt of body z from world z [deg] as ``batch.py`` computes it (``two`` = 2.0: Python's ``q ** 2`` is libm's
    ``pow``, not ``q * q``)."""
    return math.acos(max(-1.0, min(1.0, 1.0 - 2.0 * (q1 ** two + q2 ** two)))) * RAD_TO_DEG


@njit(cache=True)
def _stop(k: int, x: np.ndarray, aux: np.ndarray, ref_pos: np.ndarray, lost_m: float) -> int:
    """Why the flight stops at tick k (``batch.py``'s checks, in its order), COMPLETED while it goes on."""
    if not (math.isfinite(x[0]) and math.isfinite(x[1]) and math.isfinite(x[2])):
        return STOP_NOT_FINITE
    dx, dy, dz = x[0] - ref_pos[0], x[1] - ref_pos[1], x[2] - ref_pos[2]
    if math.sqrt(dx * dx + dy * dy + dz * dz) > lost_m:
        return STOP_LOST
    if aux[AUX_ON_GROUND] != 0.0 and k > 0:
        return STOP_GROUND
    return COMPLETED


@njit(cache=True)
def _gust_step(wind: np.ndarray, decay: float, scale: float, normals: np.ndarray) -> None:
    """``Wind.advance``: gust = a gust + (sigma sqrt(1 - a^2)) n, force = mean + gust; ``wind`` is (mean, gust,
    force) (9,) [N], ``normals`` (3,) standard normals (``normal(size=3)`` is 0 + 1 z)."""
    for i in range(3):
        wind[3 + i] = decay * wind[3 + i] + scale * (0.0 + 1.0 * normals[i])
        wind[6 + i] = wind[i] + wind[3 + i]


@njit(cache=True)
def _fly(law: int, n_ticks: int, delay: int, compensate: bool, n_draws: int, gusts: bool, vec: np.ndarray,
         mats: tuple, plant: tuple, sensors: tuple, refs: np.ndarray, ref_index: np.ndarray, log: tuple,
         tilt: np.ndarray, saturated: np.ndarray, failure: np.ndarray) -> tuple:
    """``run_closed_loop``'s flight of ``n_ticks`` ticks (module docstring).

    ``plant``: the state x, aux, constants, wind (mean, gust, force) and the true hover speeds (4,), changed in
    place; ``sensors``: the noises' stds, the gyro and accelerometer biases and all the flight's standard normals,
    ``n_draws`` per sample then 3 for the gust when ``gusts``; ``refs`` the reference rows, ``ref_index`` (n_ticks +
    1,) the row at each tick time. Fills ``log`` (position, rotor speeds, quaternion, command held, answer),
    ``tilt`` and ``saturated`` per tick; returns (ticks flown, how it ended), the singular theta [rad] or the bad
    command into ``failure``."""
    x, aux, consts, wind, hover = plant
    stds, gyro_bias, accel_bias, draws = sensors
    out_pos, out_rotor, out_quat, out_held, out_answer = log
    per_tick = n_draws + (3 if gusts else 0)
    applied = np.zeros(4)
    applied[0] = vec[V_WEIGHT_N]  # the pipeline's first applied wrench: the hover's
    memory = (applied, applied.copy(), np.zeros(2), np.zeros(POINT_SIZE), np.zeros(12), np.empty(12), np.empty(12),
              np.empty(3))
    sample = np.empty(SAMPLE_SIZE)
    for k in range(n_ticks):
        out_pos[k] = x[0:3]
        out_rotor[k] = x[13:17]
        out_quat[k] = x[6:10]
        tilt[k] = _tilt_deg(x[7], x[8], vec[V_TWO])
        stop = _stop(k, x, aux, refs[ref_index[k], R_POS:R_POS + 3], vec[V_LOST_ERROR_M])
        if stop != COMPLETED:
            return k, stop
        j = k * per_tick
        try:
            sample_sensors(x, consts, wind[6:9], aux[AUX_ON_GROUND] != 0.0, stds, draws[j:j + n_draws], gyro_bias,
                           accel_bias, sample)
            ok, value = _vehicle(law, k == 0, compensate, sample, refs[ref_index[k]], refs[ref_index[k + 1]], vec,
                                 mats, memory, out_answer[k])
        except Exception:  # noqa: BLE001 - a kernel that raises (a division by zero) ends the flight, as a reason
            return k, STOP_KERNEL
        if not ok:
            failure[0] = value
            return k, STOP_SINGULAR
        held = out_answer[k - delay] if k >= delay else hover
        out_held[k] = held
        try:
            status = advance(x, aux, held, vec[V_PLANT_DT_S], consts, wind[6:9])
        except Exception:  # noqa: BLE001
            return k, STOP_KERNEL
        if status != OK:
            failure[:] = held
            return k, STOP_PLANT
        if gusts:
            _gust_step(wind, vec[V_GUST_DECAY], vec[V_GUST_SCALE], draws[j + n_draws:j + per_tick])
        saturated[k] = value != 0.0
    return n_ticks, COMPLETED


# --- the flight, set up in Python ----------------------------------------------------------------------------------

def _law_code(ctrl: Controller, pipeline: ControlPipeline) -> int:
    """The law code of ``ctrl``; ValueError naming the option when it was built with one the loop does not fly."""
    name = ctrl.name
    if name not in LAWS:
        raise ValueError(f"fly_compiled: no compiled loop for controller {name!r}; choose one of {', '.join(LAWS)}")
    if name == "lqg":
        if ctrl.kalman != "steady":
            raise ValueError(f"fly_compiled: lqg's kalman={ctrl.kalman!r} is not supported: the compiled loop runs "
                             "the steady filter only (kalman='steady', the default); fly it with run_closed_loop")
        if ctrl.period_usec != pipeline.period_usec:
            raise ValueError(f"fly_compiled: at {ctrl.rate_hz} Hz the LQG filter's period ({ctrl.period_usec} us) "
                             f"is not the loop's ({pipeline.period_usec} us); fly it with run_closed_loop")
        expected = KalmanEstimator
    else:
        for option in ("mass_tau_s", "plant_mass_kg"):
            if getattr(ctrl, option, None) is not None:
                raise ValueError(f"fly_compiled: {name}'s {option}={getattr(ctrl, option)!r} is not supported: the "
                                 "compiled loop reads the measurement directly with the model's mass; fly it with "
                                 "run_closed_loop")
        expected = DirectEstimator
    if type(pipeline.estimator) is not expected:
        raise ValueError(f"fly_compiled: {name}'s estimator {type(pipeline.estimator).__name__} is not supported")
    return LAWS[name]


def _matrix(a) -> np.ndarray:
    """``a`` as the 2-D C-ordered float64 array every matrix of ``mats`` is (one type for numba)."""
    return np.array(a, dtype=float, order="C", ndmin=2)


def _parameters(ctrl: Controller, pipeline: ControlPipeline, world: World, period_us: int) -> tuple:
    """(vec, mats) of the controller, its estimator, the mixer and the plant, each value the one today's code
    uses (``_law_code`` has checked the options)."""
    p, mixer, name = ctrl.params, pipeline.mixer, ctrl.name
    vec = np.zeros(V_SIZE)
    vec[V_MASS], vec[V_G], vec[V_PERIOD_S], vec[V_WEIGHT_N] = p.mass_kg, p.gravity_m_s2, ctrl.period_s, p.weight_n
    vec[V_LAW_MASS] = ctrl.mass if name == "geometric" else p.mass_kg
    vec[V_MIX_K], vec[V_MIX_B], vec[V_MIX_ARM], vec[V_MIX_W_SQ_MAX] = mixer.k, mixer.b, mixer.l, mixer.omega_sq_max
    unused = np.zeros((1, 1))
    mats = [_matrix(p.inertia_kg_m2), _matrix(p.inertia_inv_1_kg_m2)] + [unused] * (M_COUNT - 2)
    if name == "successive":
        mats[M_LAW_J], mats[M_GAIN_1], mats[M_GAIN_2] = ctrl.inertia, ctrl.outer.K, ctrl.inner.K
    elif name == "geometric":
        vec[V_KX], vec[V_KV] = ctrl.kx, ctrl.kv
        vec[V_KR:V_KR + 3], vec[V_KOMEGA:V_KOMEGA + 3] = ctrl.kR, ctrl.kOmega
        vec[V_J_DIAG:V_J_DIAG + 3] = ctrl.inertia_diag
    elif name == "feedback_lin":
        mats[M_LAW_J], mats[M_GAIN_1] = ctrl.inertia, ctrl.K
        vec[V_F_MIN], (vec[V_THRUST_LO], vec[V_THRUST_HI]) = ctrl.f_min, ctrl.thrust_range
    else:
        estimator = pipeline.estimator
        kf = estimator.filter
        Ad, Bd, _ = kf.model(kf.period_usec)
        mats[M_LAW_J], mats[M_LAW_J_INV], mats[M_GAIN_1] = ctrl.inertia, ctrl.inertia_inv, ctrl.KT
        mats[M_KF_A], mats[M_KF_B], mats[M_KF_K] = Ad, Bd, kf.kf.K
        mats[M_KF_J], mats[M_KF_J_INV] = estimator.inertia, estimator.inertia_inv
        vec[V_KF_DT_S] = kf.period_usec * 1e-6
        vec[V_KF_DT_SQ] = vec[V_KF_DT_S] ** 2  # ReferencePoint.moved's dt_s**2 (libm's pow)
    dt = period_us * 1e-6  # Plant.step's
    env = world.plant.env
    decay = math.exp(-dt / env.gust_time_constant_s)  # Wind.advance's
    vec[V_PLANT_DT_S], vec[V_GUST_DECAY], vec[V_GUST_SCALE] = dt, decay, env.gust_std_n * math.sqrt(1.0 - decay * decay)
    vec[V_LOST_ERROR_M], vec[V_TWO] = LOST_ERROR_M, 2.0
    return vec, tuple(_matrix(m) for m in mats)


def _references(pipeline: ControlPipeline, n: int) -> tuple[np.ndarray, np.ndarray]:
    """(refs (rows, R_SIZE), ref_index (n + 1,)): the pipeline's reference table as rows, and the row
    ``ReferenceTable.at`` looks up at each tick time k T, k = 0 .. n."""
    table = pipeline.references
    ref = table.stacked  # the table's one vectorized pass (a second would cost about half a flight)
    s = ref.sample
    columns = (s.pos, s.vel, ref.euler, ref.euler_rate, s.acc, ref.euler_acc, s.jerk, s.snap, ref.body_rate,
               ref.body_acc, ref.torque, s.yaw, s.yaw_rate, s.yaw_acc, ref.thrust)
    refs = np.ascontiguousarray(np.column_stack([np.asarray(c, dtype=float) for c in columns]))
    assert refs.shape[1] == R_SIZE
    times_s = np.arange(n + 1) * pipeline.period_usec * 1e-6
    index = np.clip(np.rint(times_s * table.rate_hz), 0, len(table) - 1).astype(np.int64)
    return refs, index


def _plant_arrays(world: World) -> tuple:
    """The ``plant`` tuple of ``_fly`` (copies: the world is not changed)."""
    plant, wind = world.plant, world.plant.wind
    return (plant.x.copy(), plant.aux.copy(), plant.consts.copy(), np.concatenate([wind.mean, wind.gust, wind.force]),
            np.array(world.held, dtype=float))


def _reason(stop: int, k: int, period_us: int, failure: np.ndarray) -> str:
    """The run's ``reason``, worded as ``run_closed_loop`` words it; a singularity (which raises there) is worded
    as its error, prefixed as ``run_closed_loop`` prefixes a plant error."""
    t = k * period_us * 1e-6
    if stop == COMPLETED:
        return ""
    if stop == STOP_NOT_FINITE:
        return "state is not finite"
    if stop == STOP_LOST:
        return f"position error beyond {LOST_ERROR_M} m at t = {t:.3f} s"
    if stop == STOP_GROUND:
        return f"hit the ground at t = {t:.3f} s"
    if stop == STOP_SINGULAR:
        return f"controller: {singular(float(failure[0]))} at t = {t:.3f} s"
    if stop == STOP_PLANT:
        return f"plant: rotor command must be finite, got {np.array(failure)!r}"
    return f"kernel: an exception was raised in the compiled tick at t = {t:.3f} s"


@dataclass(frozen=True)
class FlightDesign:
    """The part of a flight's set-up that depends on the controller, the trajectory and the loop alone, not on the
    plant, the wind, the noise or the seed: the controller's design, its pipeline and the reference rows. Made once
    by :func:`design_flight`, it flies any number of plants (:func:`fly_designed`; a sweep's runs), each flight the
    one ``fly_compiled`` flies; nothing in it changes in a flight."""

    ctrl: Controller
    pipeline: ControlPipeline
    law: int
    trajectory: Trajectory
    params: VehicleParams
    """the model (the plant is made from it, scaled)"""
    delay_compensation: bool
    n_ticks: int
    refs: np.ndarray
    ref_index: np.ndarray


def design_flight(controller: str, trajectory: Trajectory, params: VehicleParams | None = None, *,
                  rate_hz: float = 250.0, delay_compensation: bool = True, settle_s: float = 3.0,
                  weights: dict | None = None) -> FlightDesign:
    """The controller named ``controller`` designed for ``params`` at ``rate_hz`` (``weights``: make_controller's
    keywords), its pipeline following ``trajectory`` and its reference rows over the flight and ``settle_s`` of
    hover; ValueError for an option the compiled loop does not fly (the LQG's time-varying filter, feedback
    linearization's ``mass_tau_s`` and ``plant_mass_kg``)."""
    model = params if params is not None else VehicleParams()
    ctrl, pipeline = vehicle_following(controller, trajectory, model, rate_hz=rate_hz,
                                       delay_compensation=delay_compensation, settle_s=settle_s, weights=weights)
    law = _law_code(ctrl, pipeline)
    n = ticks(trajectory, settle_s, pipeline.period_usec)
    refs, ref_index = _references(pipeline, n)
    return FlightDesign(ctrl, pipeline, law, trajectory, model, bool(delay_compensation), n, refs, ref_index)


def fly_designed(design: FlightDesign, *, mass_scale: float = 1.0, inertia_scale: float = 1.0,
                 thrust_scale: float = 1.0, rotor_time_scale: float = 1.0, env: Environment | None = None,
                 noise: SensorNoise | None = None, delay_samples: int = 1,
                 seed: int | np.random.SeedSequence = 0) -> RunResult:
    """Fly ``design`` against the truth plant these arguments make (``World``'s), as ``fly_compiled`` does."""
    check_delay(delay_samples)
    ctrl, pipeline, n, refs, ref_index = design.ctrl, design.pipeline, design.n_ticks, design.refs, design.ref_index
    world = world_at_start(design.params, design.trajectory, mass_scale=mass_scale, inertia_scale=inertia_scale,
                           thrust_scale=thrust_scale, rotor_time_scale=rotor_time_scale, env=env, noise=noise,
                           seed=seed)
    period_us = pipeline.period_usec
    vec, mats = _parameters(ctrl, pipeline, world, period_us)
    sensors = world.sensors
    n_draws, gusts = sensors.draws, world.plant.env.gust_std_n != 0
    pos, rotor, quat, held, answer = (np.full((n, k), np.nan) for k in (3, 4, 4, 4, 4))
    tilt, sat, failure = np.zeros(n), np.zeros(n, bool), np.zeros(4)
    wall0 = time.perf_counter()
    draws = sensors.rng.standard_normal(n * (n_draws + (3 if gusts else 0)))  # the loop's normals, in its order
    noises = (sensors.stds, np.array(sensors.gyro_bias, dtype=float),
              np.array(sensors.accel_bias, dtype=float), draws)
    k, stop = _fly(design.law, n, int(delay_samples), design.delay_compensation, n_draws, bool(gusts), vec, mats,
                   _plant_arrays(world), noises, refs, ref_index, (pos, rotor, quat, held, answer), tilt, sat, failure)
    wall = time.perf_counter() - wall0
    m = max(k, 1)
    return RunResult(np.arange(m) * period_us * 1e-6, pos[:m], refs[ref_index[:m], R_POS:R_POS + 3], rotor[:m],
                     held[:m], tilt[:m], quat[:m], sat[:m], np.zeros(m), wall, stop == COMPLETED,
                     _reason(stop, k, period_us, failure))


def fly_compiled(
    controller: str,
    trajectory: Trajectory,
    params: VehicleParams | None = None,
    *,
    rate_hz: float = 250.0,
    mass_scale: float = 1.0,
    inertia_scale: float = 1.0,
    thrust_scale: float = 1.0,
    rotor_time_scale: float = 1.0,
    env: Environment | None = None,
    noise: SensorNoise | None = None,
    delay_compensation: bool = True,
    delay_samples: int = 1,
    seed: int | np.random.SeedSequence = 0,
    settle_s: float = 3.0,
    weights: dict | None = None,
) -> RunResult:
    """``sitl.batch.run_closed_loop`` with the same arguments, flown by one compiled loop: the same flight and
    ``RunResult`` (``step_us`` zeros; ``wall_s`` the flight's, its normals drawn and the loop run). ``weights`` as
    ``run_closed_loop``'s (make_controller's keywords); ValueError for an option the loop does not fly (the LQG's
    time-varying filter, feedback linearization's ``mass_tau_s`` and ``plant_mass_kg``). A controller singularity
    or a plant error is ``completed=False`` with its reason (``run_closed_loop`` raises at a singularity)."""
    design = design_flight(controller, trajectory, params, rate_hz=rate_hz, delay_compensation=delay_compensation,
                           settle_s=settle_s, weights=weights)
    return fly_designed(design, mass_scale=mass_scale, inertia_scale=inertia_scale, thrust_scale=thrust_scale,
                        rotor_time_scale=rotor_time_scale, env=env, noise=noise, delay_samples=delay_samples,
                        seed=seed)


# --- the cache, loaded or filled -----------------------------------------------------------------------------------

def _signature_arguments() -> tuple:
    """Arguments of ``_fly`` with the types ``fly_compiled`` passes (zero ticks: nothing is flown)."""
    one, none = np.zeros((1, 1)), np.zeros((0, 4))
    plant = (np.zeros(STATE_SIZE), np.zeros(AUX_SIZE), np.zeros(CONST_SIZE), np.zeros(9), np.zeros(4))
    sensors = (np.zeros(6), np.zeros(3), np.zeros(3), np.zeros(0))
    log = (np.zeros((0, 3)), none, none.copy(), none.copy(), none.copy())
    return (LAW_SUCCESSIVE, 0, 1, True, 0, False, np.zeros(V_SIZE), tuple(one.copy() for _ in range(M_COUNT)), plant,
            sensors, np.zeros((1, R_SIZE)), np.zeros(1, np.int64), log, np.zeros(0), np.zeros(0, bool), np.zeros(4))


def kernels_cached() -> bool | None:
    """Whether numba's on-disk cache holds the machine code of the flight kernel (for these sources: this file and
    ``KERNEL_SOURCES``) and of the plant it builds (``sitl.physics``) for this CPU, so that :func:`warm_up` loads
    them in well under a second instead of compiling them. None when this numba cannot tell (the check reads the
    dispatcher's cache, which is not public API)."""
    try:
        from numba import typeof

        signature = tuple(typeof(a) for a in _signature_arguments())
        own = _fly._cache.load_overload(signature, _fly.targetctx) is not None
    except Exception:  # noqa: BLE001 - any change of numba's internals means "cannot tell"
        return None
    plant = physics.kernels_cached()
    return None if plant is None else own and plant


def warm_up() -> None:
    """Compile or load the flight kernel now (for every controller: the law is a run-time argument), so that the
    first flight is not slow; for ``flightstack.process.load_kernels(prog, "the compiled flight's kernels",
    kernels_cached(), warm_up)``."""
    physics.warm_up()
    _fly(*_signature_arguments())
