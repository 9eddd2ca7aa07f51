"""One tick of the vehicle's logic, without I/O or clock: flight executive, then control or motors off.

Per sample: the estimate first (``estimate``), then the executive (``mission/flight.py``)
makes its automatic transitions from it; in a flying mode the control pipeline computes
the rotor commands for one period later from the same estimate (``control/pipeline.py``),
otherwise the motors are commanded to stop. In flight the estimate is the pipeline's
estimator's (a Kalman filter for ``lqg``); on the ground, with the rotors stopped and the
vehicle resting on its feet where no flight model holds, it is the measurement read
directly, and the estimator starts from it at takeoff (that sample's estimate is the
measurement's; the next one is the estimator's first step). The wiring (``loop.py``) feeds
samples in and sends the output; tests feed the same class from an in-process plant.

The controller starts from the measured state on the tick the vehicle starts flying:
at takeoff the rotors were stopped, so the delay compensation starts from zero thrust;
a vehicle that starts in the air (``airborne``) is hovering on its rotors.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from flightstack.control.pipeline import ControlPipeline
from flightstack.estimation.direct import state_from_measurement
from flightstack.messages import SensorData, State
from flightstack.mission.commander import Mode, Transition
from flightstack.mission.flight import FlightExecutive, Reached

STOPPED = np.zeros(4)
STOPPED.setflags(write=False)  # handed out as the command of every tick with the motors stopped


@dataclass(frozen=True)
class TickOutput:
    time_usec: int
    """apply time [us] of the command: one period after the sample it answers"""
    rotor_speed: np.ndarray
    """rotor speed commands [rad/s], (4,); zeros when the motors are stopped"""
    armed: bool
    mode: Mode
    """the mode after this tick's transitions"""
    saturated: bool
    """the mixer clamped or scaled the command"""
    transitions: tuple[Transition | Reached, ...]
    """what changed at this tick, in order: mode changes and waypoints reached"""


class Vehicle:
    def __init__(self, pipeline: ControlPipeline, executive: FlightExecutive):
        self.pipeline = pipeline
        self.executive = executive
        pipeline.references = executive
        self._flying = False

    @property
    def mode(self) -> Mode:
        return self.executive.mode

    def estimate(self, measurement: SensorData) -> State:
        """The state this sample gives, for the executive and the controller alike (module docstring); call it
        once per sample and pass it to ``tick``."""
        if self._flying:
            return self.pipeline.estimate(measurement)
        return state_from_measurement(measurement)

    def tick(self, measurement: SensorData, estimate: State | None = None) -> TickOutput:
        """``estimate``: this sample's ``estimate()``, if the caller has asked for it already."""
        ex, p = self.executive, self.pipeline
        was = ex.mode
        state = estimate if estimate is not None else self.estimate(measurement)
        transitions = tuple(ex.update(state, measurement.time_usec))
        apply_usec = measurement.time_usec + p.period_usec
        if not ex.mode.airborne:
            self._flying = False
            return TickOutput(apply_usec, STOPPED, ex.mode is Mode.ARMED, ex.mode, False, transitions)
        if not self._flying:
            on_rotors = was.airborne  # started in the air: hovering; from the ground: rotors stopped
            wrench = None if on_rotors else (0.0, np.zeros(3))
            p.reset(state, wrench)
            self._flying = True  # the estimator starts at this sample's state: the next sample is its first step
        cmd = p.tick(measurement, state)
        return TickOutput(cmd.time_usec, cmd.rotor_speed, True, ex.mode, cmd.saturated, transitions)
