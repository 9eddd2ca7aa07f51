"""The Kalman filter's process noise: Van Loan's Q_d against the integral it stands for.

The filter's model (``flightstack/estimation/kalman.py``) is x_dot = A x + B u + w with w white,
E[w(t) w(s)'] = V delta(t - s) (the Dirac delta, docs/errata.md item 8), entering every state
(the thesis's identity noise matrix). Over a step T the state picks up the noise
int_0^T e^{A (T - r)} w(r) dr, whose covariance is

    Q_d = int_0^T e^{A s} V e^{A' s} ds.

The code computes it by Van Loan's block exponential; here the same integral is computed by
composite Simpson quadrature with ``scipy.linalg.expm`` at every node, and in closed form for
systems small enough to integrate by hand.

Tolerance. Simpson's rule with N sub-intervals of h = T / N errs by at most
T h^4 / 180 max |f''''| on f(s) = e^{A s} V e^{A' s}, and |f''''| <= (2 |A|)^4 |V| e^{2 |A| T}
(|.| the spectral norm). ``simpson_error_bound`` evaluates that bound, and each quadrature test asserts
that it is at least 100 times below the tolerance on the smallest diagonal entry, so that a failure can only
be the code's (on the double integrator's quadratic integrand Simpson is exact). Round-off adds about N eps
(below 1e-12 at N = 2000). Entries are compared on the scale sqrt(Q_ii Q_jj) (correlation units), since the
diagonal spans four orders of magnitude (position 4e-7, Euler rate 4e-3 at the loop period). The two
methods agree to about 1e-13; TOL = 1e-9 leaves room for expm's own error on other platforms and is still
far below what a wrong formula gives (a transposed exponential or a truncated series of A: 1e-2 and more).
"""

import numpy as np
import pytest
import scipy.linalg

from flightstack.control.lqg import LQG
from flightstack.estimation.kalman import ProcessNoise, discrete_process_covariance
from flightstack.params import VehicleParams

RATE_HZ = 250.0
SUBSTEPS = 2000
"""Simpson sub-intervals (even)"""
TOL = 1e-9
"""largest accepted difference, relative to sqrt(Q_ii Q_jj)"""


def simpson_covariance(A: np.ndarray, V: np.ndarray, T: float, n: int = SUBSTEPS) -> np.ndarray:
    """int_0^T e^{A s} V e^{A' s} ds by composite Simpson over n sub-intervals, e^{A s} by expm at each node."""
    s = np.linspace(0.0, T, n + 1)
    weights = np.ones(n + 1)
    weights[1:-1:2], weights[2:-1:2] = 4.0, 2.0
    total = np.zeros_like(V, dtype=float)
    for si, wi in zip(s, weights):
        E = scipy.linalg.expm(A * si)
        total += wi * (E @ V @ E.T)
    return total * (T / n) / 3.0


def simpson_error_bound(A: np.ndarray, V: np.ndarray, T: float, n: int = SUBSTEPS) -> float:
    """Upper bound of Simpson's error on the integrand above, in the spectral norm."""
    a = np.linalg.norm(A, 2)
    return T * (T / n) ** 4 / 180.0 * (2.0 * a) ** 4 * np.linalg.norm(V, 2) * np.exp(2.0 * a * T)


def scaled_difference(Q: np.ndarray, Q_ref: np.ndarray) -> float:
    """max |Q - Q_ref|_ij / sqrt(Q_ref_ii Q_ref_jj)."""
    d = np.sqrt(np.diag(Q_ref))
    return float(np.max(np.abs(Q - Q_ref) / np.outer(d, d)))


@pytest.fixture(scope="module")
def kalman_filter():
    """The LQG's filter at 250 Hz with the default process-noise densities."""
    return LQG(VehicleParams(), RATE_HZ, process_noise=ProcessNoise()).estimator().filter


@pytest.mark.parametrize("steps", [1, 12.5])
def test_van_loan_equals_the_quadrature_of_the_noise_integral_on_the_real_model(kalman_filter, steps):
    """The 12-state model of (2.42) with the default densities, over the loop period and over 50 ms (where
    e^{A T} couples the chain rate -> angle -> velocity -> position strongly): the filter's own Q_d
    (``model``) and ``discrete_process_covariance`` both equal the quadrature."""
    f = kalman_filter
    T = steps * f.period_usec * 1e-6
    Q_ref = simpson_covariance(f.A, f.V, T)
    assert simpson_error_bound(f.A, f.V, T) / np.diag(Q_ref).min() < TOL / 100
    Q = discrete_process_covariance(f.A, f.V, T)
    assert scaled_difference(Q, Q_ref) < TOL
    if steps == 1:
        assert scaled_difference(f.model(f.period_usec)[2], Q_ref) < TOL
    # the coupling is really there: Q_d is not V T
    assert scaled_difference(f.V * T, Q_ref) > 1e-4


@pytest.mark.parametrize("T", [0.004, 0.3, 2.0])
def test_double_integrator_has_the_closed_form(T):
    """x = (position, velocity), white acceleration noise of density q on the velocity only:
    e^{A s} = [[1, s], [0, 1]], so the integrand is q [[s^2, s], [s, 1]] and
    Q_d = q [[T^3/3, T^2/2], [T^2/2, T]]. The swapped product e^{A' s} V e^{A s} would give q [[0, 0], [0, T]]:
    this catches a transposed exponential. Simpson is exact on the quadratic integrand."""
    q = 0.7
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    V = np.diag([0.0, q])
    closed = q * np.array([[T**3 / 3, T**2 / 2], [T**2 / 2, T]])
    Q = discrete_process_covariance(A, V, T)
    assert scaled_difference(Q, closed) < TOL
    assert scaled_difference(simpson_covariance(A, V, T), closed) < TOL  # the quadrature itself is right


@pytest.mark.parametrize("a", [-3.0, 0.5])
def test_first_order_mode_has_the_closed_form(a):
    """x_dot = a x + w, density v: Q_d = v (e^{2 a T} - 1) / (2 a), an exponential that no truncated
    series of A reproduces (the double integrator and the real model are nilpotent)."""
    v, T = 2.0, 0.8
    closed = v * np.expm1(2 * a * T) / (2 * a)
    Q = discrete_process_covariance(np.array([[a]]), np.array([[v]]), T)
    assert Q[0, 0] == pytest.approx(closed, rel=TOL)


def test_a_coupled_stable_system_equals_the_quadrature():
    """A non-normal, non-nilpotent 3-state system with correlated noise (V full, positive definite)."""
    A = np.array([[-0.4, 2.0, 0.0], [-2.0, -0.4, 1.0], [0.0, 0.0, -1.5]])
    L = np.array([[1.0, 0.0, 0.0], [0.3, 0.5, 0.0], [-0.2, 0.4, 0.8]])
    V = L @ L.T
    T = 0.5
    Q_ref = simpson_covariance(A, V, T)
    assert simpson_error_bound(A, V, T) / np.diag(Q_ref).min() < TOL / 100
    assert scaled_difference(discrete_process_covariance(A, V, T), Q_ref) < TOL
