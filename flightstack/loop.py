"""``flightstack run``: the vehicle's executive, in lockstep with the sitl over MAVLink HIL.

The clock is the sensors' ``time_usec`` (lockstep): every HIL_SENSOR + ODOMETRY pair is
one tick. Per tick: the pair becomes ``SensorData`` (``link/hil.py``), the control
pipeline (``control/pipeline.py``: estimate, delay compensation, reference, controller,
mixer) makes the command for one period later, and a HIL_ACTUATOR_CONTROLS answering the
sample's ``time_usec`` goes back. What to fly is the flight executive's
(``mission/flight.py``, through ``vehicle.py``): with autostart it arms, takes off, flies
the mission, hovers and lands, and the run ends at touchdown. The vehicle announces itself with HEARTBEATs until the
first sensors arrive, and ends with a HEARTBEAT in MAV_STATE_POWEROFF.

Against a sitl on the wall clock (``sitl serve --realtime``) the same loop answers each
sample as it arrives, as PX4 runs its controllers on the IMU's data: the answer is on its
way within the tick's compute time, so it takes effect at the sitl's next tick. Should
the vehicle fall behind, it answers the newest sample that has arrived (the older ones
are dropped and counted in ``dropped``), never a backlog.

**Real time** (``realtime=True``): the vehicle ticks on its own monotonic clock at the
loop rate on absolute deadlines (``flightstack/scheduler.py``). At each tick it takes the
newest complete sample that has arrived (older ones are dropped and counted) and answers
it; a tick with no new sample does nothing. The period error, overruns and compute time
are in the summary.

Failsafe: no sensors for ``sensor_timeout_s`` -> the motors are commanded to stop
(disarmed), a clear message, exit status 3. That timer runs only once the sensors have
started: before the first sample the vehicle waits for the simulator (which may be
loading or compiling its kernels), says so once ``sensor_timeout_s`` has passed, and gives
up after ``startup_timeout_s`` with a message that names where it waited, exit status 3.
The silence is counted in the time the vehicle spent waiting (the socket's timeouts; in real time, its ticks
without a sample), not on the wall clock, so a pause of the whole machine is not taken for a sensor loss.

Onboard log (CSV with a header, ``LOG_COLUMNS``): per tick ``time_usec`` of the sample
answered, the mode after the tick, the reference position [m] ENU (the measured position
while on the ground), the measured position [m] ENU, the rotor commands [rad/s] (zeros
with the motors stopped), the saturation flag, the tick's compute time [us] (decoding
the sample, the vehicle's logic, encoding and sending the answer, and the ground-station
services when there are any) and, in real time, the
tick's period error [us] (start minus deadline; nan when the vehicle ticks on the
sensors).
"""

from __future__ import annotations

import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from flightstack.control.pipeline import StageTimes
from flightstack.histogram import LogHistogram
from flightstack.link.ground import GroundLink
from flightstack.link.hil import HilLink, battery_status, gps_fix, sensor_data
from flightstack.link.udp import LoopbackEndpoint
from flightstack.messages import BatteryStatus, GpsFix, SensorData
from flightstack.mission.commander import Mode
from flightstack.rates import RateTable
from flightstack.scheduler import DeadlineScheduler
from flightstack.vehicle import Vehicle

EXIT_SENSOR_LOSS = 3
LOG_COLUMNS = ("time_usec,mode,ref_x,ref_y,ref_z,est_x,est_y,est_z,cmd1,cmd2,cmd3,cmd4,saturated,compute_us,"
               "period_error_us")
TRACKED = (Mode.TAKEOFF, Mode.HOLD, Mode.MISSION)
"""the modes whose ticks count in the tracking RMSE (landing aims below the ground on purpose)"""


@dataclass
class RunSummary:
    ticks: int
    flown_s: float
    rmse_m: float
    """RMSE of the measured position against the reference (the vehicle never sees the truth)"""
    compute_us_median: float
    compute_us_p99: float
    wall_s: float
    status: int
    reason: str
    timing: dict
    """real time: the scheduler's period error, overruns and compute time; {} in lockstep"""
    dropped: int = 0
    """real time: samples superseded by a newer one before a tick took them"""
    events: list = field(default_factory=list)
    """(time_usec, what happened): the mode changes and the failsafe"""
    stages_us: dict = field(default_factory=dict)
    """p50 / p99 / max [us] per stage of the ticks the controller ran: estimate, predict, reference,
    control, mixer; link (decoding the sample, encoding and sending the answer) and gcs (the ground-station
    services, ``link/ground.py``) on every tick"""


class _Rms:
    """The root mean square of the tracking errors [m] in fixed memory; NaN before the first."""

    def __init__(self):
        self.count, self._sum_sq, self.last = 0, 0.0, math.nan

    def add(self, error_m: float) -> None:
        self.count, self._sum_sq, self.last = self.count + 1, self._sum_sq + error_m * error_m, error_m

    @property
    def value(self) -> float:
        return math.sqrt(self._sum_sq / self.count) if self.count else math.nan


class HilInbox:
    """The sitl's messages as they arrive: the GPS fixes and battery readings kept until the next tick takes them,
    HIL_SENSOR and ODOMETRY collected by ``time_usec`` into samples."""

    def __init__(self):
        self.pending: dict[int, dict] = {}
        self._gps: GpsFix | None = None
        self._battery = None

    def take(self, msg) -> SensorData | None:
        """The SensorData of a pair once both its messages are in, else None (a fix or battery reading is kept)."""
        kind = msg.get_type()
        if kind == "HIL_GPS":
            self._gps = gps_fix(msg)
            return None
        if kind == "BATTERY_STATUS":
            self._battery = msg
            return None
        if kind not in ("HIL_SENSOR", "ODOMETRY"):
            return None
        pair = self.pending.setdefault(msg.time_usec, {})
        pair[kind] = msg
        if len(pair) < 2:
            return None
        for t in [t for t in self.pending if t <= msg.time_usec]:  # this pair, and halves that never completed
            del self.pending[t]
        return sensor_data(pair["HIL_SENSOR"], pair["ODOMETRY"])

    def extras(self, time_usec: int) -> tuple[GpsFix | None, BatteryStatus | None]:
        """The newest fix and battery reading since the last call (None: none came), the reading stamped
        ``time_usec``."""
        gps, battery = self._gps, self._battery
        self._gps = self._battery = None
        return gps, None if battery is None else battery_status(battery, time_usec)


class VehicleLoop:
    def __init__(self, vehicle: Vehicle, *, sitl: tuple[str, int] = ("127.0.0.1", 4560), port: int = 0,
                 sensor_timeout_s: float = 2.0, startup_timeout_s: float = 60.0, end_s: float | None = None,
                 log_path: str | None = None,
                 realtime: bool = False, verbose: bool = False, end_reason: str = "mission complete",
                 rates: RateTable | None = None, ground: GroundLink | None = None):
        self.vehicle = vehicle
        self.sitl = sitl
        self.sensor_timeout_s = sensor_timeout_s
        self.startup_timeout_s = startup_timeout_s
        """how long to wait for the first sample [s]"""
        self.end_usec = None if end_s is None else round(end_s * 1e6)
        self.end_reason = end_reason
        """what the summary says when the run ends at ``end_s``"""
        rate = vehicle.pipeline.controller.rate_hz
        self.rates = rates if rates is not None else RateTable(rate, {"log": rate, "progress": 1.0})
        if self.rates.base_rate_hz != rate:
            raise ValueError(
                f"the rates table's base {self.rates.base_rate_hz:g} Hz is not the control rate {rate:g} Hz")
        self.link = HilLink(1, 1)
        self.endpoint = LoopbackEndpoint(port, log_path, LOG_COLUMNS)
        self.sock = self.endpoint.sock
        self.omega_max = vehicle.pipeline.controller.params.omega_max_rad_s
        self.realtime = realtime
        self.verbose = verbose
        self.dropped = 0
        self.events: list[tuple[int, str]] = []
        self._decode_ns = 0
        self._t_usec = 0
        self._started = False
        """the sensors have started (until then the vehicle announces itself with HEARTBEATs)"""
        self._waiting_said = False
        self.ground = ground
        """the MAVLink services to the ground station (link/ground.py), or None"""

    def close(self) -> None:
        self.endpoint.close()

    def _heartbeat(self, state: int) -> None:
        hb = mavlink.MAVLink_heartbeat_message(
            mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_GENERIC, 0, 0, state, 3)
        self.sock.sendto(self.link.pack(hb), self.sitl)

    def _sensor_timeout_s(self) -> float:
        """How long the sensors may be silent: the failsafe's timeout once they have started, else the startup's."""
        return self.sensor_timeout_s if self._started else self.startup_timeout_s

    def _announce(self, waited_s: float) -> None:
        """Before the first sample: a HEARTBEAT for the sitl, and once the sensor timeout has passed, a line."""
        self._heartbeat(mavlink.MAV_STATE_STANDBY)
        if waited_s > self.sensor_timeout_s and not self._waiting_said:
            self._waiting_said = True
            print(f"flightstack run: waiting for the simulator's sensors at {self.sitl[0]}:{self.sitl[1]} "
                  f"(up to {self.startup_timeout_s:g} s, --startup-timeout)", file=sys.stderr, flush=True)

    def _next_sample(self, timeout_s: float, pending: HilInbox):
        """The next complete (HIL_SENSOR, ODOMETRY) pair within ``timeout_s`` of waiting, or None; if newer ones
        have arrived meanwhile (a vehicle behind a sitl on the wall clock), the newest, the older ones dropped and
        counted.

        None means that nothing came while the vehicle waited, not that the wall clock moved: the wait is counted in
        the slices the socket was asked to wait, so a pause of the whole machine (a suspended laptop, a migrated
        virtual machine: both processes frozen, the sitl too) does not count as silence, and past the timeout what
        is already in the socket is read once more."""
        waited = 0.0
        while waited < timeout_s:
            slice_s = max(min(timeout_s - waited, 0.5), 1e-4)
            self.sock.settimeout(slice_s)
            t_wait = time.monotonic()
            try:
                data, _ = self.sock.recvfrom(65536)
            except TimeoutError:
                waited += slice_s  # what was asked for: a frozen process's slice lasts longer on the wall clock
                if not self._started:
                    self._announce(time.monotonic() - self._wall0)
                continue
            waited += min(time.monotonic() - t_wait, slice_s)
            t0 = time.perf_counter_ns()
            for msg in self.link.parse(data):
                sample = pending.take(msg)
                if sample is not None:
                    decode_ns = time.perf_counter_ns() - t0
                    newer = self._newest_sample(pending)
                    if newer is not None:
                        self.dropped += 1
                        sample = newer
                    self._decode_ns += decode_ns
                    return sample
        return self._newest_sample(pending)

    def _newest_sample(self, pending: HilInbox):
        """Real time: everything that has arrived, without waiting; the newest complete sample or None."""
        newest, t0 = None, time.perf_counter_ns()
        for msg in self.endpoint.waiting(self.link.parse):
            sample = pending.take(msg)
            if sample is not None:
                if newest is not None:
                    self.dropped += 1
                newest = sample
        self._decode_ns = time.perf_counter_ns() - t0
        return newest

    def _samples(self, pending: HilInbox, sched):
        """The samples to answer, one per tick: blocking in lockstep, on the scheduler in real time.
        Yields None once the sensors have been silent for sensor_timeout_s (startup_timeout_s before the first)."""
        empty = 0  # real time: ticks since the last sample (a pause of the machine skips ahead: one tick)
        while True:
            if not self.realtime:
                yield self._next_sample(self._sensor_timeout_s(), pending)
                continue
            sched.wait()
            m = self._newest_sample(pending)
            if m is not None:
                empty = 0
                yield m
            elif (empty := empty + 1) * sched.period_s > self._sensor_timeout_s():
                yield None
            elif not self._started and sched.k % 50 == 0:
                self._announce(time.monotonic() - self._wall0)

    def run(self) -> RunSummary:
        p = self.vehicle.pipeline
        pending = HilInbox()
        errors, compute = _Rms(), LogHistogram()
        wall0 = self._wall0 = time.monotonic()
        self._heartbeat(mavlink.MAV_STATE_STANDBY)
        sched = DeadlineScheduler(p.controller.rate_hz) if self.realtime else None
        stages = p.stage_times = StageTimes()
        samples = self._samples(pending, sched)
        try:
            status, reason, ticks, t_usec = self._ticks(samples, pending, sched, stages, errors, compute)
        except KeyboardInterrupt as exc:  # SIGINT, or SIGTERM made one by the command line
            status, reason = 0, f"stopped ({exc or 'SIGINT'})"
            ticks, t_usec = compute.count, self._t_usec
        self._heartbeat(mavlink.MAV_STATE_POWEROFF)
        return RunSummary(ticks, t_usec * 1e-6, errors.value, compute.quantile(0.5), compute.quantile(0.99),
                          time.monotonic() - wall0, status, reason,
                          sched.stats.summary() if sched is not None else {}, self.dropped, list(self.events),
                          stages.summary())

    def _ticks(self, samples, pending, sched, stages, errors, compute):
        v = self.vehicle
        status, reason, ticks, t_usec, said = 0, self.end_reason, 0, 0, None
        while self.end_usec is None or t_usec < self.end_usec:
            m = next(samples)
            if m is None:
                self.sock.sendto(self.link.actuators(np.zeros(4), self.omega_max, t_usec, armed=False, lockstep=True),
                                 self.sitl)
                status, reason = EXIT_SENSOR_LOSS, (
                    f"failsafe: no sensors for {self.sensor_timeout_s:g} s, motors stopped" if self._started else
                    f"no sensors from the simulator at {self.sitl[0]}:{self.sitl[1]} within "
                    f"{self.startup_timeout_s:g} s: is `sitl serve` running on that port? Motors stopped")
                self.events.append((t_usec, reason))
                print(f"flightstack run: {reason}", file=sys.stderr, flush=True)
                break
            self._started = True
            c0 = time.perf_counter_ns()
            estimate, commanded = v.estimate(m), []  # what the services, the executive and the controller see
            ce = time.perf_counter_ns()
            if self.ground is not None:
                now_s = time.monotonic()
                gps, battery = pending.extras(m.time_usec)
                commanded = self.ground.before_tick(m, estimate, now_s, gps=gps, battery=battery)
            cg = time.perf_counter_ns()
            out = v.tick(m, estimate)
            c1 = time.perf_counter_ns()
            self.sock.sendto(self.link.actuators(out.rotor_speed, self.omega_max, m.time_usec, armed=out.armed,
                                                 lockstep=True), self.sitl)
            c2 = time.perf_counter_ns()
            if self.ground is not None:
                self.ground.after_tick(m, estimate, out, now_s)
            c3 = time.perf_counter_ns()
            stages.add(link=self._decode_ns + c2 - c1)
            if self.ground is not None:
                stages.add(gcs=cg - ce + c3 - c2)
            tick_us = (self._decode_ns + c3 - c0) / 1e3
            compute.add(tick_us)
            if self.ground is not None:
                self.ground.note_tick_time(tick_us * 1e-6)
            if sched is not None:
                sched.record_compute(tick_us * 1e-6)
            t_usec = self._t_usec = m.time_usec
            for tr in (*commanded, *out.transitions):
                what = tr.reason if tr.accepted else f"refused: {tr.reason}"
                self.events.append((t_usec, what))
                if self.verbose:
                    print(f"flightstack run: t = {t_usec * 1e-6:.3f} s: {what}", file=sys.stderr, flush=True)
            ref = v.executive.at(t_usec * 1e-6).sample.pos if v.executive.phase is not None else m.pos
            if out.mode in TRACKED:
                errors.add(float(np.linalg.norm(m.pos - ref)))
            late = sched.stats.period_error_us.last if sched is not None else math.nan
            if self.verbose and self.rates.is_due("progress", ticks) and errors.count:
                print(f"flightstack run: t = {t_usec * 1e-6:6.1f} s  {out.mode.value:<8} altitude {m.pos[2]:6.2f} m  "
                      f"speed {np.linalg.norm(m.vel):5.2f} m/s  error {errors.last * 100:5.2f} cm", file=sys.stderr,
                      flush=True)
            if self.endpoint.log and self.rates.is_due("log", ticks):
                self.endpoint.write_row(",".join([str(t_usec), out.mode.value,
                                                  *(repr(float(x)) for x in (*ref, *m.pos, *out.rotor_speed)),
                                                  str(int(out.saturated)), f"{tick_us:.1f}", f"{late:.1f}"]))
            ticks += 1
            if v.executive.finished and v.executive.autostart:
                reason = "landed and disarmed"
                break
            if v.executive.prearm not in (None, said):
                said = v.executive.prearm
                print(f"flightstack run: {said}; not arming yet", file=sys.stderr, flush=True)
        return status, reason, ticks, t_usec
