"""The plant side of a closed loop: truth plant and sensors, shared by ``batch.py`` and ``server.py``.

One seeded generator feeds the plant and the sensors, in the same order in both, so a
seed gives the same flight in process and across the MAVLink link. The vehicle starts at
rest at ``start_pos``, level with yaw ``start_yaw``: ``airborne`` (the thesis's runs) with
its rotors at the true hover speed, held until the first command arrives; otherwise
resting on the ground (z = 0, below ``start_pos``) with its rotors stopped.

Timing (one sample of computation delay, zero-order hold): at t_k the sensors give the
sample m_k; the vehicle's answer to it takes effect at t_{k+1}. ``advance(answer)`` runs
[t_k, t_{k+1}] under the command held so far (the answer to m_{k-1}), then holds
``answer``.
"""

from __future__ import annotations

import numpy as np

from flightstack.estimation.noise import SensorNoise
from flightstack.messages import SensorData
from flightstack.model.attitude import quat_from_euler
from flightstack.params import VehicleParams
from sitl.environment import Environment
from sitl.plant import Plant
from sitl.sensors import SensorModel


class World:
    """``mass_scale``, ``inertia_scale``, ``thrust_scale`` and ``rotor_time_scale`` make the truth plant differ
    from the model ``params`` (``VehicleParams.scaled``); ``env`` adds drag and wind; ``seed`` (an integer or a
    ``numpy.random.SeedSequence``) seeds the one generator of the plant's wind and the sensors' noise."""

    def __init__(self, params: VehicleParams, start_pos, start_yaw: float = 0.0, *, mass_scale: float = 1.0,
                 inertia_scale: float = 1.0, thrust_scale: float = 1.0, rotor_time_scale: float = 1.0,
                 env: Environment | None = None, noise: SensorNoise | None = None,
                 seed: int | np.random.SeedSequence = 0, airborne: bool = True):
        self.truth = params.scaled(mass=mass_scale, inertia=inertia_scale, thrust=thrust_scale,
                                   rotor_time=rotor_time_scale)
        rng = np.random.default_rng(seed)
        self.plant = Plant(self.truth, env, rng=rng)
        self.noise = noise if noise is not None else SensorNoise()
        self.sensors = SensorModel(self.noise, rng)
        rotors = self.truth.omega_hover_rad_s if airborne else 0.0
        pos = np.array(start_pos, float)
        if not airborne:
            pos[2] = 0.0
        self.plant.reset(pos=pos, quat=quat_from_euler(np.array([0.0, 0.0, start_yaw])), rotor_speed=[rotors] * 4)
        self.held = np.full(4, rotors)
        """rotor speed commands [rad/s] the actuators hold now"""

    def sample(self) -> SensorData:
        return self.sensors.sample(self.plant)

    def advance(self, period_usec: int, answer: np.ndarray) -> None:
        """Run one period under the held command, then hold ``answer`` (the reply to this period's sample)."""
        self.plant.step(self.held, period_usec)
        self.held = np.asarray(answer, float)
