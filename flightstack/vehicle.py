"""One tick of the vehicle's logic, without I/O or clock: flight executive, then control or motors off.

Per sample: the executive (``mission/flight.py``) makes its automatic transitions from
the measured state; in a flying mode the control pipeline computes the rotor commands
for one period later (``control/pipeline.py``), otherwise the motors are commanded to
stop. The wiring (``loop.py``) feeds samples in and sends the output; tests feed the
same class from an in-process plant.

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

    def tick(self, measurement: SensorData, measured: State | None = None) -> TickOutput:
        """``measured``: the state read directly from ``measurement``, if the caller has it already."""
        ex, p = self.executive, self.pipeline
        was = ex.mode
        measured = measured if measured is not None else state_from_measurement(measurement)
        transitions = tuple(ex.update(measured, measurement.time_usec))
        apply_usec = measurement.time_usec + p.period_usec
        if not ex.mode.airborne:
            self._flying = False
            return TickOutput(apply_usec, STOPPED, ex.mode is Mode.ARMED, ex.mode, False, transitions)
        if not self._flying:
            on_rotors = was.airborne  # started in the air: hovering; from the ground: rotors stopped
            wrench = None if on_rotors else (0.0, np.zeros(3))
            p.reset(measured, wrench)
            self._flying = True
        cmd = p.tick(measurement)
        return TickOutput(cmd.time_usec, cmd.rotor_speed, True, ex.mode, cmd.saturated, transitions)
