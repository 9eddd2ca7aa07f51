"""The truth plant: rigid body, rotors with motor limits, ground, drag and wind.

``Plant.step(cmd, dt_usec)`` holds the rotor speed commands constant over the step
(zero-order hold) and integrates with ``sitl.physics.advance``. The plant keeps its
own clock in integer microseconds.
"""

from __future__ import annotations

import math

import numpy as np

from flightstack.params import VehicleParams
from sitl.environment import Environment, Wind
from sitl.layout import (
    AUX_CMD,
    AUX_IMPACT,
    AUX_ON_GROUND,
    AUX_SIZE,
    BODY_SIZE,
    POS,
    QUAT,
    RATE,
    ROTOR,
    STATE_SIZE,
    VEL,
    pack_constants,
)
from sitl.physics import OK, advance, body_derivative, warm_up

DEFAULT_GRID = (2e-5, 0.1, 1e-3)
"""Default sub-step grid (h_min [s], growth, h_max [s]); see sitl/physics.py and docs/results.md."""


class Plant:
    """Truth dynamics of one vehicle. One owner steps it; it is not thread-safe."""

    def __init__(
        self,
        params: VehicleParams,
        env: Environment | None = None,
        rng: np.random.Generator | None = None,
        grid: tuple[float, float, float] = DEFAULT_GRID,
    ):
        if len(grid) != 3 or not all(math.isfinite(g) and g > 0 for g in grid) or grid[0] > grid[2]:
            raise ValueError(f"grid must be (h_min, growth, h_max) > 0 with h_min <= h_max, got {grid!r}")
        self.params = params
        self.env = env if env is not None else Environment()
        self.wind = Wind(self.env, rng if rng is not None else np.random.default_rng(0))
        self.consts = pack_constants(params, self.env, grid)
        self.x = np.zeros(STATE_SIZE)
        self.aux = np.zeros(AUX_SIZE)
        self.time_usec = 0
        self.reset()
        warm_up()

    # --- state -------------------------------------------------------------------
    def reset(
        self,
        pos=(0.0, 0.0, 0.0),
        vel=(0.0, 0.0, 0.0),
        quat=(1.0, 0.0, 0.0, 0.0),
        body_rate=(0.0, 0.0, 0.0),
        rotor_speed=(0.0, 0.0, 0.0, 0.0),
        time_usec: int = 0,
    ) -> None:
        """Set the true state; a vehicle at z <= 0 starts resting on the ground."""
        x = np.concatenate([np.ravel(v) for v in (pos, vel, quat, body_rate, rotor_speed)]).astype(float)
        if x.shape != (STATE_SIZE,) or not np.all(np.isfinite(x)):
            raise ValueError("plant state must be finite: pos (3), vel (3), quat (4), body_rate (3), rotor_speed (4)")
        if np.any(x[ROTOR] < 0):
            raise ValueError("rotor speeds must be >= 0 (rotors spin one way only)")
        x[QUAT] /= np.linalg.norm(x[QUAT])
        on_ground = x[2] <= 0.0
        if on_ground:
            x[2] = 0.0
        self.x = x
        self.aux = np.zeros(AUX_SIZE)
        self.aux[AUX_ON_GROUND] = float(on_ground)
        self.aux[AUX_IMPACT] = -1.0
        self.aux[AUX_CMD] = np.nan  # no command held yet: the first one counts as a change
        self.time_usec = int(time_usec)

    @property
    def pos(self) -> np.ndarray:
        return self.x[POS].copy()

    @property
    def vel(self) -> np.ndarray:
        return self.x[VEL].copy()

    @property
    def quat(self) -> np.ndarray:
        return self.x[QUAT].copy()

    @property
    def body_rate(self) -> np.ndarray:
        return self.x[RATE].copy()

    @property
    def rotor_speed(self) -> np.ndarray:
        return self.x[ROTOR].copy()

    @property
    def rotor_cmd(self) -> np.ndarray:
        """The command held over the last step [rad/s], after clamping (NaN before the first)."""
        return self.aux[AUX_CMD].copy()

    @property
    def on_ground(self) -> bool:
        return bool(self.aux[AUX_ON_GROUND])

    @property
    def last_impact_speed_m_s(self) -> float | None:
        """Speed of a touchdown during the last step [m/s], or None."""
        v = self.aux[AUX_IMPACT]
        return None if v < 0 else float(v)

    @property
    def time_s(self) -> float:
        return self.time_usec * 1e-6

    # --- stepping ----------------------------------------------------------------
    def step(self, rotor_cmd: np.ndarray, dt_usec: int = 1000) -> None:
        """Hold ``rotor_cmd`` (4,) [rad/s] for ``dt_usec`` microseconds.

        Commands are clamped to [0, w_max]: a rotor spins one way, and an ESC holds no
        speed above its steady limit. A non-finite command raises ValueError and leaves
        the state untouched.
        """
        if dt_usec <= 0:
            raise ValueError(f"dt_usec must be positive, got {dt_usec}")
        cmd = rotor_cmd if isinstance(rotor_cmd, np.ndarray) else np.asarray(rotor_cmd, dtype=float)
        if cmd.shape != (4,):
            raise ValueError(f"rotor command must be 4 speeds, got shape {cmd.shape}")
        dt = dt_usec * 1e-6
        if advance(self.x, self.aux, cmd.astype(np.float64, copy=False), dt, self.consts, self.wind.force) != OK:
            raise ValueError(f"rotor command must be finite, got {rotor_cmd!r}")
        self.wind.advance(dt)
        self.time_usec += int(dt_usec)

    # --- derived quantities ------------------------------------------------------
    def acceleration(self) -> np.ndarray:
        """True acceleration [m/s^2], world ENU, at the current state (0 while resting)."""
        if self.on_ground:
            return np.zeros(3)
        out = np.empty(BODY_SIZE)
        body_derivative(self.x, self.x[ROTOR], self.consts, self.wind.force, out)
        return out[3:6].copy()
