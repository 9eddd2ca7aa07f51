"""The chain rule carried to the 4th derivative (Faa di Bruno), and inverse-function derivatives.

For y(t) = f(h(t)) with f_k = f^(k)(h(t)) and h_k = h^(k)(t)::

    y'    = f1 h1
    y''   = f2 h1^2 + f1 h2
    y'''  = f3 h1^3 + 3 f2 h1 h2 + f1 h3
    y'''' = f4 h1^4 + 6 f3 h1^2 h2 + f2 (4 h1 h3 + 3 h2^2) + f1 h4

For the inverse R = S^-1 with S_k = S^(k)(R(s)), from S(R(s)) = s::

    R1 = 1 / S1
    R2 = -S2 / S1^3
    R3 = (3 S2^2 - S1 S3) / S1^5
    R4 = (-15 S2^3 + 10 S1 S2 S3 - S1^2 S4) / S1^7

This is how the spline trajectory gets every derivative up to snap analytically
(eqs. 3.8-3.9 carried on): position(rho), rho(arc length), arc length(t).
"""

from __future__ import annotations

import numpy as np


def compose(f: list[np.ndarray], h: list[np.ndarray]) -> list[np.ndarray]:
    """[y, y', y'', y''', y''''] of y = f(h(t)).

    ``f[k]`` is the k-th derivative of the outer function at h(t), shape (N,) or (N, D);
    ``h[k]`` the k-th derivative of the inner function, shape (N,). Orders 0..4.
    """
    h1, h2, h3, h4 = (np.asarray(x)[(...,) + (None,) * (np.ndim(f[1]) - np.ndim(x))] for x in h[1:5])
    f0, f1, f2, f3, f4 = f
    return [
        f0,
        f1 * h1,
        f2 * h1**2 + f1 * h2,
        f3 * h1**3 + 3 * f2 * h1 * h2 + f1 * h3,
        f4 * h1**4 + 6 * f3 * h1**2 * h2 + f2 * (4 * h1 * h3 + 3 * h2**2) + f1 * h4,
    ]


def inverse_derivatives(S: list[np.ndarray]) -> list[np.ndarray]:
    """[R1, R2, R3, R4] of R = S^-1 from [S1, S2, S3, S4] evaluated at R(s)."""
    S1, S2, S3, S4 = S
    return [
        1.0 / S1,
        -S2 / S1**3,
        (3 * S2**2 - S1 * S3) / S1**5,
        (-15 * S2**3 + 10 * S1 * S2 * S3 - S1**2 * S4) / S1**7,
    ]
