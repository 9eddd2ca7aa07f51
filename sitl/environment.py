"""What acts on the vehicle besides its rotors: linear drag and a constant or gusting wind force."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Environment:
    """Drag and wind settings (all off by default, as in the thesis's runs)."""

    drag_kg_s: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """linear drag coefficients D [kg/s] per world axis: force -D v"""
    wind_force_n: tuple[float, float, float] = (0.0, 0.0, 0.0)
    """constant wind force [N], world ENU"""
    gust_std_n: float = 0.0
    """stationary standard deviation of the gust force per axis [N]"""
    gust_time_constant_s: float = 2.0
    """correlation time of the gust (first-order Gauss-Markov process) [s]"""

    def __post_init__(self) -> None:
        for name in ("drag_kg_s", "wind_force_n"):
            value = getattr(self, name)
            if len(value) != 3 or not all(math.isfinite(v) for v in value):
                raise ValueError(f"Environment.{name} must be three finite numbers, got {value!r}")
        if any(d < 0 for d in self.drag_kg_s):
            raise ValueError(f"Environment.drag_kg_s must not be negative, got {self.drag_kg_s!r}")
        if not (math.isfinite(self.gust_std_n) and self.gust_std_n >= 0):
            raise ValueError(f"Environment.gust_std_n must be finite and >= 0, got {self.gust_std_n!r}")
        if not (math.isfinite(self.gust_time_constant_s) and self.gust_time_constant_s > 0):
            raise ValueError(f"Environment.gust_time_constant_s must be > 0, got {self.gust_time_constant_s!r}")


class Wind:
    """Wind force: mean plus a Gauss-Markov gust, sampled exactly on each step (ZOH over it)."""

    def __init__(self, env: Environment, rng: np.random.Generator):
        self.env = env
        self.rng = rng
        self.mean = np.array(env.wind_force_n, dtype=float)
        self.gust = rng.normal(0.0, env.gust_std_n, 3) if env.gust_std_n > 0 else np.zeros(3)
        self.force = self.mean + self.gust
        """world force [N] held over the coming step"""

    def advance(self, dt: float) -> None:
        """Exact discretization of dg = -g/tau dt + sigma sqrt(2/tau) dW over dt [s]."""
        if self.env.gust_std_n == 0:
            return
        a = math.exp(-dt / self.env.gust_time_constant_s)
        self.gust = a * self.gust + self.env.gust_std_n * math.sqrt(1.0 - a * a) * self.rng.normal(size=3)
        self.force = self.mean + self.gust
