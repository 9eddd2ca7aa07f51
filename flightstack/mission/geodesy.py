"""WGS-84 geodetic coordinates <-> a local ENU tangent frame about a home point.

Geodetic points are ``(lat, lon, alt)``: latitude and longitude in degrees (WGS-84),
altitude in metres above the ellipsoid (for the short distances of a mission the
difference between ellipsoid height and altitude above mean sea level is a constant
offset, the geoid height, that cancels in ENU; we take MAVLink's AMSL altitudes as
ellipsoid heights). ENU points are ``(x east, y north, z up)`` in metres, in the plane
tangent to the ellipsoid at the home point, with the origin at home: the world frame of
the stack (docs/frames.md). Every function is vectorized over the leading axes of its
``(..., 3)`` point arrays; ``home`` is one ``(lat, lon, alt)`` point.

Forward (geodetic -> ECEF), with a = 6378137 m, f = 1/298.257223563, e^2 = f (2 - f),
N(phi) = a / sqrt(1 - e^2 sin^2 phi) the prime-vertical radius of curvature::

    X = (N + h) cos phi cos lambda
    Y = (N + h) cos phi sin lambda
    Z = (N (1 - e^2) + h) sin phi

ECEF -> ENU about home (phi0, lambda0, h0) with ECEF position r0 rotates the offset
d = r - r0 into the local axes::

    [e]   [ -sin l0           cos l0           0      ] [dX]
    [n] = [ -sin p0 cos l0   -sin p0 sin l0    cos p0 ] [dY]
    [u]   [  cos p0 cos l0    cos p0 sin l0    sin p0 ] [dZ]

The inverse ENU -> ECEF is r = r0 + R^T (e, n, u) (R is orthonormal), and ECEF ->
geodetic is Heikkinen's closed form (1982), exact up to rounding, with b = a (1 - f),
e'^2 = (a^2 - b^2) / b^2, p = sqrt(X^2 + Y^2)::

    F  = 54 b^2 Z^2
    G  = p^2 + (1 - e^2) Z^2 - e^2 (a^2 - b^2)
    c  = e^4 F p^2 / G^3
    s  = cbrt(1 + c + sqrt(c^2 + 2 c))
    P  = F / (3 (s + 1/s + 1)^2 G^2)
    Q  = sqrt(1 + 2 e^4 P)
    r0 = -P e^2 p / (1 + Q) + sqrt(a^2 / 2 (1 + 1/Q) - P (1 - e^2) Z^2 / (Q (1 + Q)) - P p^2 / 2)
    U  = sqrt((p - e^2 r0)^2 + Z^2)
    V  = sqrt((p - e^2 r0)^2 + (1 - e^2) Z^2)
    z0 = b^2 Z / (a V)
    h  = U (1 - b^2 / (a V))
    phi = atan2(Z + e'^2 z0, p),  lambda = atan2(Y, X)

It is valid for every point farther than about 43 km from the Earth's centre (G > 0),
poles included; a round trip near the surface is exact to well below a micrometre.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

WGS84_A_M = 6378137.0
"""WGS-84 semi-major axis a [m]"""
WGS84_F = 1.0 / 298.257223563
"""WGS-84 flattening f [-]"""
WGS84_B_M = WGS84_A_M * (1.0 - WGS84_F)
"""WGS-84 semi-minor axis b [m]"""
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
"""first eccentricity squared e^2 [-]"""
WGS84_EP2 = WGS84_E2 / (1.0 - WGS84_E2)
"""second eccentricity squared e'^2 = (a^2 - b^2) / b^2 [-]"""

Geodetic = tuple[float, float, float]
"""a geodetic point (lat [deg], lon [deg], alt [m])"""


def _points(a: ArrayLike, what: str) -> np.ndarray:
    arr = np.asarray(a, dtype=float)
    if arr.ndim == 0 or arr.shape[-1] != 3:
        raise ValueError(f"{what} must have shape (..., 3), got {arr.shape}")
    return arr


def prime_vertical_radius_m(lat_deg: ArrayLike) -> np.ndarray:
    """N(phi) = a / sqrt(1 - e^2 sin^2 phi) [m] at geodetic latitude ``lat_deg`` [deg]."""
    s = np.sin(np.radians(np.asarray(lat_deg, dtype=float)))
    return WGS84_A_M / np.sqrt(1.0 - WGS84_E2 * s * s)


def meridian_radius_m(lat_deg: ArrayLike) -> np.ndarray:
    """M(phi) = a (1 - e^2) / (1 - e^2 sin^2 phi)^(3/2) [m], the north-south radius of curvature."""
    s = np.sin(np.radians(np.asarray(lat_deg, dtype=float)))
    return WGS84_A_M * (1.0 - WGS84_E2) / (1.0 - WGS84_E2 * s * s) ** 1.5


def geodetic_to_ecef(lla: ArrayLike) -> np.ndarray:
    """ECEF position [m], (..., 3), of geodetic points ``lla`` (..., 3) = (lat [deg], lon [deg], alt [m])."""
    p = _points(lla, "geodetic points")
    lat, lon, h = np.radians(p[..., 0]), np.radians(p[..., 1]), p[..., 2]
    n = prime_vertical_radius_m(p[..., 0])
    cl = np.cos(lat)
    return np.stack(
        [(n + h) * cl * np.cos(lon), (n + h) * cl * np.sin(lon), (n * (1.0 - WGS84_E2) + h) * np.sin(lat)],
        axis=-1,
    )


def ecef_to_geodetic(xyz: ArrayLike) -> np.ndarray:
    """Geodetic points (..., 3) = (lat [deg], lon [deg], alt [m]) of ECEF positions ``xyz`` [m] (Heikkinen)."""
    r = _points(xyz, "ECEF points")
    x, y, z = r[..., 0], r[..., 1], r[..., 2]
    a, b, e2 = WGS84_A_M, WGS84_B_M, WGS84_E2
    a2, b2 = a * a, b * b
    p2 = x * x + y * y
    p = np.sqrt(p2)
    z2 = z * z
    f_ = 54.0 * b2 * z2
    g = p2 + (1.0 - e2) * z2 - e2 * (a2 - b2)
    c = e2 * e2 * f_ * p2 / g**3
    s = np.cbrt(1.0 + c + np.sqrt(c * c + 2.0 * c))
    k = s + 1.0 + 1.0 / s
    pp = f_ / (3.0 * k * k * g * g)
    q = np.sqrt(1.0 + 2.0 * e2 * e2 * pp)
    rad = 0.5 * a2 * (1.0 + 1.0 / q) - pp * (1.0 - e2) * z2 / (q * (1.0 + q)) - 0.5 * pp * p2
    r0 = -pp * e2 * p / (1.0 + q) + np.sqrt(np.maximum(rad, 0.0))
    t = p - e2 * r0
    u = np.sqrt(t * t + z2)
    v = np.sqrt(t * t + (1.0 - e2) * z2)
    z0 = b2 * z / (a * v)
    h = u * (1.0 - b2 / (a * v))
    lat = np.arctan2(z + WGS84_EP2 * z0, p)
    lon = np.arctan2(y, x)
    return np.stack([np.degrees(lat), np.degrees(lon), h], axis=-1)


def _enu_rotation(home: Sequence[float]) -> tuple[np.ndarray, np.ndarray]:
    """(R_enu_ecef (3, 3), home ECEF position (3,) [m]) for ``home`` = (lat [deg], lon [deg], alt [m])."""
    h = np.asarray(home, dtype=float)
    if h.shape != (3,) or not np.all(np.isfinite(h)):
        raise ValueError(f"home must be three finite numbers (lat deg, lon deg, alt m), got {home!r}")
    if abs(h[0]) > 90.0:
        raise ValueError(f"home latitude must lie in [-90, 90] degrees, got {h[0]!r}")
    lat, lon = np.radians(h[0]), np.radians(h[1])
    sp, cp, sl, cl = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    rot = np.array([[-sl, cl, 0.0], [-sp * cl, -sp * sl, cp], [cp * cl, cp * sl, sp]])
    return rot, geodetic_to_ecef(h)


def geodetic_to_enu(lla: ArrayLike, home: Sequence[float]) -> np.ndarray:
    """ENU position [m] (..., 3) about ``home`` of geodetic points ``lla`` (..., 3) (lat deg, lon deg, alt m)."""
    rot, r0 = _enu_rotation(home)
    d = geodetic_to_ecef(lla) - r0
    return d @ rot.T


def enu_to_geodetic(enu: ArrayLike, home: Sequence[float]) -> np.ndarray:
    """Geodetic points (..., 3) (lat deg, lon deg, alt m) of ENU positions ``enu`` [m] (..., 3) about ``home``."""
    rot, r0 = _enu_rotation(home)
    return ecef_to_geodetic(_points(enu, "ENU points") @ rot + r0)
