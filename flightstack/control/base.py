"""What every controller is.

A controller is built from the vehicle parameters (its model, not the truth), the loop
rate and its weights. Per tick the pipeline (``pipeline.py``) runs::

    estimate -> predict -> reference -> control -> mix

The first two are the estimator's (``estimation/base.py``): the state at the measurement's
time, then one period on under the wrench applied meanwhile (chapter 4's compensation).
The controller's ``control(state, reference)`` is the third: the wrench (collective
thrust [N], body torque [N m]) to apply from t_k for the reference at t_k, from the state
and the reference alone (feedback linearization's thrust integrators, the dynamic
extension of its design, are its only memory); the mixer then makes rotor speeds of it.

``estimator()`` builds the estimator the design assumes: the measurement read directly
(the thesis's full state measurement) by default, ``lqg``'s Kalman filter for it. The
pipeline owns it, feeds it the applied command explicitly and hands the same estimate to
the flight executive and to ``control``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from flightstack.estimation.base import Estimator, Wrench
from flightstack.estimation.direct import DirectEstimator
from flightstack.messages import Reference, State
from flightstack.params import VehicleParams

__all__ = ["Controller", "Wrench"]


class Controller(ABC):
    """Base of the controllers; subclasses set ``name`` and implement ``control``."""

    name: str = ""

    def __init__(self, params: VehicleParams, rate_hz: float):
        if not (np.isfinite(rate_hz) and rate_hz > 0):
            raise ValueError(f"loop rate must be positive, got {rate_hz!r}")
        self.params = params
        self.rate_hz = float(rate_hz)
        self.period_s = 1.0 / self.rate_hz

    def reset(self, state: State) -> None:
        """Start from ``state`` (at rest at the trajectory's first point, in the thesis's runs)."""

    def estimator(self) -> Estimator:
        """A new estimator of the kind this design assumes (default: the measurement read directly)."""
        return DirectEstimator(self.params, self.period_s)

    @abstractmethod
    def control(self, state: State, reference: Reference) -> Wrench:
        """The wrench to apply for ``reference`` from the state ``state``."""
