"""``sitl serve``: the plant process behind MAVLink 2 on UDP, in lockstep with the vehicle.

Protocol (docs/architecture.md, "The two processes"; the messages and their frames in docs/frames.md, "The sitl
boundary (MAVLink HIL)", and ``flightstack/link/hil.py``):

1. The sitl binds ``127.0.0.1:port`` (4560) and waits (``connect_timeout_s``, 30 s) for the
   vehicle's HEARTBEAT, which tells it where to send.
2. Per tick k: it samples the sensors at t_k and sends HIL_SENSOR and ODOMETRY in one
   datagram, then waits for the HIL_ACTUATOR_CONTROLS whose ``time_usec`` is t_k. That
   answer takes effect at t_{k+1}: the plant runs [t_k, t_{k+1}] under the command held
   so far, then holds the answer (``sitl/world.py``).
3. An answer to an older sample (late) or a second answer to the same sample (duplicate)
   is counted and ignored. Controls outside [0, 1] are reported and answered with motors
   stopped. No answer within ``timeout_s`` is reported on stderr; the server then stops
   (``on_timeout="stop"``) or keeps waiting (``"wait"``), reporting every timeout.
4. A HEARTBEAT with ``system_status`` MAV_STATE_POWEROFF from the vehicle ends the run
   cleanly; so does SIGINT/SIGTERM (handled by the caller) and the ``duration_s`` limit.

**Real time** (``realtime=True``): the same messages on the wall clock. Tick k starts at
its absolute deadline (``flightstack/scheduler.py``); between ticks the sitl receives,
and stamps each answer's arrival (the latency of sample k is the time from sending it to
the arrival of its answer). At each tick the newest answer received so far takes effect,
as an actuator would take it: on time, the answer to sample k arrives before tick k + 1;
a tick at which it has not arrived counts as missed, and the previous command is held
until a newer one arrives (a late answer still takes effect at the next tick if nothing
newer came; an answer older than the one held is ignored; both count as late). The
link can be impaired (``impairment``: latency, jitter, drops each way,
``sitl/impairment.py``). When
the vehicle has sent nothing over ``timeout_s`` worth of samples (counted in samples sent, not on the wall
clock, so that a pause of the whole machine, which froze the vehicle too, is not taken for its silence) the sitl
reports it once and holds the last command (real time does not stop for it); the run ends at ``duration_s``, on POWEROFF or
on a signal. The period error and the compute time per tick are reported at the end, as
p50 / p99 / max kept in fixed memory (``flightstack/histogram.py``), and so is the latency:
it is measured for the answers that arrive within ``LATENCY_WINDOW_S`` of their sample (a
later one counts as late, without a latency). The timing log (``timing_log_path``) gets
each tick's row as its sample leaves that window, so neither grows with the run.

Every tick appends a row to the truth log: ``time_usec``, the true position [m] ENU,
velocity [m/s] ENU, quaternion (w, x, y, z) ENU<-FLU, body rate [rad/s] FLU, rotor
speeds [rad/s], the rotor commands held over the tick [rad/s], and the battery's terminal
voltage [V], current [A] and state of charge [0..1] (nan without a battery): 25 columns of a
CSV file with a header line.

**Navigation sensors and battery** (``nav``, ``battery``): the GPS fixes (HIL_GPS) and the
battery monitor's reading (BATTERY_STATUS, 10 Hz) due at a tick travel in its datagram, before
HIL_SENSOR (which carries the magnetometer and barometer fields when they are due); a sensor
failed by ``--fail`` sends nothing over its span (``sitl/nav_sensors.py``).
"""

from __future__ import annotations

import math
import select
import sys
import time
from dataclasses import dataclass, field

import numpy as np
from pymavlink.dialects.v20 import common as mavlink

from flightstack.histogram import LogHistogram
from flightstack.link.hil import HilLink, battery_message, odometry_covariances, rotor_command
from flightstack.link.udp import LoopbackEndpoint
from flightstack.scheduler import DeadlineScheduler
from sitl.battery import Battery
from sitl.impairment import DelayLine, LinkImpairment
from sitl.nav_sensors import NavSensors

BATTERY_RATE_HZ = 10.0
"""how often the battery monitor reports [Hz]"""
LATENCY_WINDOW_S = 2.0
"""real time: an answer's latency is measured when it arrives within this [s] of its sample"""
TIMING_COLUMNS = "time_usec,period_error_us,compute_us,latency_us"
LOG_COLUMNS = ("time_usec,x,y,z,vx,vy,vz,qw,qx,qy,qz,p,q,r,w1,w2,w3,w4,cmd1,cmd2,cmd3,cmd4,battery_v,battery_a,battery_soc")


@dataclass
class ServeStats:
    ticks: int = 0
    late: int = 0
    duplicates: int = 0
    bad_commands: int = 0
    timeouts: int = 0
    missed: int = 0
    reason: str = ""
    timing: dict = field(default_factory=dict)
    wall_s: float = 0.0
    events: list[str] = field(default_factory=list)


class SitlServer:
    def __init__(self, world, *, port: int = 4560, rate_hz: float = 250.0, timeout_s: float = 2.0,
                 on_timeout: str = "stop", duration_s: float | None = None, log_path: str | None = None,
                 connect_timeout_s: float = 30.0, realtime: bool = False, impairment: LinkImpairment | None = None,
                 timing_log_path: str | None = None, nav: NavSensors | None = None, battery: Battery | None = None,
                 battery_rate_hz: float = BATTERY_RATE_HZ):
        """``nav`` adds the GPS, magnetometer and barometer (``sitl/nav_sensors.py``), ``battery`` the battery
        monitor's BATTERY_STATUS at ``battery_rate_hz`` (``sitl/battery.py``); None: not simulated."""
        if on_timeout not in ("stop", "wait"):
            raise ValueError(f"on_timeout must be 'stop' or 'wait', got {on_timeout!r}")
        self.world = world
        self.period_usec = round(1e6 / rate_hz)
        self.timeout_s = timeout_s
        self.connect_timeout_s = connect_timeout_s
        self.realtime = realtime
        self.rate_hz = rate_hz
        self.on_timeout = on_timeout
        self.duration_usec = None if duration_s is None else round(duration_s * 1e6)
        self.link = HilLink(1, 200)
        self.covariances = odometry_covariances(world.noise)
        self.endpoint = LoopbackEndpoint(port, log_path, LOG_COLUMNS)
        self.sock, self.port = self.endpoint.sock, self.endpoint.port
        self.vehicle: tuple[str, int] | None = None
        self.stats = ServeStats()
        self._last_answered = -1
        self.impairment = impairment if impairment is not None else LinkImpairment()
        if self.impairment.active and not realtime:
            raise ValueError("link latency, jitter and drops need real time (--realtime): lockstep waits for answers")
        self.timing_log_path = timing_log_path
        self.nav, self.battery = nav, battery
        self._battery_period_usec, self._battery_next_usec = round(1e6 / battery_rate_hz), 0
        self.latency_us = LogHistogram()
        """real time: the time from sending a sample to the arrival of its answer [us]"""
        self._window: dict[int, list[float]] = {}
        """real time: sample time_usec -> [time_usec, sent (monotonic [s]), period error [us], compute [us], latency
        [us]] of the ticks of the last ``LATENCY_WINDOW_S``, oldest first"""
        self._timing_log = None

    def close(self) -> None:
        self.endpoint.close()

    def _say(self, message: str) -> None:
        self.stats.events.append(message)
        print(f"sitl serve: {message}", file=sys.stderr, flush=True)

    def _sample(self):
        """Sample the sensors now: (the sample, one datagram of the GPS fixes and battery reading due now, then
        HIL_SENSOR + ODOMETRY)."""
        sample, extra = self.world.sample(), []
        t_usec = self.world.plant.time_usec
        if self.nav is not None:
            sample, fixes = self.nav.step(self.world.plant, sample)
            extra += [self.link.gps(f) for f in fixes]
        if self.battery is not None and t_usec >= self._battery_next_usec:
            self._battery_next_usec += self._battery_period_usec
            if self.nav is None or not self.nav.settings.failed("battery", t_usec):
                extra.append(self.link.pack(battery_message(self.battery.status())))
        return sample, b"".join(extra) + self.link.sensors(sample, self.covariances)

    def _advance(self, answer: np.ndarray) -> None:
        """One period of the plant under the held command (then ``answer`` is held), and of the battery under the
        rotors' speeds."""
        self.world.advance(self.period_usec, answer)
        if self.battery is not None:
            plant = self.world.plant
            self.battery.step(self.period_usec * 1e-6, plant.rotor_speed, plant.time_usec)

    def _rotors(self, msg) -> np.ndarray:
        """The rotor commands of an answer; bad controls are reported and stop the motors for the period."""
        try:
            return rotor_command(msg, self.world.truth.omega_max_rad_s)[0]
        except ValueError as exc:
            self.stats.bad_commands += 1
            self._say(f"{exc}: motors stopped for this period")
            return np.zeros(4)

    def _receive(self, deadline: float) -> list:
        self.sock.settimeout(max(deadline - time.monotonic(), 1e-4))
        try:
            data, addr = self.sock.recvfrom(65536)
        except TimeoutError:
            return []
        if self.vehicle is None:
            self.vehicle = addr
        return self.link.parse(data)

    def _wait_for_vehicle(self) -> bool:
        deadline = time.monotonic() + self.connect_timeout_s
        while time.monotonic() < deadline:
            for msg in self._receive(deadline):
                if msg.get_type() == "HEARTBEAT":
                    return True
        return False

    def _await_answer(self, t_usec: int) -> np.ndarray | None:
        """The rotor commands answering the sample at ``t_usec``; None when the vehicle quits or is gone."""
        while True:
            deadline = time.monotonic() + self.timeout_s
            while time.monotonic() < deadline:
                for msg in self._receive(deadline):
                    kind = msg.get_type()
                    if kind == "HEARTBEAT" and msg.system_status == mavlink.MAV_STATE_POWEROFF:
                        self.stats.reason = "the vehicle finished"
                        return None
                    if kind != "HIL_ACTUATOR_CONTROLS":
                        continue
                    if msg.time_usec < t_usec:  # a second answer to the last sample, or one that came too late
                        if msg.time_usec == self._last_answered:
                            self.stats.duplicates += 1
                        else:
                            self.stats.late += 1
                        continue
                    if msg.time_usec > t_usec:
                        self._say(f"answer for t = {msg.time_usec} us ahead of the sample at {t_usec} us: ignored")
                        continue
                    return self._rotors(msg)
            self.stats.timeouts += 1
            self._say(f"no actuator answer for the sample at t = {t_usec} us within {self.timeout_s:g} s")
            if self.on_timeout == "stop":
                self.stats.reason = "the vehicle stopped answering"
                return None

    def _deliver(self, data: bytes, arrival: float) -> None:
        """Real time: an answer datagram delivered at ``arrival`` (monotonic [s])."""
        self._unheard = 0
        for msg in self.link.parse(data):
            kind = msg.get_type()
            if kind == "HEARTBEAT" and msg.system_status == mavlink.MAV_STATE_POWEROFF:
                self._finished = True
            if kind != "HIL_ACTUATOR_CONTROLS":
                continue
            row = self._window.get(msg.time_usec)
            if row is not None and math.isnan(row[4]):  # the first answer to a sample still in the window
                row[4] = (arrival - row[1]) * 1e6
                self.latency_us.add(row[4])
            if msg.time_usec <= self._newest_usec:
                self.stats.late += 1  # older than a command already taken: an actuator keeps the newest
                continue
            if msg.time_usec != self._awaiting:
                self.stats.late += 1  # late for its own tick, but the newest yet: it takes effect at the next one
            self._newest_usec, self._answer = msg.time_usec, self._rotors(msg)

    def _idle(self, until: float) -> None:
        """Real time, between ticks: receive (and deliver through the impaired link) until ``until``."""
        while True:
            now = time.monotonic()
            for _, data in self._down.due(now):
                self.sock.sendto(data, self.vehicle)
            for t, data in self._up.due(now):
                self._deliver(data, t)
            if now >= until:
                return
            ready, _, _ = select.select([self.sock], [], [], max(min(until, self._down.next_due,
                                                                    self._up.next_due) - now, 0.0))
            if ready:
                self._take_arrived()

    def _take_arrived(self) -> None:
        """Real time: the datagrams that have arrived, read without waiting, delivered (or queued on the impaired
        link)."""
        arrived = time.monotonic()
        for data in self.endpoint.datagrams():
            if self.impairment.active:
                self._up.push(data, arrived)
            else:
                self._deliver(data, arrived)

    def _serve_realtime(self) -> None:
        w, sched = self.world, DeadlineScheduler(self.rate_hz)
        self._unheard = 0
        """samples sent since the vehicle was last heard from"""
        self._down, self._up = DelayLine(self.impairment), DelayLine(self.impairment)
        self._awaiting, self._answer, self._finished, self._newest_usec = None, None, False, -1
        window = math.ceil(LATENCY_WINDOW_S * self.rate_hz)
        self._timing_log = open(self.timing_log_path, "w") if self.timing_log_path else None  # noqa: SIM115
        if self._timing_log is not None:
            self._timing_log.write(TIMING_COLUMNS + "\n")
        try:
            self._run_realtime(w, sched, window)
        finally:
            while self._window:
                self._leave_window()
            if self._timing_log is not None:
                self._timing_log.close()
        self.stats.timing = sched.stats.summary()
        self.stats.timing.update(self._latency_summary(), dropped_down=self._down.dropped, dropped_up=self._up.dropped)

    def _run_realtime(self, w, sched: DeadlineScheduler, window: int) -> None:
        silent, silence = False, math.ceil(self.timeout_s * self.rate_hz)
        while self.duration_usec is None or w.plant.time_usec < self.duration_usec:
            sched.wait(self._idle)
            c0 = time.perf_counter()
            if self._finished:
                self.stats.reason = "the vehicle finished"
                break
            if self._awaiting is not None and self._newest_usec != self._awaiting:
                self.stats.missed += 1  # the previous sample's answer is not here (yet)
            if self._answer is not None:
                w.held = self._answer  # the newest answer takes effect now
            if self._unheard >= silence:
                self._take_arrived()  # what already waits first
            if self._unheard >= silence and not silent:
                self.stats.timeouts += 1
                self._say(f"no answer from the vehicle for {self.timeout_s:g} s: holding the last command")
            silent = self._unheard >= silence
            sample, data = self._sample()
            sent = time.monotonic()
            row = self._window[sample.time_usec] = [sample.time_usec, sent, sched.stats.period_error_us.last, math.nan,
                                                     math.nan]
            if len(self._window) > window:
                self._leave_window()
            if self.impairment.active:
                self._down.push(data, sent)
                for _, due in self._down.due(time.monotonic()):
                    self.sock.sendto(due, self.vehicle)
            else:
                self.sock.sendto(data, self.vehicle)
            self._awaiting, self._answer, self._unheard = sample.time_usec, None, self._unheard + 1
            self._log_row()
            self._advance(w.held)
            self.stats.ticks += 1
            row[3] = (time.perf_counter() - c0) * 1e6
            sched.record_compute(row[3] * 1e-6)
        else:
            self.stats.reason = "duration reached"

    def _leave_window(self) -> None:
        """The oldest tick leaves the latency window: its row (sample time_usec, period error [us], compute [us],
        latency of its answer [us], nan when none came within the window) goes to the timing log."""
        t_usec, _, err, comp, lat = self._window.pop(next(iter(self._window)))
        if self._timing_log is not None:
            self._timing_log.write(f"{t_usec},{err:.1f},{comp:.1f},{lat:.1f}\n")

    def _latency_summary(self) -> dict:
        return {**{f"latency_us_{k}": v for k, v in self.latency_us.summary().items()}, "answered": self.latency_us.count}

    def _log_row(self) -> None:
        if self.endpoint.log:
            p, w = self.world.plant, self.world
            b = self.battery.status() if self.battery is not None else None
            power = (b.voltage_v, b.current_a, b.remaining) if b is not None else (math.nan,) * 3
            row = [p.time_usec, *p.pos, *p.vel, *p.quat, *p.body_rate, *p.rotor_speed, *w.held, *power]
            self.endpoint.write_row(",".join(repr(float(v)) if i else str(int(v)) for i, v in enumerate(row)))

    def serve(self) -> ServeStats:
        """Run until the vehicle finishes, stops answering (lockstep), or the duration is reached."""
        wall0 = time.monotonic()
        if not self._wait_for_vehicle():
            self.stats.reason = f"no vehicle heartbeat on port {self.port} within {self.connect_timeout_s:g} s"
            self._say(self.stats.reason)
            return self.stats
        w = self.world
        if self.realtime:
            self._serve_realtime()
            self.stats.wall_s = time.monotonic() - wall0
            return self.stats
        while self.duration_usec is None or w.plant.time_usec < self.duration_usec:
            sample, data = self._sample()
            self.sock.sendto(data, self.vehicle)
            answer = self._await_answer(sample.time_usec)
            if answer is None:
                break
            self._last_answered = sample.time_usec
            self._log_row()
            self._advance(answer)
            self.stats.ticks += 1
        else:
            self.stats.reason = "duration reached"
        self.stats.wall_s = time.monotonic() - wall0
        return self.stats
