"""Would a batched compiled kernel beat one process per run? ``python -m benchmarks.batched [--quick]``.

For Monte Carlo sweeps (hundreds of independent closed-loop flights): what one vehicle-tick costs today, what the
compiled closed loop (``sitl/compiled_loop.py``) costs per vehicle, whether stepping many vehicles in one compiled
call (a batch dimension) adds anything to it, and what one process per run adds on top. The flight is ``spiral``
planned with the spline planner at 4 m/s (``sitl/reproduce.py``'s flights), sensor noise on (``SensorNoise()``), a
vehicle-tick one 4 ms period at 250 Hz (sensor sample, estimate, delay-compensation predictor, reference, control
law, mixer, plant). Rows, per vehicle-tick, each the median and the 90th percentile over repeats after a warm-up
(compile or cache load excluded), timed with ``time.perf_counter_ns``:

1. today: ``sitl.batch.run_closed_loop`` per controller: the run's wall time over its ticks, of it the mean
   ``pipeline.tick`` (the vehicle's share), and the rest split into ``World.sample`` and ``World.advance`` (timed
   alone, as ``benchmarks.tick_parts`` does) and the loop's own logging and checks;
2. the compiled loop per vehicle: ``sitl.compiled_loop.fly_compiled`` per controller on the same flights (same
   seeds): its ``wall_s`` over its ticks (the normals drawn and the one ``@njit`` call), and the whole call's
   (its set-up in Python too: controller, reference table, ``World``); the check rows show its RMSE beside
   today's and how many of its flights are today's bit for bit (position and command logs equal);
3. the batch dimension: ``_fly_batch`` (``@njit``, written here) steps B vehicles tick-interleaved (each tick, each
   vehicle: ``sample_sensors``, ``compiled_loop._vehicle``, ``advance``), each vehicle set up as ``fly_compiled``
   sets up its flight (its own ``World``, its seed and mass scale; ``compiled_loop._parameters``, ``_references``,
   ``_plant_arrays``; its normals drawn before the flight as ``fly_compiled`` draws them). The same 64 vehicles
   (seeds 0 .. 63, masses spread +-10 %) fly the first 2 s of the spiral with B = 1 (64 calls one after the other)
   and with B = 64 (one call): the kernel calls' wall time over the vehicle-ticks. The check rows: every vehicle
   flies the same in both, and vehicle 63 its own ``fly_compiled`` flight's first 2 s, bit for bit (the
   interleaving mixes nothing up);
4. the plant batched: ``_advance_batch`` (``@njit``) loops ``sitl.physics.advance`` over B vehicles with states
   stacked (B, 17), against B separate calls of ``advance`` from Python and against today's ``Plant.step``, per
   vehicle-step, B = 1, 8, 64;
5. one process per run: successive flights, half of them one after the other in this process, then all of them on a
   pool of two worker processes (the aggregate wall time per vehicle-tick, each flight's set-up included), back to
   back in each repeat so that both see the same load, and the speed-up of the pool; with ``run_closed_loop`` (2,
   then 4 flights) and with ``fly_compiled`` (4, then 8: its flights are short);
then, derived per controller (``=`` rows): the share of today's tick that the compiled loop removes (glue and
dispatch, 1 - 2/1), its speed-up per core (1/2, and with its set-up), that with the compiled pool's speed-up (5)
on top (the two compose: one compiled flight per process, one process per core), and the batch dimension's ratio
(3, B = 64 per vehicle-tick over B = 1; below 1 it gains). The last line is the conclusion, the batch dimension's
answer (a) apart from the compiled loop's (b); "pays" means a gain of 1.25x or more (the median of the controllers'
B = 64 over B = 1 at most 0.8) for (a), 1.5x for (b) (the smallest of the controllers').

The production kernels are the only copy of the tick: this file writes the outer loop over vehicles and ticks and
nothing of the tick itself. They are called with the argument types a flight gives them, so their cached machine
code is reused (nothing new is compiled into the project's numba cache); this file's own ``@njit`` functions are not
cached and compile at each run (warm-up, not timed). The first line says how busy the machine was: its load
average, and how many CPUs other processes kept busy during each part. Measures; asserts nothing.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np
from numba import njit

# Private names of sitl/compiled_loop.py (``_vehicle``, ``_parameters``, ...): acceptable in a benchmark, which
# measures the production tick (the only copy of it) from an outer loop of its own; a change there breaks this file,
# not a flight.
from sitl.compiled_loop import (
    COMPLETED,
    POINT_SIZE,
    R_POS,
    STOP_KERNEL,
    STOP_PLANT,
    STOP_SINGULAR,
    V_GUST_DECAY,
    V_GUST_SCALE,
    V_LOST_ERROR_M,
    V_PLANT_DT_S,
    V_WEIGHT_N,
    _gust_step,
    _law_code,
    _parameters,
    _plant_arrays,
    _references,
    _stop,
    _vehicle,
    fly_compiled,
)
from sitl.layout import AUX_ON_GROUND
from sitl.physics import OK, SAMPLE_SIZE, advance, sample_sensors

CONTROLLERS = ("successive", "lqg", "feedback_lin", "geometric")
RATE_HZ = 250.0
PERIOD_US = 4000
DT = PERIOD_US * 1e-6
SETTLE_S = 3.0
"""today's default hover after the trajectory (``run_closed_loop``)"""
BATCH_SIZES = (1, 8, 64)
SWEEP_B, SWEEP_S = 64, 2.0
"""the batched loop: vehicles per call and the seconds of the spiral they fly"""


# --- timing ------------------------------------------------------------------------------------------------------

def _timed(fn, units: int, repeat: int) -> list[float]:
    """Per-unit wall time [us] of ``fn()`` (which does ``units`` units of work) in each of ``repeat`` runs, after
    one untimed call."""
    fn()
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter_ns()
        fn()
        out.append((time.perf_counter_ns() - t0) / units / 1e3)
    return out


def _stats(samples) -> tuple[float, float]:
    a = np.asarray(samples, float)
    return float(np.median(a)), float(np.percentile(a, 90))


def _median(samples) -> float:
    return float(np.median(np.asarray(samples, float)))


# --- the flight --------------------------------------------------------------------------------------------------

def spiral():
    from flightstack.mission.scenarios import load_scenario
    from flightstack.params import VehicleParams
    from flightstack.trajectory.planning import plan

    return plan("spline", load_scenario("spiral")[1].positions, VehicleParams(), speed_m_s=4.0).trajectory


class _Spiral:
    """The benchmark's trajectory, planned once per process."""

    _trajectory = None

    @classmethod
    def get(cls):
        if cls._trajectory is None:
            cls._trajectory = spiral()
        return cls._trajectory


def _same_flight(a, b, n: int | None = None) -> bool:
    """Whether two ``RunResult``-like logs (position, command held) are equal bit for bit over their first ``n``
    ticks (all when None)."""
    return all(np.array_equal(x[:n], y[:n], equal_nan=True) for x, y in zip(a, b))


# --- 1. today ----------------------------------------------------------------------------------------------------

def today_rows(trajectory, repeat: int) -> dict:
    """Per controller, per repeat (seed r): ``run_closed_loop``'s wall time per tick, its mean ``pipeline.tick``
    [us], its RMSE [m] and its logs (position, command held)."""
    from flightstack.control.registry import warm_up
    from flightstack.estimation.noise import SensorNoise
    from flightstack.params import VehicleParams
    from sitl.batch import run_closed_loop

    warm_up()
    p = VehicleParams()
    out = {}
    for name in CONTROLLERS:
        tick_us, step_us, rmse, logs = [], [], [], []
        for r in range(repeat):
            res = run_closed_loop(name, trajectory, p, noise=SensorNoise(), seed=r)
            tick_us.append(res.wall_s / len(res.time_s) * 1e6)
            step_us.append(float(np.mean(res.step_us)))
            s = res.summary()
            rmse.append(s["rmse_m"] if s["completed"] else math.nan)
            logs.append((res.pos_m, res.rotor_cmd_rad_s))
        out[name] = {"tick": tick_us, "pipeline": step_us, "rmse": rmse, "logs": logs}
    return out


def world_rows(repeat: int, pairs: int = 1000) -> dict:
    """Per call [us] of today's plant side of a tick: ``World.sample`` and ``World.advance`` (4 ms, the answer
    alternating between two commands, so that every step starts at a command change, as in flight)."""
    from flightstack.estimation.noise import SensorNoise
    from flightstack.params import VehicleParams
    from sitl.world import World

    p = VehicleParams()
    world = World(p, np.array([0.0, 0.0, 100.0]), noise=SensorNoise())
    a, b = np.full(4, p.omega_hover_rad_s - 0.5), np.full(4, p.omega_hover_rad_s + 0.5)

    def sample():
        for _ in range(2 * pairs):
            world.sample()

    def step():
        for _ in range(pairs):
            world.advance(PERIOD_US, a)
            world.advance(PERIOD_US, b)

    return {"sample": _timed(sample, 2 * pairs, repeat), "advance": _timed(step, 2 * pairs, repeat)}


# --- 2. the compiled loop per vehicle -----------------------------------------------------------------------------

def compiled_rows(trajectory, today: dict, repeat: int) -> dict:
    """Per controller, per repeat (seed r, today's flights): ``fly_compiled``'s ``wall_s`` per tick and its whole
    call's per tick [us], its RMSE [m] and how many of its flights equal today's bit for bit. One untimed flight
    first (the cache loaded, the first call's costs paid)."""
    from flightstack.estimation.noise import SensorNoise
    from flightstack.params import VehicleParams
    from sitl.compiled_loop import warm_up

    warm_up()
    p = VehicleParams()
    out = {}
    for name in CONTROLLERS:
        fly_compiled(name, trajectory, p, noise=SensorNoise(), seed=0)
        wall_us, call_us, rmse, equal = [], [], [], 0
        for r in range(repeat):
            t0 = time.perf_counter_ns()
            res = fly_compiled(name, trajectory, p, noise=SensorNoise(), seed=r)
            call = (time.perf_counter_ns() - t0) / 1e3
            ticks = len(res.time_s)
            wall_us.append(res.wall_s / ticks * 1e6)
            call_us.append(call / ticks)
            s = res.summary()
            rmse.append(s["rmse_m"] if s["completed"] else math.nan)
            equal += _same_flight((res.pos_m, res.rotor_cmd_rad_s), today[name]["logs"][r])
        out[name] = {"wall": wall_us, "call": call_us, "rmse": rmse, "equal": equal}
    return out


# --- 3. the batch dimension: B vehicles tick-interleaved, the production tick ------------------------------------

@njit
def _fly_batch(law, n_ticks, delay, compensate, n_draws, gusts, VEC, mats, plant, sensors, refs, ref_index, memory,
               POS, ANSWER, flown, stop):
    """``compiled_loop._fly``'s loop (the same kernels, checks and order; of its logs the positions and answers)
    over B vehicles, interleaved: for each tick, for each vehicle still flying, its row of every array. ``plant``
    (x, aux, consts, wind, hover), ``sensors`` (stds, gyro bias, accel bias, normals) and ``memory`` (``_fly``'s
    eight) hold one row per vehicle; ``mats`` and the reference rows are the one controller's and the one
    trajectory's. Fills each vehicle's positions ``POS`` and answers ``ANSWER``, its ticks flown ``flown`` and how
    it ended ``stop``."""
    X, AUX, CONSTS, WIND, HOVER = plant
    STDS, GYRO_BIAS, ACCEL_BIAS, DRAWS = sensors
    APPLIED, OLDER, THRUST_STATE, POINT, DEV, XE, XP, WP = memory
    per_tick = n_draws + (3 if gusts else 0)
    sample = np.empty(SAMPLE_SIZE)
    for k in range(n_ticks):
        j = k * per_tick
        for b in range(X.shape[0]):
            if stop[b] != COMPLETED:
                continue
            x, aux, consts, wind, vec, draws, answer = X[b], AUX[b], CONSTS[b], WIND[b], VEC[b], DRAWS[b], ANSWER[b]
            POS[b, k] = x[0:3]
            why = _stop(k, x, aux, refs[ref_index[k], R_POS:R_POS + 3], vec[V_LOST_ERROR_M])
            if why == COMPLETED:
                mem = (APPLIED[b], OLDER[b], THRUST_STATE[b], POINT[b], DEV[b], XE[b], XP[b], WP[b])
                try:
                    sample_sensors(x, consts, wind[6:9], aux[AUX_ON_GROUND] != 0.0, STDS[b], draws[j:j + n_draws],
                                   GYRO_BIAS[b], ACCEL_BIAS[b], sample)
                    ok, _ = _vehicle(law, k == 0, compensate, sample, refs[ref_index[k]], refs[ref_index[k + 1]],
                                     vec, mats, mem, answer[k])
                    if not ok:
                        why = STOP_SINGULAR
                    elif advance(x, aux, answer[k - delay] if k >= delay else HOVER[b], vec[V_PLANT_DT_S], consts,
                                 wind[6:9]) != OK:
                        why = STOP_PLANT
                    elif gusts:
                        _gust_step(wind, vec[V_GUST_DECAY], vec[V_GUST_SCALE], draws[j + n_draws:j + per_tick])
                except Exception:  # noqa: BLE001 - as ``_fly``: a kernel that raises ends this vehicle's flight
                    why = STOP_KERNEL
            if why != COMPLETED:
                stop[b], flown[b] = why, k


class Design:
    """One controller's side of ``n_ticks`` ticks of the flight, shared by every vehicle (the controller keeps the
    nominal model), set up as ``fly_compiled`` sets it up: the controller, its pipeline, its law code, the
    reference rows and the row at each tick time."""

    def __init__(self, name: str, trajectory, n_ticks: int):
        from flightstack.control.pipeline import ControlPipeline
        from flightstack.control.registry import make_controller
        from flightstack.params import VehicleParams

        self.params, self.trajectory, self.n_ticks = VehicleParams(), trajectory, n_ticks
        self.ctrl = make_controller(name, self.params, RATE_HZ)
        self.pipeline = ControlPipeline.following(self.ctrl, trajectory, tail_s=SETTLE_S + 1.0)
        self.law = _law_code(self.ctrl, self.pipeline)
        self.refs, self.ref_index = _references(self.pipeline, n_ticks)


class Fleet:
    """B vehicles of one ``Design`` as ``_fly_batch`` takes them, each set up as ``fly_compiled`` sets up its flight
    (its own ``World``: its seed, its mass scale), its rows stacked; ``fly()`` flies them the design's ticks and
    returns the vehicle-ticks flown."""

    def __init__(self, design: Design, mass_scales, seeds):
        from flightstack.estimation.noise import SensorNoise
        from sitl.world import World

        self.design, n, B = design, design.n_ticks, len(mass_scales)
        start = design.trajectory.sample(0.0)
        worlds = [World(design.params, start.pos, float(start.yaw), mass_scale=float(s), noise=SensorNoise(),
                        seed=int(seed)) for s, seed in zip(mass_scales, seeds, strict=True)]
        prepared = [_parameters(design.ctrl, design.pipeline, w, design.pipeline.period_usec) for w in worlds]
        self.vec, self.mats = np.array([vec for vec, _ in prepared]), prepared[0][1]  # one controller's matrices
        self.plant = tuple(np.array(rows) for rows in zip(*(_plant_arrays(w) for w in worlds)))
        self.n_draws, self.gusts = int(worlds[0].sensors._draws), worlds[0].plant.env.gust_std_n != 0
        per_tick = self.n_draws + (3 if self.gusts else 0)
        self.sensors = (np.array([w.sensors._stds for w in worlds], dtype=float),
                        np.array([w.sensors.gyro_bias for w in worlds], dtype=float),
                        np.array([w.sensors.accel_bias for w in worlds], dtype=float),
                        np.array([w.sensors.rng.standard_normal(n * per_tick) for w in worlds]))
        applied = np.zeros((B, 4))
        applied[:, 0] = self.vec[:, V_WEIGHT_N]  # the pipeline's first applied wrench: the hover's
        self.memory = (applied, applied.copy(), np.zeros((B, 2)), np.zeros((B, POINT_SIZE)), np.zeros((B, 12)),
                       np.empty((B, 12)), np.empty((B, 12)), np.empty((B, 3)))
        self.pos, self.answer = np.full((B, n, 3), np.nan), np.full((B, n, 4), np.nan)
        self.flown, self.stop = np.full(B, n, np.int64), np.full(B, COMPLETED, np.int64)

    def fly(self) -> int:
        d = self.design
        _fly_batch(d.law, d.n_ticks, 1, True, self.n_draws, self.gusts, self.vec, self.mats, self.plant, self.sensors,
                   d.refs, d.ref_index, self.memory, self.pos, self.answer, self.flown, self.stop)
        return int(self.flown.sum())

    def log(self, b: int) -> tuple[np.ndarray, np.ndarray]:
        """Vehicle b's positions and commands held over each tick (the hover trim, then the answer of the tick
        before), as ``RunResult.pos_m`` and ``rotor_cmd_rad_s``."""
        return self.pos[b], np.vstack([self.plant[4][b][None], self.answer[b, :-1]])

    def largest_error_m(self) -> float:
        """The largest position error of any vehicle over the ticks it flew [m]."""
        ref = self.design.refs[self.design.ref_index[:self.design.n_ticks], R_POS:R_POS + 3]
        return float(np.nanmax(np.linalg.norm(self.pos - ref[None], axis=2)))


def batch_rows(trajectory, repeat: int) -> dict:
    """Per controller, the ``SWEEP_B`` vehicles (seeds 0 .. B - 1, masses spread +-10 %) over the first ``SWEEP_S``
    s, in each repeat: one vehicle per call (B = 1, the calls one after the other) and all in one call (B =
    ``SWEEP_B``), the kernel calls' wall time per vehicle-tick [us]; whether every vehicle flew the same in both,
    and the last its own ``fly_compiled`` flight, bit for bit; the largest error [m] and the vehicles lost."""
    from flightstack.estimation.noise import SensorNoise

    n = int(SWEEP_S * RATE_HZ)
    scales, seeds = np.linspace(0.9, 1.1, SWEEP_B), range(SWEEP_B)
    Fleet(Design(CONTROLLERS[0], trajectory, 3), [1.0], [0]).fly()  # compile (the law is a run-time argument)
    out = {}
    for name in CONTROLLERS:
        design = Design(name, trajectory, n)
        last = fly_compiled(name, trajectory, noise=SensorNoise(), seed=seeds[-1], mass_scale=float(scales[-1]))
        one, sweep, worst, lost, same_all, same_last = [], [], 0.0, 0, True, True
        for _ in range(repeat):
            singles = [Fleet(design, [s], [seed]) for s, seed in zip(scales, seeds, strict=True)]
            t0 = time.perf_counter_ns()
            flown = sum(f.fly() for f in singles)
            one.append((time.perf_counter_ns() - t0) / 1e3 / flown)
            fleet = Fleet(design, scales, seeds)
            t0 = time.perf_counter_ns()
            flown = fleet.fly()
            sweep.append((time.perf_counter_ns() - t0) / 1e3 / flown)
            same_all &= all(_same_flight(f.log(0), fleet.log(b)) for b, f in enumerate(singles))
            same_last &= _same_flight(fleet.log(SWEEP_B - 1), (last.pos_m, last.rotor_cmd_rad_s), n)
            worst = max(worst, fleet.largest_error_m())
            lost = max(lost, int(np.count_nonzero(fleet.stop != COMPLETED)))
        out[name] = {"one": one, "sweep": sweep, "worst_m": worst, "lost": lost, "same_all": same_all,
                     "same_last": same_last}
    return out


# --- 4. the plant batched -----------------------------------------------------------------------------------------

@njit
def _advance_batch(X, AUX, CMD, dt, CONSTS, f_ext):
    """``sitl.physics.advance`` of each row: B plants, states stacked (B, 17), one call."""
    for b in range(X.shape[0]):
        advance(X[b], AUX[b], CMD[b], dt, CONSTS[b], f_ext)


def plant_rows(repeat: int, steps: int = 4000) -> dict:
    """Per vehicle-step [us] of one 4 ms step under a command changing every step: today's ``Plant.step``, then
    for each B ``advance`` called B times from Python and ``_advance_batch`` called once."""
    from flightstack.params import VehicleParams
    from sitl.plant import Plant

    p = VehicleParams()
    hover = p.omega_hover_rad_s
    rows = {}
    plant = Plant(p)
    plant.reset(pos=(0.0, 0.0, 100.0), rotor_speed=[hover] * 4)
    a, b = np.full(4, hover - 0.5), np.full(4, hover + 0.5)

    def wrapper():
        for _ in range(steps // 2):
            plant.step(a, PERIOD_US)
            plant.step(b, PERIOD_US)

    rows["Plant.step"] = _timed(wrapper, steps, repeat)
    for B in BATCH_SIZES:
        rows[f"python{B}"], rows[f"batched{B}"] = _advance_rows(p, B, a, b, steps, repeat)
    return rows


def _advance_rows(p, B: int, a, b, steps: int, repeat: int) -> tuple[list[float], list[float]]:
    """Per vehicle-step [us] of B plants stepped by B separate ``advance`` calls from Python, and by one
    ``_advance_batch`` call, the command alternating between ``a`` and ``b``."""
    from sitl.plant import Plant

    plants = [Plant(p) for _ in range(B)]
    for q in plants:
        q.reset(pos=(0.0, 0.0, 100.0), rotor_speed=[p.omega_hover_rad_s] * 4)
    X = np.array([q.x for q in plants])
    AUX = np.array([q.aux for q in plants])
    CONSTS = np.array([q.consts for q in plants])
    f_ext = np.zeros(3)
    CA, CB = np.tile(a, (B, 1)), np.tile(b, (B, 1))
    pairs = max(steps // (2 * B), 20)
    calls_a = list(zip(list(X), list(AUX), list(CA), list(CONSTS)))  # row views, made once
    calls_b = list(zip(list(X), list(AUX), list(CB), list(CONSTS)))

    def separate():
        for _ in range(pairs):
            for x, aux, cmd, c in calls_a:
                advance(x, aux, cmd, DT, c, f_ext)
            for x, aux, cmd, c in calls_b:
                advance(x, aux, cmd, DT, c, f_ext)

    def batched():
        for _ in range(pairs):
            _advance_batch(X, AUX, CA, DT, CONSTS, f_ext)
            _advance_batch(X, AUX, CB, DT, CONSTS, f_ext)

    return _timed(separate, 2 * pairs * B, repeat), _timed(batched, 2 * pairs * B, repeat)


# --- 5. one process per run ---------------------------------------------------------------------------------------

def _worker_start() -> None:
    from flightstack.control.registry import warm_up
    from sitl.compiled_loop import warm_up as warm_up_compiled

    warm_up()
    warm_up_compiled()
    _Spiral.get()


def _worker_fly(job: tuple[int, bool]) -> int:
    """One successive flight (seed, compiled?): ``fly_compiled`` or ``run_closed_loop``; its ticks."""
    from flightstack.estimation.noise import SensorNoise
    from sitl.batch import run_closed_loop

    seed, compiled = job
    fly = fly_compiled if compiled else run_closed_loop
    return len(fly("successive", _Spiral.get(), noise=SensorNoise(), seed=seed).time_s)


POOL_FLIGHTS = {False: 4, True: 8}
"""flights per repeat on the pool, today's and compiled (a compiled flight takes ~0.4 s: more of them, so that one
slow flight does not decide the repeat)"""


def process_rows(repeat: int, workers: int = 2) -> dict:
    """Wall time per vehicle-tick [us] of successive flights, per repeat, for today's loop and the compiled one:
    ``POOL_FLIGHTS // workers`` of them one after the other in this process, then ``POOL_FLIGHTS`` on a pool of
    ``workers`` processes (started and warmed before the clock starts; the aggregate wall time over all their ticks,
    each flight's set-up included), the two back to back so that both see the same load from other jobs."""
    out = {key: [] for key in ("serial", "pooled", "serial_compiled", "pooled_compiled")}
    with ProcessPoolExecutor(max_workers=workers, initializer=_worker_start) as pool:
        list(pool.map(_worker_fly, [(100 + k, False) for k in range(workers)]))  # every worker started and warm
        for r in range(repeat):
            for compiled, tail in ((False, ""), (True, "_compiled")):
                flights = POOL_FLIGHTS[compiled]
                seeds = range(r * flights, (r + 1) * flights)
                t0 = time.perf_counter_ns()
                ticks = sum(_worker_fly((200 + s, compiled)) for s in seeds[:flights // workers])
                out["serial" + tail].append((time.perf_counter_ns() - t0) / 1e3 / ticks)
                t0 = time.perf_counter_ns()
                ticks = sum(pool.map(_worker_fly, [(s, compiled) for s in seeds]))
                out["pooled" + tail].append((time.perf_counter_ns() - t0) / 1e3 / ticks)
    return out


def _cpu_ticks() -> tuple[int, int]:
    """(busy, all) CPU time of the whole machine so far [clock ticks] (/proc/stat; 0, 0 where there is none)."""
    try:
        with open("/proc/stat") as f:
            values = [int(v) for v in f.readline().split()[1:]]
    except OSError:
        return 0, 0
    return sum(values) - values[3] - values[4], sum(values)  # idle and iowait are not busy


class Others:
    """How many CPUs other processes kept busy during each part of the benchmark, on average."""

    def __init__(self):
        self.used: dict[str, float] = {}

    @contextlib.contextmanager
    def part(self, name: str):
        busy0, own0, t0 = _cpu_ticks(), _own_cpu_s(), time.perf_counter()
        yield
        busy1, own1, t1 = _cpu_ticks(), _own_cpu_s(), time.perf_counter()
        busy_s = (busy1[0] - busy0[0]) / os.sysconf("SC_CLK_TCK")
        self.used[name] = (busy_s - (own1 - own0)) / (t1 - t0) if busy1[1] else math.nan


def _own_cpu_s() -> float:
    import resource

    own = resource.getrusage(resource.RUSAGE_SELF)
    kids = resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + kids.ru_utime + kids.ru_stime


# --- the table ----------------------------------------------------------------------------------------------------

def _span(values, fmt: str = ".1f") -> str:
    """'lo-hi' of ``values`` (one number when they agree to the format)."""
    lo, hi = format(min(values), fmt), format(max(values), fmt)
    return lo if lo == hi else f"{lo}-{hi}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.batched", description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer repeats, a smoke run")
    parser.add_argument("--skip-processes", action="store_true", help="leave out the process pools (row 5)")
    args = parser.parse_args(argv)
    flights, micro = (2, 3) if args.quick else (5, 9)
    load0 = os.getloadavg()
    others = Others()
    wall0 = time.perf_counter()
    trajectory = _Spiral.get()

    with others.part("1"):
        today = today_rows(trajectory, flights)
        world = world_rows(micro)
    with others.part("2"):
        compiled = compiled_rows(trajectory, today, flights)
    with others.part("3"):
        batch = batch_rows(trajectory, flights)
    with others.part("4"):
        plant = plant_rows(micro)
    procs: dict = {}
    if not args.skip_processes:
        with others.part("5"):
            procs = process_rows(2 if args.quick else 3)
    load1 = os.getloadavg()
    wall = time.perf_counter() - wall0
    ticks_full = len(today[CONTROLLERS[0]]["logs"][0][0])

    rows: list[tuple[str, float, float | None, str]] = []

    def row(label, samples_or_value, unit="us"):
        if isinstance(samples_or_value, (list, tuple)):
            med, p90 = _stats(samples_or_value)
            rows.append((label, med, p90, unit))
        else:
            rows.append((label, float(samples_or_value), None, unit))

    t_sample, t_advance = _median(world["sample"]), _median(world["advance"])
    for name in CONTROLLERS:
        rest = _median(today[name]["tick"]) - _median(today[name]["pipeline"])
        row(f"1  today, {name}: run_closed_loop wall per tick", today[name]["tick"])
        row("     of which pipeline.tick (its mean per tick in the run)", today[name]["pipeline"])
        row("     the rest: World.sample, World.advance, the loop's own (below)", rest)
    row("   World.sample (sitl/world.py, sensors.py), alone", world["sample"])
    row("   World.advance, 4 ms, command changing (world.py, plant.py), alone", world["advance"])
    for name in CONTROLLERS:
        rest = _median(today[name]["tick"]) - _median(today[name]["pipeline"])
        row(f"   {name}: run_closed_loop's own per tick (logging, checks)", rest - t_sample - t_advance)
    for name in CONTROLLERS:
        row(f"2  compiled loop, {name}: fly_compiled wall_s per tick", compiled[name]["wall"])
        row("     the whole fly_compiled call per tick (its set-up in Python too)", compiled[name]["call"])
    for name in CONTROLLERS:
        c = compiled[name]
        row(f"   check {name}: RMSE, fly_compiled (today: {1e3 * _median(today[name]['rmse']):.3f}); "
            f"{c['equal']}/{flights} bit for bit", 1e3 * _median(c["rmse"]), "mm")
    for name in CONTROLLERS:
        row(f"3  batched loop, {name}: {SWEEP_B} vehicles, {SWEEP_S:g} s, B = 1 ({SWEEP_B} calls)", batch[name]["one"])
        row(f"   batched loop, {name}: the same {SWEEP_B} vehicles, B = {SWEEP_B} (one call)", batch[name]["sweep"])
    for name in CONTROLLERS:
        b = batch[name]
        yes = {True: "yes", False: "NO"}
        row(f"   check {name}: bit for bit B = {SWEEP_B} / B = 1 {yes[b['same_all']]}, vehicle {SWEEP_B - 1} / "
            f"fly_compiled {yes[b['same_last']]}; {b['lost']} lost; largest error", 1e3 * b["worst_m"], "mm")
    row("4  Plant.step, one 4 ms step, command changing (today)", plant["Plant.step"])
    for B in BATCH_SIZES:
        row(f"   advance, {B} separate calls from Python, per vehicle-step", plant[f"python{B}"])
        row(f"   advance, batched (@njit over {B}), one call, per vehicle-step", plant[f"batched{B}"])
    proc_gain = compiled_pool_gain = math.nan
    if procs:
        for is_compiled, tail, loop in ((False, "", "today"), (True, "_compiled", "compiled")):
            n = POOL_FLIGHTS[is_compiled]
            head = "   " if is_compiled else "5  "
            row(f"{head}successive, {loop}: {n // 2} flights one after the other in 1 process", procs["serial" + tail])
            row(f"   successive, {loop}: {n} flights on 2 processes, aggregate wall per tick", procs["pooled" + tail])
        proc_gain = _median(procs["serial"]) / _median(procs["pooled"])
        compiled_pool_gain = _median(procs["serial_compiled"]) / _median(procs["pooled_compiled"])
        row("   speed-up of 2 processes over 1, today (measured, under the load above)", proc_gain, "x")
        row("   speed-up of 2 processes over 1, compiled", compiled_pool_gain, "x")
        row("   successive: compiled on 2 processes over today's 1 process (measured)",
            _median(procs["serial"]) / _median(procs["pooled_compiled"]), "x")
    gains, gains_call, batch_ratio = {}, {}, {}
    for name in CONTROLLERS:
        t1 = _median(today[name]["tick"])
        gains[name] = t1 / _median(compiled[name]["wall"])
        gains_call[name] = t1 / _median(compiled[name]["call"])
        batch_ratio[name] = _median(batch[name]["sweep"]) / _median(batch[name]["one"])
        row(f"=  {name}: glue + dispatch share of today's tick, 1 - 2/1", 100 * (1 - 1 / gains[name]), "%")
        row(f"=  {name}: compiled loop's speed-up per core, 1/2", gains[name], "x")
        row(f"=  {name}: the same, its set-up counted (the whole call)", gains_call[name], "x")
        if procs:
            row(f"=  {name}: compiled, one process per core (1/2 x {compiled_pool_gain:.2f}, the compiled pool's)",
                gains[name] * compiled_pool_gain, "x")
        row(f"=  {name}: batch dimension, 3: B = {SWEEP_B} per vehicle-tick over B = 1", batch_ratio[name], "x")

    print(f"machine: {os.cpu_count()} CPUs, load average (1, 5, 15 min) {load0[0]:.2f} {load0[1]:.2f} "
          f"{load0[2]:.2f} at the start, {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f} at the end; CPUs used by other "
          f"processes (/proc/stat less this process and its children), on average during each part: "
          + ", ".join(f"{part} {used:.2f}" for part, used in others.used.items()))
    print(f"flight: spiral, spline planner, 4 m/s, {ticks_full} ticks of 4 ms, sensor noise on; "
          f"{flights} repeats of each flight, {micro} of each short measurement")
    width = max(len(label) for label, *_ in rows)
    print(f"{'measurement (per vehicle-tick unless said)':<{width}} {'median':>9} {'p90':>9}  unit")
    print("-" * (width + 26))
    for label, med, p90, unit in rows:
        p90s = f"{p90:>9.2f}" if p90 is not None else f"{'':>9}"
        print(f"{label:<{width}} {med:>9.2f} {p90s}  {unit}")
    med = {key: _median(value) for key, value in plant.items()}
    big = BATCH_SIZES[-1]
    equal = sum(compiled[n]["equal"] for n in CONTROLLERS)
    batch_pays = float(np.median(list(batch_ratio.values()))) <= 0.8
    compiled_pays = min(gains.values()) >= 1.5
    pool = (f"2 processes {proc_gain:.2f}x today, {compiled_pool_gain:.2f}x compiled; successive compiled on 2 "
            f"processes {_median(procs['serial']) / _median(procs['pooled_compiled']):.1f}x today's 1"
            if procs else "not measured (--skip-processes)")
    print(f"conclusion: (a) the batch dimension {'pays' if batch_pays else 'does not pay'}: {SWEEP_B} vehicles "
          f"stepped in one compiled call cost {_span(batch_ratio.values(), '.2f')} of one vehicle per vehicle-tick, "
          f"and the plant batched over {big} saves {100 * (1 - med[f'batched{big}'] / med[f'python{big}']):.0f} % "
          f"against {big} calls ({100 * (1 - med[f'batched{big}'] / med['Plant.step']):.0f} % against Plant.step); "
          f"(b) the compiled loop per vehicle {'pays' if compiled_pays else 'does not pay'}: fly_compiled flies "
          f"today's flights bit for bit ({equal}/{flights * len(CONTROLLERS)}) at "
          f"{_span([_median(compiled[n]['wall']) for n in CONTROLLERS])} us per tick against today's "
          f"{_span([_median(today[n]['tick']) for n in CONTROLLERS], '.0f')}, "
          + ", ".join(f"{gains[n]:.1f}x {n}" for n in CONTROLLERS)
          + f" per core ({_span(gains_call.values())}x with its set-up), and one process per core composes with "
          f"it ({pool}) (total run {wall:.0f} s)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
