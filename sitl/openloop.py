"""Open-loop flight: the plant fed with the flatness map's rotor speeds, no feedback.

This is the end-to-end check of the foundation: if the flatness map (model side) and
the truth plant (physics side) agree, a vehicle that starts on a trajectory and is
fed its rotor speeds stays on it, up to the effects of zero-order hold and rotor lag.

The rotor command held over [t_k, t_k + T] is the reference at t_k + T/2 + lead: the
midpoint makes the hold second-order accurate, and ``lead`` (default: the rotor's time
constant at hover, ``VehicleParams.rotor_time_constant_hover_s``) compensates to first
order the lag of the ESC-controlled rotor behind its command.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from flightstack.model.attitude import quat_from_euler
from flightstack.model.flatness import FlatnessMap
from flightstack.params import VehicleParams
from sitl.plant import Plant


@dataclass(frozen=True)
class OpenLoopResult:
    time_s: np.ndarray
    """(N,) sample times [s]"""
    pos_m: np.ndarray
    """(N, 3) true position, world ENU"""
    ref_pos_m: np.ndarray
    """(N, 3) reference position, world ENU"""
    rotor_speed_rad_s: np.ndarray
    """(N, 4) true rotor speeds"""
    tilt_ref_deg: np.ndarray
    """(N,) reference tilt (angle of body z from world z)"""
    wall_s: float
    """wall-clock time of the simulation loop [s]"""

    @property
    def error_m(self) -> np.ndarray:
        return np.linalg.norm(self.pos_m - self.ref_pos_m, axis=1)

    def summary(self) -> dict[str, float]:
        duration = float(self.time_s[-1])
        return {
            "duration_s": duration,
            "max_error_m": float(self.error_m.max()),
            "final_error_m": float(self.error_m[-1]),
            "peak_tilt_deg": float(self.tilt_ref_deg.max()),
            "rotor_speed_min_rad_s": float(self.rotor_speed_rad_s.min()),
            "rotor_speed_max_rad_s": float(self.rotor_speed_rad_s.max()),
            "real_time_factor": duration / self.wall_s if self.wall_s > 0 else math.inf,
        }


def fly_open_loop(
    params: VehicleParams,
    trajectory,
    duration_s: float,
    rate_hz: float = 250.0,
    lead_s: float | None = None,
    flatness: FlatnessMap | None = None,
) -> OpenLoopResult:
    """Start the plant on ``trajectory`` at t = 0 and feed it the flatness rotor speeds."""
    if not (rate_hz > 0 and duration_s > 0):
        raise ValueError("rate_hz and duration_s must be positive")
    period_us = round(1e6 / rate_hz)
    lead = params.rotor_time_constant_hover_s if lead_s is None else lead_s
    fm = flatness if flatness is not None else FlatnessMap(params)
    plant = Plant(params)
    r0 = fm.reference(trajectory.sample(0.0))
    plant.reset(r0.sample.pos, r0.sample.vel, quat_from_euler(r0.euler), r0.body_rate, r0.rotor_speed)
    n = round(duration_s * 1e6 / period_us)
    t = np.empty(n + 1)
    pos = np.empty((n + 1, 3))
    ref = np.empty((n + 1, 3))
    rotors = np.empty((n + 1, 4))
    tilt = np.empty(n + 1)
    t[0], pos[0], ref[0], rotors[0] = 0.0, plant.pos, r0.sample.pos, plant.rotor_speed
    tilt[0] = _tilt_deg(r0.euler)
    wall0 = time.perf_counter()
    for k in range(n):
        r = fm.reference(trajectory.sample(k * period_us * 1e-6 + 0.5 * period_us * 1e-6 + lead))
        plant.step(r.rotor_speed, period_us)
        t[k + 1] = plant.time_s
        pos[k + 1] = plant.pos
        rotors[k + 1] = plant.rotor_speed
        ref[k + 1] = trajectory.sample(plant.time_s).pos
        tilt[k + 1] = _tilt_deg(r.euler)
    wall = time.perf_counter() - wall0
    return OpenLoopResult(t, pos, ref, rotors, tilt, wall)


def _tilt_deg(euler: np.ndarray) -> float:
    return math.degrees(math.acos(max(-1.0, min(1.0, math.cos(euler[0]) * math.cos(euler[1])))))
