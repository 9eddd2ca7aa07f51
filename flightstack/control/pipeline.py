"""One control tick, as the vehicle runs it: measurement in, rotor command out.

At tick k the vehicle holds the measurement taken at t_{k-1}; the command it computes
now is applied at t_k and held to t_{k+1} (one sample of computation delay, zero-order
hold, chapter 4). Per tick::

    estimate(measurement at t_{k-1})                          the estimator
      -> predict to t_k under the command applied meanwhile   the estimator (if delay compensation is on)
      -> reference at t_k -> control -> mix (per-rotor limits) -> Command(t_k)
      -> applied(t_k, the mixer's wrench, the reference)      back to the estimator

The estimator is a stage of its own (``estimation/base.py``), made by the controller
(``Controller.estimator()``: the design says which one it assumes) and owned here: it is
told the applied command explicitly, and its estimate is the one the flight executive's
mode logic sees as well (``vehicle.py`` asks for it with ``estimate`` before the tick and
passes it back in). ``control`` is a function of (state, reference).

Without compensation the controller takes the estimate at t_{k-1} as if it were current.
The references for the whole trajectory are computed once, in one vectorized pass at the
loop's tick times (trajectory sample and flatness map); a tick then looks its reference
up. After the trajectory's end the reference is the hover at its last point.
"""

from __future__ import annotations

import time
from dataclasses import fields
from typing import Protocol

import numpy as np

from flightstack.control.base import Controller
from flightstack.estimation.base import Estimator, Wrench
from flightstack.histogram import LogHistogram
from flightstack.messages import Command, FlatSample, Reference, SensorData, State
from flightstack.model.flatness import FlatnessMap
from flightstack.model.mixer import Mixer
from flightstack.trajectory.base import Trajectory


def _columns(stacked, cls) -> tuple:
    """The fields of a stacked FlatSample or Reference, in the order of ``cls``'s fields: (name, array, nested),
    nested being the columns of a stacked FlatSample field (None for an array field)."""
    out = []
    for f in fields(cls):
        v = getattr(stacked, f.name)
        if isinstance(v, FlatSample):
            out.append((f.name, None, _columns(v, FlatSample)))
        else:
            out.append((f.name, np.asarray(v), None))
    return tuple(out)


def _row(columns: tuple, k: int, cls):
    """Row k of stacked columns (``_columns``) as a single ``cls``: views into the stacked arrays, scalars as
    floats, built without the per-field checks of a frozen dataclass's ``__init__`` (they cost most of the
    25 us a row took, in every tick)."""
    row = object.__new__(cls)
    values = row.__dict__
    for name, column, nested in columns:
        if nested is not None:
            values[name] = _row(nested, k, FlatSample)
        else:
            x = column[k]
            values[name] = float(x) if column.ndim == 1 else x
    return row


class ReferenceTable:
    """The references at every tick time k / rate of a trajectory, computed in one vectorized pass; each row
    is unpacked into its ``Reference`` when first looked up (unpacking them all up front cost some 25 us a
    row, most of a second for a long mission, in the tick that starts it)."""

    def __init__(self, trajectory: Trajectory, flatness: FlatnessMap, rate_hz: float, tail_s: float = 0.0):
        n = int(np.ceil((trajectory.duration + tail_s) * rate_hz)) + 2
        self.rate_hz = rate_hz
        self._stacked = flatness.reference(trajectory.sample(np.arange(n) / rate_hz))
        self._columns = _columns(self._stacked, Reference)
        self._rows: list[Reference | None] = [None] * n

    def __len__(self) -> int:
        return len(self._rows)

    @property
    def stacked(self) -> Reference:
        """Every row at once: the one vectorized pass, its fields stacked over the tick times (read-only use)."""
        return self._stacked

    def at(self, time_s: float) -> Reference:
        k = min(max(round(time_s * self.rate_hz), 0), len(self._rows) - 1)
        row = self._rows[k]
        if row is None:
            row = self._rows[k] = _row(self._columns, k, Reference)
        return row


class ReferenceSource(Protocol):
    def at(self, time_s: float) -> Reference:
        """The reference for time ``time_s`` [s]."""
        ...


class ControlPipeline:
    """A controller, its estimator, its reference and the mixer, ticking at the controller's rate.

    Setting ``controller`` (a rebuilt one, a parameter change in flight) gives the pipeline that
    controller's new estimator.

    ``references`` is anything with ``at(time_s)``: a ``ReferenceTable`` of one trajectory
    (``following``), or the flight executive, whose phases change during a flight. It may
    be replaced between ticks; ``table(trajectory)`` makes the references of a trajectory
    with this pipeline's flatness map and rate."""

    def __init__(self, controller: Controller, references: ReferenceSource | None = None, *,
                 delay_compensation: bool = True, mixer: Mixer | None = None):
        self.controller = controller  # and its estimator
        self.mixer = mixer if mixer is not None else Mixer(controller.params)
        self.flatness = FlatnessMap(controller.params, self.mixer)
        self.references = references
        self.delay_compensation = bool(delay_compensation)
        self.period_usec = round(1e6 / controller.rate_hz)
        p = controller.params
        self.applied: Wrench = (p.weight_n, np.zeros(3))  # what the actuators hold now
        self.stage_times: StageTimes | None = None

    @property
    def controller(self) -> Controller:
        return self._controller

    @controller.setter
    def controller(self, controller: Controller) -> None:
        self._controller = controller
        self.estimator: Estimator = controller.estimator()

    @classmethod
    def following(cls, controller: Controller, trajectory: Trajectory, *, delay_compensation: bool = True,
                  tail_s: float = 0.0, mixer: Mixer | None = None) -> ControlPipeline:
        """A pipeline that follows one trajectory (and hovers ``tail_s`` at its end)."""
        pipeline = cls(controller, delay_compensation=delay_compensation, mixer=mixer)
        pipeline.references = pipeline.table(trajectory, tail_s)
        return pipeline

    def table(self, trajectory: Trajectory, tail_s: float = 0.0) -> ReferenceTable:
        return ReferenceTable(trajectory, self.flatness, self.controller.rate_hz, tail_s)

    def reset(self, state: State, wrench: Wrench | None = None) -> None:
        """Start controller and estimator at ``state``, with ``wrench`` (default: the one held now) in force."""
        self.controller.reset(state)
        if wrench is not None:
            self.applied = wrench
        self.estimator.reset(state, self.applied)

    def estimate(self, measurement: SensorData) -> State:
        """The estimator's state at ``measurement``'s time (its one step for this measurement: pass the result
        to ``tick``). With ``stage_times`` set its wall time is recorded."""
        t0 = time.perf_counter_ns() if self.stage_times else 0
        state = self.estimator.estimate(measurement)
        if self.stage_times:
            self.stage_times.add(estimate=time.perf_counter_ns() - t0)
        return state

    def tick(self, measurement: SensorData, estimate: State | None = None) -> Command:
        """The command to apply one period after ``measurement`` was taken; ``estimate`` the estimator's state
        for it when the caller asked for it already (``estimate``), so the estimator steps once per measurement.

        With ``stage_times`` set (a StageTimes), the wall time of each stage is recorded."""
        c, clock = self.controller, self.stage_times
        state = self.estimate(measurement) if estimate is None else estimate
        t1 = time.perf_counter_ns() if clock else 0
        if self.delay_compensation:
            state = self.estimator.predict(state, self.applied, c.period_s)
        t2 = time.perf_counter_ns() if clock else 0
        apply_usec = measurement.time_usec + self.period_usec
        reference = self.references.at(apply_usec * 1e-6)
        t3 = time.perf_counter_ns() if clock else 0
        thrust, torque = c.control(state, reference)
        t4 = time.perf_counter_ns() if clock else 0
        out = self.mixer.allocate(thrust, torque)
        self.applied = (out.thrust, out.torque)
        self.estimator.applied(apply_usec, self.applied, reference)
        if clock:
            clock.add(predict=t2 - t1, reference=t3 - t2, control=t4 - t3, mixer=time.perf_counter_ns() - t4)
        return Command(apply_usec, out.thrust, out.torque, out.rotor_speed, out.saturated)


class StageTimes:
    """Wall time per stage of each tick, for ``sitl timing`` and the benchmarks: a histogram per stage [us], in
    fixed memory (``histogram.LogHistogram``)."""

    STAGES = ("estimate", "predict", "reference", "control", "mixer", "link", "gcs")

    def __init__(self):
        self.us: dict[str, LogHistogram] = {name: LogHistogram() for name in self.STAGES}

    def add(self, **stage_ns: int) -> None:
        """Each stage's time [ns] of one tick."""
        for name, ns in stage_ns.items():
            self.us[name].add(ns * 1e-3)

    def summary(self) -> dict[str, dict[str, float]]:
        """p50 / p99 / max [us] of each stage that was timed."""
        return {name: h.summary() for name, h in self.us.items() if h.count}
