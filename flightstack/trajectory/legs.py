"""Waypoint legs flown the way a multicopter autopilot flies a mission (PX4, ArduPilot).

Straight legs between the waypoints at the cruise speed; at a fly-through waypoint the
corner is cut by a smooth blend that stays inside the waypoint's acceptance radius; at a
stop (a hold, or a radius of zero) the vehicle comes to rest on the waypoint and hovers
for the hold time. Before each corner the vehicle slows to the speed the corner allows
within the vehicle's limits and speeds up again after it.

**One primitive.** Every piece of the flight is a *velocity blend*: over a piece of
duration T starting at t0 and X0 the velocity goes from V0 to V0 + dV along the thesis's
ramp (eq. 3.12, ``speed_profile.SMOOTHSTEP7``). With u = (t - t0) / T::

    v(t) = V0 + dV h(u),             h(u) = 35 u^4 - 84 u^5 + 70 u^6 - 20 u^7
    p(t) = X0 + V0 (t - t0) + dV T H(u),   H(u) = int_0^u h,  H(1) = 1/2
    a = dV h'(u) / T,  jerk = dV h''(u) / T^2,  snap = dV h'''(u) / T^3

A cruise has dV = 0; a speed change along a leg has V0 and dV along the leg; a corner
flown at speed v has V0 = v u_in and V0 + dV = v u_out (u_in, u_out the legs' unit
vectors); a hold has V0 = dV = 0. Since h', h'' and h''' vanish at u = 0 and u = 1,
acceleration, jerk and snap are zero at both ends of every piece, and the velocity is
continuous by construction: the position is C4 in time everywhere, the order the
flatness map needs (snap feeds the torque), as the project's quintic spline. The 5th
derivative jumps (h''''(0) = 840). Within a piece every demand points along the one
direction dV / |dV|, and its peaks are::

    |a| <= C_A |dV| / T,  |jerk| <= C_J |dV| / T^2,  |snap| <= C_S |dV| / T^3
    C_A = h'(1/2) = 35/16,  C_J = h''((1 - 1/sqrt 5) / 2) = 84 / (5 sqrt 5),  C_S = |h'''(1/2)| = 105/2

so the shortest blend of a velocity change |dV| within budgets a, j, s is::

    T(|dV|) = max(C_A |dV| / a, sqrt(C_J |dV| / j), cbrt(C_S |dV| / s))

It grows with |dV| and goes to 0 with it: a small change is quick, at bounded snap.

**Corner.** At waypoint P, with turn angle theta and sigma = sin(theta / 2) = |u_out - u_in| / 2,
the blend flown at speed v (|dV| = 2 v sigma) over T starts at A = P - d u_in, on the
incoming leg, with d = v T / 2. Integrating::

    p(u) - P = d [(2u - 1 - 2 H(u)) u_in + 2 H(u) u_out]

At u = 1 that is d u_out (H(1) = 1/2): the blend ends on the outgoing leg at B = P + d u_out
with the outgoing velocity, and the path outside [A, B] is the straight legs. The first
coefficient lies in [-1, 0] and the second in [0, 1], so |p - P| <= d (1 - 2u + 4 H(u)) <= d
for any turn, because H(u) <= u / 2 on [0, 1] (H(u) - u/2 is 0 at both ends, and its
derivative h - 1/2 is negative before u = 1/2 and positive after). The whole blend thus
lies within distance d of the waypoint; it is symmetric about the corner's bisector and
passes closest at u = 1/2, at 4 H(1/2) sigma d = (35/128) sigma d.

The cut-back d is kept within d_max = min(r, the corner's share of either leg): inside the
acceptance radius r, and neighbouring corners never overlap. A leg is shared in halves
between its two ends, except that a waypoint where the path goes straight on (no turn, not
a stop: COLLINEAR) needs none of it and leaves the whole leg to the corner at the other
end. At the blend's peak its demands are a = C_A sigma v^2 / d, jerk = C_J sigma v^3 / (2 d^2)
and snap = C_S sigma v^4 / (4 d^3) (T = 2 d / v), so the corner speed, the largest v with
v T(2 v sigma) / 2 <= d_max, is closed form term by term::

    v <= sqrt(a d_max / (C_A sigma)),  (2 j d_max^2 / (C_J sigma))^(1/3),  (4 s d_max^3 / (C_S sigma))^(1/4)

and v <= the cruise speed. A corner whose speed comes out below MIN_CORNER_SPEED_M_S (a
tiny radius) is flown as a stop, as ``linear`` does: straight in, rest on the waypoint,
straight out. At a stop every derivative vanishes, so a sharp turn there is C4 too. Every
corner cuts back what its speed needs, d = v T(2 v sigma) / 2 (d_max at its speed limit),
so one flown slower (see below) cuts back less and never crawls through a long blend.

**Speeds along the legs.** The straight part of leg i between the corners has length
l_i = L_i - d_i - d_(i+1). A speed change from v to w on it covers (v + w) T(|w - v|) / 2
(H(1) = 1/2). The corner speeds start at their limits (0 at the ends and at stops), with
the cut-backs of those speeds; a forward pass lowers each to what can be reached from the
one before within l_i, and a backward pass each to what can be slowed from to the one
after: the usual two-pass speed planning of CNC and autopilot planners. For a fixed
lower speed the change distance grows with the higher one, so after both passes every
pair can be joined within its leg; the final, slower corners cut back less, which only
lengthens the l_i. On each leg the speed then rises to the highest peak (at most the
cruise) for which the ramp up and the ramp down fit (bisection), cruises, and falls to the
next corner's speed. Planning is linear in the number of waypoints: closed forms per
corner, two passes with a Newton solve per leg, one vectorized bisection.

**Budgets from the limits** (``Room``). A blend's acceleration a(t) keeps one direction e
(unit, vertical component e_z) and grows from 0 to its peak A, so the thrust acceleration
f = a + g e_z runs along a straight segment from g e_z to A e + g e_z. Its tilt grows with A
(d/dA of A e_h / (g + A e_z) is g e_h / (g + A e_z)^2 > 0), |f| is largest at an end of the
segment and smallest at its point closest to the origin. So the largest peak A_max(e_z)
that keeps the tilt within tilt_max and |f| within the checker's thrust band
[f_lo, f_hi] (m f = 4 k omega^2 at the rotor band's ends) is closed form::

    tilt:       A (e_h - e_z tan(tilt_max)) <= g tan(tilt_max)
    thrust_hi:  A <= -g e_z + sqrt(g^2 e_z^2 + f_hi^2 - g^2)
    thrust_lo:  A <= -g e_z - sqrt(g^2 e_z^2 - g^2 + f_lo^2)   (only if e_z < 0 and g e_h < f_lo)

A blend takes the peak A = share * A_max(e_z); the rest of the rotor band turns the body.
Over the segment each rotor has, of omega^2,
Delta = min(omega_hi^2 - m f_max / (4 k), m f_min / (4 k) - omega_lo^2) to spare. The body
z axis b = f / |f| turns at |db/dt| <= |jerk| / |f|, and
|d^2 b / dt^2 perpendicular to b| <= |snap| / |f| + 2 |jerk|^2 / |f|^2 =: alpha. A roll or pitch
acceleration alpha costs c_r alpha of omega^2 per rotor, c_r = I_xx / (2 l k) (the mixer's
pairs). With the yaw held, the thesis's Euler angles also need the body to turn about z,
Omega_z = sin(theta) phi_dot, whose acceleration sin(theta) phi_ddot + cos(theta) theta_dot phi_dot
costs c_y = I_zz / (4 b) per rad/s^2 (6.5 c_r on the thesis's vehicle). For a direction with
horizontal components e_x, e_y (e_h^2 = e_x^2 + e_y^2), to first order in the tilt phi takes the
share e_y / e_h of the turn and theta e_x / e_h, and sin(theta) <= A e_x / f_min, so with
p = (A e_x / f_min) e_y / e_h and q = e_x e_y / e_h^2 a rotor needs about
(c_r + c_y p) snap / f + (2 c_r + 2 c_y p + c_y q) jerk^2 / f^2 <= Delta. Half of Delta to each term:

    s = Delta f_min / (2 (c_r + c_y p)),   j = f_min sqrt(Delta / (2 (2 c_r + 2 c_y p + c_y q)))

A corner takes the share (of SHARES) that lets it fly fastest; a speed change takes
RAMP_SHARE. The coupling is estimated to first order, so ``plan_legs`` checks the flight
with the shared checker and, if a limit is still crossed, flies it again with every
budget scaled by BACKOFF. Yaw follows the waypoint yaws as in the other planners (at rest
at each waypoint's passage); the budgets leave no room for a yaw turn, so a fast one
shows in the check.

Why this and not a spline, a clothoid or a Bezier blend: the blend above is the one
primitive for everything (cruise, speed change, corner, hold), its position, derivatives
and extremes are closed form, its corner bound is exact, and sampling is one polynomial
evaluation after ``np.searchsorted`` over the piece start times. A geometric curve
(clothoid, Bezier) would need an arc-length parameterization and the chain rule to snap
(as ``spline.py`` does) for the same C4 result. The price: the acceleration returns to
zero between a speed change and the corner it leads into, which costs a little time
against a planner that merges them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from flightstack.messages import FlatSample
from flightstack.params import VehicleParams
from flightstack.trajectory.base import YawProfile, as_times, flat_sample, rest_after_end, validated_waypoints
from flightstack.trajectory.feasibility import FeasibilityChecker, FeasibilityReport, Limits
from flightstack.trajectory.speed_profile import SMOOTHSTEP7
from flightstack.trajectory.yaw import ConstantYaw

_SHAPES = (SMOOTHSTEP7.integ(), SMOOTHSTEP7, *(SMOOTHSTEP7.deriv(n) for n in (1, 2, 3)))
"""H, h, h', h'', h''': position, velocity, acceleration, jerk and snap of a blend per unit dV"""
C_A = float(SMOOTHSTEP7.deriv(1)(0.5))
"""peak of h' (35/16): peak acceleration = C_A |dV| / T"""
C_J = float(abs(SMOOTHSTEP7.deriv(2)((1 - 1 / math.sqrt(5)) / 2)))
"""peak of |h''| (84 / (5 sqrt 5)): peak jerk = C_J |dV| / T^2"""
C_S = float(abs(SMOOTHSTEP7.deriv(3)(0.5)))
"""peak of |h'''| (105/2): peak snap = C_S |dV| / T^3"""
CLOSEST_APPROACH = 4 * float(_SHAPES[0](0.5))
"""a corner passes its waypoint at this times sigma d (35/128)"""
PEAK_PHASES = np.array([(1 - math.sqrt(0.6)) / 2, (1 - 1 / math.sqrt(5)) / 2, 0.5,
                        (1 + 1 / math.sqrt(5)) / 2, (1 + math.sqrt(0.6)) / 2])
"""where in a blend (u) its demands peak: snap at (1 -+ sqrt(3/5)) / 2 and 1/2, jerk at (1 -+ 1/sqrt 5) / 2,
acceleration at 1/2"""

DEFAULT_SPEED_M_S = 5.0
"""cruise speed without a request [m/s] (PX4's MPC_XY_CRUISE)"""
DEFAULT_RADIUS_M = 0.3
"""acceptance radius without one given [m] (the mission's default, ``mission/semantics.py``)"""
MIN_CORNER_SPEED_M_S = 0.05
"""a corner that allows less than this is flown as a stop [m/s]"""
COLLINEAR = 1e-9
"""a fly-through waypoint with sin(theta / 2) below this is no corner: its neighbours may cut up to it"""
SHARES = np.linspace(0.1, 0.9, 17)
"""the shares of the acceleration room a corner chooses from"""
RAMP_SHARE = 0.5
"""the share of a speed change along a leg"""
BACKOFF = 0.7
"""every budget is scaled by this when the check still finds a limit crossed"""
MAX_BACKOFFS = 6
"""and at most this many times"""


@dataclass(frozen=True)
class Budget:
    """Peak acceleration, jerk and snap a blend may ask (floats, or arrays: one per blend)."""

    accel_m_s2: np.ndarray
    jerk_m_s3: np.ndarray
    snap_m_s4: np.ndarray

    def scaled(self, factor: float) -> Budget:
        return Budget(self.accel_m_s2 * factor, self.jerk_m_s3 * factor, self.snap_m_s4 * factor)

    def __getitem__(self, index) -> Budget:
        return Budget(self.accel_m_s2[index], self.jerk_m_s3[index], self.snap_m_s4[index])

    def blend_time(self, dv_m_s):
        """T(|dV|) [s]: the shortest blend of a velocity change |dV| [m/s] within the budget."""
        dv = np.abs(np.asarray(dv_m_s, dtype=float))
        return np.maximum.reduce([C_A * dv / self.accel_m_s2, np.sqrt(C_J * dv / self.jerk_m_s3),
                                  np.cbrt(C_S * dv / self.snap_m_s4)])

    def change_distance(self, v_m_s, w_m_s):
        """Distance [m] covered along a straight line while the speed changes from v to w."""
        v, w = np.asarray(v_m_s, dtype=float), np.asarray(w_m_s, dtype=float)
        return (v + w) / 2 * self.blend_time(w - v)

    def corner_speed(self, sigma, cut_m):
        """Largest speed [m/s] at which a corner of sin(theta / 2) = sigma blends within the cut-back ``cut_m``."""
        sigma, d = np.asarray(sigma, dtype=float), np.asarray(cut_m, dtype=float)
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.minimum.reduce([np.sqrt(self.accel_m_s2 * d / (C_A * sigma)),
                                      np.cbrt(2 * self.jerk_m_s3 * d**2 / (C_J * sigma)),
                                      (4 * self.snap_m_s4 * d**3 / (C_S * sigma)) ** 0.25])

    def reachable(self, v_m_s: float, length_m: float) -> float:
        """The highest speed [m/s] reached from (or slowed from to) ``v_m_s`` within ``length_m``; scalar budget.

        The change x = w - v solves (2 v + x) T(x) = 2 l; as T is a maximum of three terms, x is the
        smallest of their roots: x^2 + 2 v x = 2 a l / C_A in closed form, and
        (2 v + x)^2 x = 4 l^2 j / C_J and (2 v + x)^3 x = 8 l^3 s / C_S by Newton's method, which
        falls monotonically onto the root of these convex increasing functions from an upper bound.
        """
        v, length = float(v_m_s), float(length_m)
        if length <= 0:
            return v
        a, j, s = float(self.accel_m_s2), float(self.jerk_m_s3), float(self.snap_m_s4)
        roots = [math.sqrt(v * v + 2 * a * length / C_A) - v]
        for n, c in ((2, 4 * length**2 * j / C_J), (3, 8 * length**3 * s / C_S)):
            x = c ** (1 / (n + 1)) if v == 0 else min(c ** (1 / (n + 1)), c / (2 * v) ** n)
            for _ in range(60):
                step = ((2 * v + x) ** n * x - c) / ((2 * v + x) ** (n - 1) * (2 * v + (n + 1) * x))
                x -= step
                if step <= 1e-14 * x:
                    break
            roots.append(x)
        return v + min(roots) * (1 - 1e-12)  # on the safe side of the rounding


@dataclass(frozen=True)
class Room:
    """What a vehicle's limits leave a blend, by the direction of its acceleration (module docstring)."""

    gravity_m_s2: float
    tan_tilt: float
    thrust_lo_m_s2: float
    thrust_hi_m_s2: float
    """the thrust band as thrust accelerations |f| [m/s^2]"""
    omega_sq_lo: float
    omega_sq_hi: float
    """the rotor band, squared [rad^2/s^2]"""
    omega_sq_per_thrust: float
    """m / (4 k): omega^2 per unit of |f| [rad^2/s^2 per m/s^2]"""
    omega_sq_per_roll: float
    """I_xx / (2 l k): omega^2 per rad/s^2 of roll or pitch acceleration [rad^2/s^2 per rad/s^2]"""
    omega_sq_per_yaw: float
    """I_zz / (4 b): omega^2 per rad/s^2 of yaw acceleration"""

    @classmethod
    def of(cls, params: VehicleParams, limits: Limits | None = None) -> Room:
        limits = limits if limits is not None else Limits()
        m, k, b, arm = params.mass_kg, params.thrust_coeff_n_s2, params.drag_coeff_nm_s2, params.arm_length_m
        w_lo, w_hi = limits.rotor_band(params)
        if not 4 * k * w_lo**2 < params.weight_n < 4 * k * w_hi**2:
            raise ValueError(f"the rotor band [{w_lo:.1f}, {w_hi:.1f}] rad/s cannot hold this vehicle in a hover")
        roll = max(params.inertia_xx_kg_m2, params.inertia_yy_kg_m2) / (2 * arm * k)
        return cls(params.gravity_m_s2, math.tan(math.radians(limits.tilt_max_deg)), 4 * k * w_lo**2 / m,
                   4 * k * w_hi**2 / m, w_lo**2, w_hi**2, m / (4 * k), roll, params.inertia_zz_kg_m2 / (4 * b))

    def accel_limit(self, e_z) -> np.ndarray:
        """A_max [m/s^2]: the largest peak acceleration along a direction of vertical component ``e_z``."""
        g, e_z = self.gravity_m_s2, np.clip(np.asarray(e_z, dtype=float), -1.0, 1.0)
        e_h = np.sqrt(1.0 - e_z**2)
        tilt_den = e_h - e_z * self.tan_tilt
        with np.errstate(divide="ignore", invalid="ignore"):
            tilt = np.where(tilt_den > 0, g * self.tan_tilt / tilt_den, np.inf)
            high = -g * e_z + np.sqrt(g**2 * e_z**2 + self.thrust_hi_m_s2**2 - g**2)
            low = np.where((e_z < 0) & (g * e_h < self.thrust_lo_m_s2),
                           -g * e_z - np.sqrt(np.maximum(g**2 * e_z**2 - g**2 + self.thrust_lo_m_s2**2, 0.0)), np.inf)
        return np.minimum.reduce([tilt, high, low])

    def budget(self, direction, share) -> Budget:
        """The budget of blends whose acceleration points along the unit vectors ``direction`` (..., 3)
        and takes ``share`` of A_max there."""
        g = self.gravity_m_s2
        e = np.asarray(direction, dtype=float)
        e_x, e_y, e_z = np.abs(e[..., 0]), np.abs(e[..., 1]), np.clip(e[..., 2], -1.0, 1.0)
        accel = share * self.accel_limit(e_z)

        def thrust(a):  # |a e + g e_z|
            return np.sqrt(np.maximum(a**2 + 2 * a * g * e_z + g**2, 0.0))

        f_max = np.maximum(g, thrust(accel))
        f_min = thrust(np.clip(-g * e_z, 0.0, accel))
        spare = np.maximum(np.minimum(self.omega_sq_hi - self.omega_sq_per_thrust * f_max,
                                      self.omega_sq_per_thrust * f_min - self.omega_sq_lo), 0.0)
        # the Euler angles' yaw coupling: roll share of the turn |e_y| / e_h, pitch share |e_x| / e_h
        e_h_sq = np.maximum(e_x**2 + e_y**2, 1e-300)
        sin_pitch = np.minimum(accel * e_x / f_min, 1.0)
        p = sin_pitch * e_y / np.sqrt(e_h_sq)
        q = e_x * e_y / e_h_sq
        roll, yaw = self.omega_sq_per_roll, self.omega_sq_per_yaw
        snap = spare * f_min / (2 * (roll + yaw * p))
        jerk = f_min * np.sqrt(spare / (2 * (2 * roll + 2 * yaw * p + yaw * q)))
        return Budget(accel, jerk, snap)


def _per_waypoint(values, m: int, default: float, what: str) -> np.ndarray:
    out = np.full(m, default) if values is None else np.array(values, dtype=float)
    if out.shape != (m,) or not np.all(np.isfinite(out)) or np.any(out < 0):
        raise ValueError(f"{what} must be {m} finite numbers >= 0 (one per waypoint), got {values!r}")
    return out


class Legs:
    """Straight legs through ``waypoints`` (M, 3) at ``speed_m_s`` at most, corners rounded within ``radii_m``.

    ``radii_m`` (M,): acceptance radius of each waypoint [m] (default DEFAULT_RADIUS_M; 0: stop there;
    the first and the last waypoint are always stops); ``holds_s`` (M,): a waypoint with a hold > 0 [s]
    is a stop, and the vehicle hovers there that long. ``room`` (``Room.of(params, limits)``) gives the
    budgets, each scaled by ``budget_scale``.
    """

    def __init__(self, waypoints, speed_m_s: float, room: Room, radii_m=None, holds_s=None,
                 budget_scale: float = 1.0, yaw: YawProfile | None = None):
        pts = validated_waypoints(waypoints)
        if not (math.isfinite(speed_m_s) and speed_m_s > 0):
            raise ValueError(f"cruise speed must be positive, got {speed_m_s!r}")
        if not (math.isfinite(budget_scale) and budget_scale > 0):
            raise ValueError(f"budget scale must be positive, got {budget_scale!r}")
        m = len(pts)
        self.waypoints, self.speed_m_s = pts, float(speed_m_s)
        self.radii_m = _per_waypoint(radii_m, m, DEFAULT_RADIUS_M, "acceptance radii")
        self.holds_s = _per_waypoint(holds_s, m, 0.0, "hold times")
        self.yaw: YawProfile = ConstantYaw(0.0) if yaw is None else yaw

        seg = np.diff(pts, axis=0)
        lengths = np.linalg.norm(seg, axis=1)
        units = seg / lengths[:, None]
        self._units = units
        # budgets of the speed changes along each leg: speeding up (along it) and slowing down (against it)
        self._faster = room.budget(units, RAMP_SHARE).scaled(budget_scale)
        self._slower = room.budget(-units, RAMP_SHARE).scaled(budget_scale)
        # corners: sigma = sin(theta / 2), direction of the corner's acceleration, cut-back bound d_max
        turn = np.zeros((m, 3))
        turn[1:-1] = units[1:] - units[:-1]
        sigma = np.minimum(np.linalg.norm(turn, axis=1) / 2, 1.0)
        sigma[sigma < COLLINEAR] = 0.0  # no corner: passed straight (a velocity step below 2e-9 of the speed)
        direction = np.where(sigma[:, None] > 0, turn / np.where(sigma > 0, 2 * sigma, 1.0)[:, None], 0.0)
        stop = (self.radii_m <= 0) | (self.holds_s > 0)
        stop[[0, -1]] = True
        # each leg's length is shared between its two ends; a no-corner end leaves it all to the other
        weight = np.where((sigma == 0) & ~stop, 0.0, 1.0)
        pair = weight[:-1] + weight[1:]
        start_share = np.where(pair > 0, weight[:-1] / np.where(pair > 0, pair, 1.0), 0.5) * lengths
        d_max = np.zeros(m)
        d_max[1:-1] = np.minimum.reduce([self.radii_m[1:-1], start_share[1:], lengths[:-1] - start_share[:-1]])
        # each corner takes the share of its acceleration room that lets it fly fastest
        choices = room.budget(direction[:, None, :], SHARES[None, :]).scaled(budget_scale)
        best = np.argmax(choices.corner_speed(sigma[:, None], d_max[:, None]), axis=1)
        self._corner = choices[np.arange(m), best]
        speeds = np.where(weight > 0, np.minimum(self._corner.corner_speed(sigma, d_max), self.speed_m_s),
                          self.speed_m_s)  # a no-corner waypoint is passed at any speed
        speeds[stop | ~(speeds >= MIN_CORNER_SPEED_M_S)] = 0.0  # also catches 0 / 0 at a stop of radius 0
        cut = speeds * self._corner.blend_time(2 * speeds * sigma) / 2
        straight = lengths - cut[:-1] - cut[1:]
        for i in range(m - 1):  # forward: what can be reached from the corner before
            speeds[i + 1] = min(speeds[i + 1], self._faster[i].reachable(speeds[i], straight[i]))
        for i in range(m - 2, -1, -1):  # backward: what can still slow down to the corner after
            speeds[i] = min(speeds[i], self._slower[i].reachable(speeds[i + 1], straight[i]))
        cut = speeds * self._corner.blend_time(2 * speeds * sigma) / 2  # shorter for a slower corner
        straight = np.maximum(lengths - cut[:-1] - cut[1:], 0.0)
        self.corner_speeds_m_s = speeds
        """speed [m/s] at each waypoint's passage (0: a stop), (M,)"""
        self.cut_m = cut
        """corner cut-back [m] along each adjacent leg, (M,)"""
        self._build(speeds, self._peaks(speeds[:-1], speeds[1:], straight), straight)

    def _peaks(self, v: np.ndarray, w: np.ndarray, length: np.ndarray) -> np.ndarray:
        """Per leg the highest speed <= cruise whose ramps from v and down to w fit in ``length`` (bisection)."""
        def fits(peak):
            return self._faster.change_distance(v, peak) + self._slower.change_distance(w, peak) <= length

        lo, hi = np.maximum(v, w), np.full(v.shape, self.speed_m_s)
        top = fits(hi)
        for _ in range(60):
            mid = (lo + hi) / 2
            ok = fits(mid)
            lo, hi = np.where(ok, mid, lo), np.where(ok, hi, mid)
        return np.where(top, self.speed_m_s, lo)

    def _build(self, speeds: np.ndarray, peaks: np.ndarray, straight: np.ndarray) -> None:
        """The pieces in time order: per leg ramp up, cruise, ramp down; per waypoint a corner or a hold."""
        pts, units, cut = self.waypoints, self._units, self.cut_m
        pieces = []  # (duration, start position, start velocity, velocity change)
        passages = np.zeros(len(pts))
        clock = 0.0

        def add(duration, x0, v0, dv):
            nonlocal clock
            if duration > 0:
                pieces.append((duration, x0, v0, dv))
                clock += duration

        ups, downs = self._faster.blend_time(peaks - speeds[:-1]), self._slower.blend_time(peaks - speeds[1:])
        for k, p in enumerate(pts):
            if k > 0:  # the leg into waypoint k
                i, u = k - 1, units[k - 1]
                v, peak, w, up, down = speeds[i], peaks[i], speeds[k], ups[i], downs[i]
                along = cut[i]
                add(up, pts[i] + along * u, v * u, (peak - v) * u)
                along += (v + peak) / 2 * up
                cruise = straight[i] - (v + peak) / 2 * up - (w + peak) / 2 * down
                if cruise > 0:
                    add(cruise / peak, pts[i] + along * u, peak * u, 0.0 * u)
                    along += cruise
                add(down, pts[i] + along * u, peak * u, (w - peak) * u)
            if speeds[k] > 0:  # a corner: half its blend before the waypoint
                blend = 2 * cut[k] / speeds[k]
                passages[k] = clock + blend / 2
                add(blend, p - cut[k] * units[k - 1], speeds[k] * units[k - 1],
                    speeds[k] * (units[k] - units[k - 1]))
            else:
                passages[k] = clock
                add(self.holds_s[k], p, 0.0 * p, 0.0 * p)
        durations, x0, v0, dv = (np.array(c) for c in zip(*pieces))
        self._durations, self._x0, self._v0, self._dv = durations, x0, v0, dv
        self.starts = np.concatenate([[0.0], np.cumsum(durations)])
        """start time [s] of each piece, and the end, (P + 1,)"""
        self.duration = float(self.starts[-1])
        self.waypoint_times = passages
        """time [s] at which each waypoint is passed (a corner's middle) or reached (a stop), (M,)"""

    @property
    def breakpoints(self) -> np.ndarray:
        """Times [s] where the pieces meet."""
        return self.starts

    def check_times(self, grid_s: float) -> np.ndarray:
        """Times [s] for the feasibility check: a uniform grid of ``grid_s``, every piece's start and the
        phases where its acceleration, jerk and snap peak (PEAK_PHASES), and every waypoint's passage.

        The checker's own grid gives each piece at least 64 samples so that no short piece is stepped
        over; the extremes of these pieces are at known phases, which does that with six samples.
        """
        phases = self.starts[:-1, None] + self._durations[:, None] * np.concatenate([[0.0], PEAK_PHASES])
        uniform = np.linspace(0.0, self.duration, max(2, math.ceil(self.duration / grid_s) + 1))
        return np.unique(np.concatenate([uniform, phases.ravel(), self.waypoint_times, [self.duration]]))

    def with_yaw(self, yaw: YawProfile) -> Legs:
        """The same flight with another yaw profile."""
        out = object.__new__(Legs)
        out.__dict__.update(self.__dict__)
        out.yaw = yaw
        return out

    def sample(self, t: float | np.ndarray) -> FlatSample:
        times, scalar = as_times(t)
        tc = np.clip(times, 0.0, self.duration)  # before 0: hold the start (at rest)
        i = np.clip(np.searchsorted(self.starts, tc, side="right") - 1, 0, len(self._durations) - 1)
        big_t = self._durations[i][:, None]
        tau = (tc - self.starts[i])[:, None]
        u = tau / big_t
        dv = self._dv[i]
        derivs = np.empty((5, len(times), 3))
        derivs[0] = self._x0[i] + self._v0[i] * tau + dv * big_t * _SHAPES[0](u)
        derivs[1] = self._v0[i] + dv * _SHAPES[1](u)
        for n in (2, 3, 4):
            derivs[n] = dv * _SHAPES[n](u) / big_t ** (n - 1)
        derivs = rest_after_end(times, self.duration, derivs, self.waypoints[-1])
        return flat_sample(times, derivs, self.yaw, scalar)


def plan_legs(waypoints, checker: FeasibilityChecker, speed_m_s: float | None, radii_m=None, holds_s=None,
              yaw_for=None) -> tuple[Legs, FeasibilityReport, tuple[str, ...]]:
    """(trajectory, report, notes) of the legs through ``waypoints`` at the cruise ``speed_m_s`` at most.

    The budgets come from the checker's vehicle and limits; the flight is checked, and flown again
    with smaller budgets (BACKOFF) while a limit is crossed. ``yaw_for`` makes the yaw profile from the
    waypoint times (``yaw.yaw_through``); None: yaw 0.
    """
    speed = DEFAULT_SPEED_M_S if speed_m_s is None else float(speed_m_s)
    room = Room.of(checker.params, checker.limits)
    notes, scale = [], 1.0
    for attempt in range(MAX_BACKOFFS + 1):
        shape = Legs(waypoints, speed, room, radii_m, holds_s, budget_scale=scale)
        trajectory = shape if yaw_for is None else shape.with_yaw(yaw_for(shape.waypoint_times))
        report = checker.check(trajectory, trajectory.check_times(checker.limits.grid_s))
        if report.feasible or attempt == MAX_BACKOFFS:
            break
        scale *= BACKOFF
        notes.append(f"{report.worst.describe()}: flown again with the acceleration, jerk and snap budgets "
                     f"at {scale:.3g} of the derived ones")
    if speed_m_s is None:
        notes.append(f"no speed given: cruise at most {DEFAULT_SPEED_M_S:g} m/s")
    if report.peak_speed_m_s < speed * (1 - 1e-3):
        notes.append(f"the cruise of {speed:g} m/s is not reached: the legs are too short or the corners too "
                     f"sharp for it (peak {report.peak_speed_m_s:.2f} m/s)")
    return trajectory, report, tuple(notes)
