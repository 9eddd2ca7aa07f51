"""The 4th-order chain rule and the inverse-function rule against closed forms."""

import numpy as np

from flightstack.trajectory.chain import compose, inverse_derivatives

T = np.linspace(-1.0, 1.2, 23)


def test_compose_matches_the_derivatives_of_sin_of_exp():
    # y = sin(e^t): with h = e^t every h_k = e^t, f_k = sin^(k)(h)
    h = np.exp(T)
    f = [np.sin(h), np.cos(h), -np.sin(h), -np.cos(h), np.sin(h)]
    y = compose(f, [h] * 5)
    s, c = np.sin(h), np.cos(h)
    expected = [
        s,
        h * c,
        h * c - h**2 * s,
        h * c - 3 * h**2 * s - h**3 * c,
        h * c - 7 * h**2 * s - 6 * h**3 * c + h**4 * s,
    ]
    for got, want in zip(y, expected):
        assert np.allclose(got, want, rtol=1e-12, atol=1e-12)


def test_compose_broadcasts_vector_outer_functions():
    h = [T**2, 2 * T, 2 + 0 * T, 0 * T, 0 * T]  # t^2
    f = [np.stack([np.sin(T**2), T**4], 1)]  # (N, 2): sin(u), u^2 at u = t^2
    u = T**2
    f += [np.stack(c, 1)
          for c in ((np.cos(u), 2 * u), (-np.sin(u), 2 + 0 * u), (-np.cos(u), 0 * u), (np.sin(u), 0 * u))]
    y = compose(f, h)
    assert y[4].shape == (len(T), 2)
    assert np.allclose(y[4][:, 1], 24.0)  # (t^4)'''' = 24
    assert np.allclose(y[2][:, 1], 12 * T**2)


def test_inverse_derivatives_of_exp_are_those_of_log():
    s = np.linspace(0.5, 3.0, 11)  # R = log, S = exp: S_k(R(s)) = s
    R = inverse_derivatives([s, s, s, s])
    assert np.allclose(R[0], 1 / s) and np.allclose(R[1], -1 / s**2)
    assert np.allclose(R[2], 2 / s**3) and np.allclose(R[3], -6 / s**4)
