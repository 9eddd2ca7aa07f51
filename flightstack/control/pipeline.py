"""One control tick, as the vehicle runs it: measurement in, rotor command out.

At tick k the vehicle holds the measurement taken at t_{k-1}; the command it computes
now is applied at t_k and held to t_{k+1} (one sample of computation delay, zero-order
hold, chapter 4). Per tick::

    estimate(measurement at t_{k-1})
      -> predict to t_k under the command applied meanwhile   (if delay compensation is on)
      -> reference at t_k -> controller -> mixer (per-rotor limits) -> Command(t_k)

Without compensation the controller takes the estimate at t_{k-1} as if it were current.
The references for the whole trajectory are computed once, in one vectorized pass at the
loop's tick times (trajectory sample and flatness map); a tick then looks its reference
up. After the trajectory's end the reference is the hover at its last point.
"""

from __future__ import annotations

from dataclasses import fields

import numpy as np

from flightstack.control.base import Controller, Wrench
from flightstack.messages import Command, FlatSample, Reference, SensorData, State
from flightstack.model.flatness import FlatnessMap
from flightstack.model.mixer import Mixer
from flightstack.trajectory.base import Trajectory


def _row(stacked, k: int, cls):
    """Row k of a stacked FlatSample or Reference, as a single one."""
    values = {}
    for f in fields(cls):
        v = getattr(stacked, f.name)
        if isinstance(v, FlatSample):
            values[f.name] = _row(v, k, FlatSample)
        else:
            x = np.asarray(v)[k]
            values[f.name] = float(x) if np.ndim(x) == 0 else x
    return cls(**values)


class ReferenceTable:
    """The references at every tick time k / rate of a trajectory, computed in one pass."""

    def __init__(self, trajectory: Trajectory, flatness: FlatnessMap, rate_hz: float, tail_s: float = 0.0):
        n = int(np.ceil((trajectory.duration + tail_s) * rate_hz)) + 2
        self.rate_hz = rate_hz
        stacked = flatness.reference(trajectory.sample(np.arange(n) / rate_hz))
        self._rows = [_row(stacked, k, Reference) for k in range(n)]

    def __len__(self) -> int:
        return len(self._rows)

    def at(self, time_s: float) -> Reference:
        k = round(time_s * self.rate_hz)
        return self._rows[min(max(k, 0), len(self._rows) - 1)]


class ControlPipeline:
    """A controller, its reference and the mixer, ticking at the controller's rate."""

    def __init__(self, controller: Controller, trajectory: Trajectory, delay_compensation: bool = True,
                 tail_s: float = 0.0, mixer: Mixer | None = None):
        self.controller = controller
        self.mixer = mixer if mixer is not None else Mixer(controller.params)
        self.references = ReferenceTable(trajectory, FlatnessMap(controller.params, self.mixer),
                                         controller.rate_hz, tail_s)
        self.delay_compensation = bool(delay_compensation)
        self.period_usec = round(1e6 / controller.rate_hz)
        p = controller.params
        self.applied: Wrench = (p.weight_n, np.zeros(3))  # what the actuators hold now

    def reset(self, state: State, wrench: Wrench | None = None) -> None:
        self.controller.reset(state)
        if wrench is not None:
            self.applied = wrench

    def tick(self, measurement: SensorData) -> Command:
        """The command to apply one period after ``measurement`` was taken."""
        c = self.controller
        state = c.estimate(measurement)
        if self.delay_compensation:
            state = c.predict(state, self.applied, c.period_s)
        apply_usec = measurement.time_usec + self.period_usec
        thrust, torque = c.control(state, self.references.at(apply_usec * 1e-6))
        out = self.mixer.allocate(thrust, torque)
        self.applied = (out.thrust, out.torque)
        c.applied(apply_usec, self.applied)
        return Command(apply_usec, out.thrust, out.torque, out.rotor_speed, out.saturated)
