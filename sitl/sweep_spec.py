"""The spec of a Monte Carlo sweep (``sitl sweep SPEC.toml``): what to fly, what to draw, and the runs it makes.

A spec is TOML with a top level (``seed``, ``seeds``) and three tables, ``[flights]``, ``[parameters]`` and
``[report]``; ``sitl sweep --example`` prints a commented one and docs/running.md documents every field. Each
parameter is a *distribution*:

==========================================  ===================================================================
``x`` or ``{ fixed = x }``                  the same value for every run
``{ list = [a, b, ...] }``                  a grid axis: every value is flown, crossed with the other axes
``{ uniform = [lo, hi] }``                  uniform on [lo, hi] (an integer parameter: the integers lo..hi)
``{ normal = [mean, std], bounds = ... }``  normal, truncated to ``bounds = [lo, hi]``
``{ lognormal = [median, sigma], ... }``    log-normal: ln x is normal with mean ln(median) and std sigma
==========================================  ===================================================================

A normal or log-normal needs ``bounds`` where it could otherwise leave the parameter's domain (a normal mass
scale could go negative); bounds must lie in the domain. Truncation is exact: one uniform draw mapped through
the inverse CDF between the bounds, never a rejection loop.

**The runs.** The conditions are every combination of the flights (waypoints x planners x speeds or times) and
the list axes; each condition is flown ``seeds`` times by every controller. Sample ``j`` (a condition and a
seed number) owns its random streams, ``numpy.random.SeedSequence(seed, spawn_key=(j, k))``: stream 0 the
flight's wind and sensor noise, stream 1 + p the draw of parameter p (its position in :data:`PARAMETERS`, so
adding a parameter to a spec moves no other draw). Every controller flies the same samples (common random
numbers: a difference between controllers is theirs, not the draws'), and a run depends on the spec and its
index alone, whatever the worker count or scheduler.

A bad spec is refused with a :class:`SpecError` that names the field and its line in the file.
"""

from __future__ import annotations

import itertools
import math
import re
import tomllib
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
from scipy.special import ndtr, ndtri


class SpecError(ValueError):
    """A spec that cannot be flown; the message names the file, the line and the field."""


@dataclass(frozen=True)
class Parameter:
    """A quantity a sweep can draw: its unit, kind, domain and default."""

    name: str
    unit: str
    kind: type
    """float, int or bool"""
    default: float | int | bool
    low: float
    high: float
    low_open: bool
    """whether ``low`` itself is outside the domain (a scale must be > 0)"""
    doc: str

    def contains(self, value: float) -> bool:
        above = value > self.low if self.low_open else value >= self.low
        return above and value <= self.high

    def domain(self) -> str:
        if self.kind is bool:
            return "true or false"
        return f"{'(' if self.low_open else '['}{self.low:g}, {self.high:g}{')' if self.high == INF else ']'}"


INF = math.inf
PARAMETERS: tuple[Parameter, ...] = (
    Parameter("mass_scale", "-", float, 1.0, 0.0, INF, True, "the plant's mass over the model's"),
    Parameter("inertia_scale", "-", float, 1.0, 0.0, INF, True, "the plant's body inertia over the model's"),
    Parameter("thrust_scale", "-", float, 1.0, 0.0, INF, True,
              "the plant's rotor thrust constant k over the model's (0.9: a 10 % thrust coefficient error)"),
    Parameter("rotor_tau_scale", "-", float, 1.0, 0.0, INF, True,
              "the plant's rotor time constant over the model's (J_act times it, the ESC gain divided)"),
    Parameter("wind_mean_n", "N", float, 0.0, 0.0, INF, False, "the mean wind force, horizontal [N]"),
    Parameter("wind_direction_deg", "deg", float, 0.0, -360.0, 360.0, False,
              "where the mean wind force points: degrees from east (ENU x) towards north"),
    Parameter("gust_std_n", "N", float, 0.0, 0.0, INF, False,
              "the gust force's standard deviation per axis (Gauss-Markov, sitl/environment.py) [N]"),
    Parameter("gust_time_constant_s", "s", float, 2.0, 0.0, INF, True, "the gust's correlation time [s]"),
    Parameter("noise_scale", "-", float, 1.0, 0.0, INF, False,
              "the sensors' white noise over the defaults the filters are designed for (0: none)"),
    Parameter("bias_scale", "-", float, 1.0, 0.0, INF, False,
              "the sensors' turn-on biases (gyro, accelerometer) over the defaults (no estimator of the four "
              "controllers reads the IMU: today it changes no flight)"),
    Parameter("rate_hz", "Hz", float, 250.0, 20.0, 2000.0, False, "the control loop's rate [Hz]"),
    Parameter("delay_compensation", "-", bool, True, 0.0, 1.0, False, "the one-step delay compensation"),
    Parameter("delay_samples", "samples", int, 1, 0.0, 10.0, False,
              "the computation delay: a command takes effect this many samples after its measurement"),
)
"""every parameter a sweep can draw, in the order of their random streams (append only)"""
BY_NAME = MappingProxyType({p.name: p for p in PARAMETERS})
TOP_KEYS = ("seed", "seeds", "flights", "parameters", "report")
FLIGHT_KEYS = ("controllers", "waypoints", "planners", "speeds_m_s", "times_s", "settle_s")
REPORT_KEYS = ("failure_map",)
MAX_RUNS = 1_000_000


@dataclass(frozen=True)
class Distribution:
    """One parameter's distribution (see the module docstring)."""

    kind: str
    """fixed, list, uniform, normal or lognormal"""
    args: tuple
    bounds: tuple[float, float] | None = None

    @property
    def random(self) -> bool:
        return self.kind in ("uniform", "normal", "lognormal")

    def draw(self, rng: np.random.Generator, parameter: Parameter):
        """One value, from ``rng``'s first uniform draw (inverse CDF; integers for an integer parameter)."""
        if self.kind == "uniform" and parameter.kind is int:
            return int(rng.integers(int(self.args[0]), int(self.args[1]), endpoint=True))
        u = min(max(float(rng.random()), 2.0**-53), 1.0 - 2.0**-53)  # ndtri(0) would be -inf
        if self.kind == "uniform":
            return self.args[0] + u * (self.args[1] - self.args[0])
        mu, sigma = self._normal_parameters()
        lo, hi = self._normal_bounds()
        a, b = ndtr((lo - mu) / sigma), ndtr((hi - mu) / sigma)
        z = float(ndtri(a + u * (b - a)))
        x = mu + sigma * z
        x = min(max(x, lo), hi)  # the inverse CDF's last bit may round just past a bound
        return x if self.kind == "normal" else math.exp(x)

    def _normal_bounds(self) -> tuple[float, float]:
        """The bounds in the normal variable's units (ln for the log-normal), infinite where none."""
        lo, hi = self.bounds if self.bounds is not None else (-INF, INF)
        if self.kind == "lognormal":
            return (math.log(lo) if lo > 0 else -INF), (math.log(hi) if hi < INF else INF)
        return lo, hi

    def _normal_parameters(self) -> tuple[float, float]:
        """(mean, standard deviation) of the normal variable (ln x for the log-normal)."""
        return (self.args[0], self.args[1]) if self.kind == "normal" else (math.log(self.args[0]), self.args[1])

    def reach(self) -> tuple[float, float]:
        """The values the distribution can draw, in the parameter's units: its bounds, or for a log-normal without
        them, exp(mu -+ 8.3 sigma) (u is kept within 2^-53 of 0 and 1, and ndtri(2^-53) is -8.2)."""
        if self.bounds is not None:
            return self.bounds
        mu, sigma = self._normal_parameters()
        with np.errstate(over="ignore", under="ignore"):
            return float(np.exp(mu - 8.3 * sigma)), float(np.exp(mu + 8.3 * sigma))

    def mass_within_bounds(self) -> float:
        mu, sigma = self._normal_parameters()
        lo, hi = self._normal_bounds()
        return float(ndtr((hi - mu) / sigma) - ndtr((lo - mu) / sigma))


def _fmt(v) -> str:
    return str(v).lower() if isinstance(v, bool) else f"{v:g}"


@dataclass(frozen=True)
class Flight:
    """One trajectory request of the sweep: waypoints (a scenario name or a file), planner and time or speed."""

    waypoints: str
    """a scenario name, or a waypoint file's path as the spec gives it"""
    path: str
    """what to load: the scenario name, or the file's path resolved against the spec's directory"""
    planner: str | None
    """None: the waypoints' own (a scenario's default, ``legs`` for a file)"""
    speed_m_s: float | None = None
    time_s: float | None = None

    @property
    def label(self) -> str:
        from flightstack.mission.scenarios import SCENARIOS

        name = self.waypoints if self.waypoints in SCENARIOS else str(Path(self.waypoints).with_suffix(""))
        request = (f" {self.speed_m_s:g} m/s" if self.speed_m_s is not None else
                   f" {self.time_s:g} s" if self.time_s is not None else "")
        return f"{name}{' ' + self.planner if self.planner else ''}{request}"


@dataclass(frozen=True)
class SweepRun:
    """One closed-loop flight of a sweep: everything it depends on."""

    index: int
    sample: int
    """the random streams' index: the condition and seed number (shared by every controller)"""
    controller: str
    flight: Flight
    condition: str
    """the condition's label: the flight and the list axes' values"""
    values: dict
    """every parameter's value for this run, by name"""
    seed: int
    """the spec's root seed"""

    def stream(self, k: int) -> np.random.SeedSequence:
        return np.random.SeedSequence(self.seed, spawn_key=(self.sample, k))


@dataclass(frozen=True)
class SweepSpec:
    """A parsed, checked spec."""

    path: str
    text: str
    seed: int
    seeds: int
    controllers: tuple[str, ...]
    flights: tuple[Flight, ...]
    settle_s: float
    distributions: dict
    """parameter name -> Distribution, every parameter (defaults filled in)"""
    failure_map: tuple[str, str] | None

    def error(self, table: str, key: str, message: str) -> SpecError:
        """A SpecError about the field ``table.key``, naming its line in the spec."""
        return _Locator(self.text, self.path).error(table, key, message)

    @property
    def grid_axes(self) -> list[str]:
        return [p.name for p in PARAMETERS if self.distributions[p.name].kind == "list"]

    @property
    def swept(self) -> list[str]:
        """The parameters that vary from run to run (list axes and random draws)."""
        return [p.name for p in PARAMETERS if self.distributions[p.name].kind != "fixed"]

    def conditions(self) -> list[tuple[Flight, dict]]:
        """Every (flight, list axes' values) combination, in order."""
        axes = self.grid_axes
        combos = list(itertools.product(*(self.distributions[a].args for a in axes)))  # [()] without axes
        return [(flight, dict(zip(axes, combo, strict=True))) for flight in self.flights for combo in combos]

    def count(self) -> int:
        """How many runs the spec makes (computed, not built: a large grid is refused before it is made)."""
        return len(self.flights) * math.prod(len(self.distributions[a].args) for a in self.grid_axes) * \
            self.seeds * len(self.controllers)

    def runs(self) -> list[SweepRun]:
        """Every run, in index order: conditions, then seed numbers, then controllers."""
        out = []
        for c, (flight, grid) in enumerate(self.conditions()):
            label = flight.label + "".join(f", {k}={_fmt(v)}" for k, v in grid.items())
            for s in range(self.seeds):
                sample = c * self.seeds + s
                values = {}
                for k, p in enumerate(PARAMETERS):
                    dist = self.distributions[p.name]
                    if p.name in grid:
                        values[p.name] = grid[p.name]
                    elif dist.random:
                        values[p.name] = dist.draw(np.random.default_rng(np.random.SeedSequence(
                            self.seed, spawn_key=(sample, 1 + k))), p)
                    else:
                        values[p.name] = dist.args[0]
                for controller in self.controllers:
                    out.append(SweepRun(len(out), sample, controller, flight, label, values, self.seed))
        return out


# --- reading a spec -------------------------------------------------------------------------------------------------
def load_spec(path: str | Path) -> SweepSpec:
    """Read and check the spec file at ``path``; :class:`SpecError` names what is wrong and where."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise SpecError(f"{path}: cannot read the spec: {exc}") from exc
    return parse_spec(text, str(path))


def parse_spec(text: str, path: str = "<spec>") -> SweepSpec:
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise SpecError(f"{path}: not valid TOML: {exc}") from exc
    where = _Locator(text, path)
    _known(doc, TOP_KEYS, "", where)
    seed = _integer(doc.get("seed", 0), "seed", where, low=0)
    if seed >= 2**63:  # the table's integer columns are 64-bit
        raise where.error("", "seed", f"must be below 2^63, got {seed}")
    seeds = _integer(doc.get("seeds", 1), "seeds", where, low=1)
    flights_table = _table(doc, "flights", where)
    _known(flights_table, FLIGHT_KEYS, "flights", where)
    controllers = _controllers(flights_table, where)
    flights = _flights(flights_table, where, Path(path).parent)
    settle = flights_table.get("settle_s", 3.0)
    if not (_number(settle) and 0 <= settle <= 600):
        raise where.error("flights", "settle_s", f"must be a number of seconds in [0, 600], got {settle!r}")
    params_table = _table(doc, "parameters", where)
    unknown = [k for k in params_table if k not in BY_NAME]
    if unknown:
        raise where.error("parameters", unknown[0], f"unknown parameter; the parameters are {', '.join(BY_NAME)}")
    dists = {p.name: _distribution(params_table.get(p.name, p.default), p, where) for p in PARAMETERS}
    report = _table(doc, "report", where)
    _known(report, REPORT_KEYS, "report", where)
    failure_map = report.get("failure_map")
    if failure_map is not None:
        if not (isinstance(failure_map, list) and len(failure_map) == 2
                and all(isinstance(k, str) and k in BY_NAME for k in failure_map)
                and failure_map[0] != failure_map[1]):
            raise where.error("report", "failure_map", f"must name two different parameters, got {failure_map!r}")
        failure_map = (failure_map[0], failure_map[1])
    spec = SweepSpec(path, text, seed, seeds, controllers, flights, float(settle), dists, failure_map)
    if spec.count() > MAX_RUNS:
        raise where.error("", "seeds", f"the spec makes {spec.count()} runs, more than {MAX_RUNS}")
    return spec


class _Locator:
    """Finds the line of a field in the spec's text, for the error messages (tomllib gives no positions)."""

    def __init__(self, text: str, path: str):
        self.lines = text.splitlines()
        self.path = path

    def line(self, table: str, key: str) -> int | None:
        current = ""
        for n, raw in enumerate(self.lines, start=1):
            line = raw.split("#", 1)[0].strip()
            header = re.fullmatch(r"\[\s*([A-Za-z0-9_.\-]+)\s*\]", line)
            if header:
                current = header.group(1)
                if key == "" and current == table:
                    return n
            elif current == table and re.match(rf"{re.escape(key)}\s*=", line):
                return n
        return None

    def error(self, table: str, key: str, message: str) -> SpecError:
        n = self.line(table, key)
        name = f"{table}.{key}" if table and key else table or key
        return SpecError(f"{self.path}{f', line {n}' if n else ''}: field '{name}': {message}")


def _known(table: dict, keys: tuple[str, ...], name: str, where: _Locator) -> None:
    for key in table:
        if key not in keys:
            raise where.error(name, key, f"unknown field; {'the top level' if not name else f'[{name}]'} has "
                              f"{', '.join(keys)}")


def _table(doc: dict, name: str, where: _Locator) -> dict:
    value = doc.get(name, {})
    if not isinstance(value, dict):
        raise where.error("", name, "must be a table")
    return value


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _integer(v: Any, key: str, where: _Locator, low: int) -> int:
    if not (isinstance(v, int) and not isinstance(v, bool) and v >= low):
        raise where.error("", key, f"must be an integer >= {low}, got {v!r}")
    return v


def _strings(table: dict, key: str, where: _Locator, default: list | None = None) -> list:
    value = table.get(key, default)
    if value is None:
        raise where.error("flights", key, "is required")
    if isinstance(value, str):
        value = [value]
    if not (isinstance(value, list) and value and all(isinstance(v, str) and v for v in value)):
        raise where.error("flights", key, f"must be a non-empty list of names, got {value!r}")
    if len(set(value)) != len(value):
        raise where.error("flights", key, "names a value twice")
    return value


def _controllers(table: dict, where: _Locator) -> tuple[str, ...]:
    from flightstack.control.registry import CONTROLLERS

    names = _strings(table, "controllers", where, default=None)
    for name in names:
        if name not in CONTROLLERS:
            raise where.error("flights", "controllers", f"unknown controller {name!r}; choose from "
                              f"{', '.join(CONTROLLERS)}")
    return tuple(names)


def _flights(table: dict, where: _Locator, base: Path) -> tuple[Flight, ...]:
    from flightstack.config import PLANNER_NAMES
    from flightstack.mission.scenarios import SCENARIOS

    waypoints = _strings(table, "waypoints", where, default=None)
    paths = []
    for w in waypoints:
        if w in SCENARIOS:
            paths.append(w)
            continue
        resolved = Path(w) if Path(w).is_absolute() else base / w
        if not resolved.is_file():
            raise where.error("flights", "waypoints", f"{w!r} is neither a scenario ({', '.join(SCENARIOS)}) nor a "
                              f"file (looked for {resolved})")
        paths.append(str(resolved))
    planners = table.get("planners")
    if planners is not None:
        planners = _strings(table, "planners", where)
        for p in planners:
            if p not in PLANNER_NAMES[1:]:
                raise where.error("flights", "planners", f"unknown planner {p!r}; choose from "
                                  f"{', '.join(PLANNER_NAMES[1:])}")
    if "speeds_m_s" in table and "times_s" in table:
        raise where.error("flights", "times_s", "give speeds_m_s or times_s, not both")
    requests: list[tuple[float | None, float | None]] = [(None, None)]
    for key in ("speeds_m_s", "times_s"):
        if key in table:
            values = table[key] if isinstance(table[key], list) else [table[key]]
            if not (values and all(_number(v) and v > 0 for v in values)):
                raise where.error("flights", key, f"must be positive numbers, got {table[key]!r}")
            requests = [(float(v), None) if key == "speeds_m_s" else (None, float(v)) for v in values]
    return tuple(Flight(w, p, planner, speed, time) for w, p in zip(waypoints, paths, strict=True)
                 for planner in (planners or [None]) for speed, time in requests)


def _distribution(value: Any, p: Parameter, where: _Locator) -> Distribution:
    def fail(message: str) -> SpecError:
        return where.error("parameters", p.name, message)

    def scalar(v: Any):
        if p.kind is bool:
            if not isinstance(v, bool):
                raise fail(f"must be true or false, got {v!r}")
            return v
        if p.kind is int and not (isinstance(v, int) and not isinstance(v, bool)):
            raise fail(f"must be an integer, got {v!r}")
        if not _number(v):
            raise fail(f"must be a finite number, got {v!r}")
        if not p.contains(v):
            raise fail(f"{v!r} is outside the domain {p.domain()}")
        return p.kind(v)

    if not isinstance(value, dict):
        return Distribution("fixed", (scalar(value),))
    kinds = [k for k in value if k in ("fixed", "list", "uniform", "normal", "lognormal")]
    extra = [k for k in value if k not in ("fixed", "list", "uniform", "normal", "lognormal", "bounds")]
    if len(kinds) != 1 or extra:
        raise fail("must be a value or one of { fixed = x }, { list = [...] }, { uniform = [lo, hi] }, "
                   "{ normal = [mean, std], bounds = [lo, hi] }, { lognormal = [median, sigma], bounds = [lo, hi] }")
    kind, args = kinds[0], value[kinds[0]]
    if kind in ("fixed", "list") and "bounds" in value:
        raise fail(f"a {kind} value takes no bounds")
    if kind == "fixed":
        return Distribution("fixed", (scalar(args),))
    if kind == "list":
        if not (isinstance(args, list) and args):
            raise fail(f"list must be a non-empty list, got {args!r}")
        values = tuple(scalar(v) for v in args)
        if len(set(values)) != len(values):
            raise fail("list names a value twice")
        return Distribution("list", values)
    if p.kind is bool:
        raise fail(f"is true or false: a fixed value or a list, not {kind}")
    if not (isinstance(args, list) and len(args) == 2 and all(_number(v) for v in args)):
        raise fail(f"{kind} takes two finite numbers, got {args!r}")
    if p.kind is int and kind != "uniform":
        raise fail(f"is an integer: a fixed value, a list or a uniform range, not {kind}")
    if kind == "uniform":
        lo, hi = (scalar(v) for v in args)
        if not lo < hi:
            raise fail(f"uniform needs lo < hi, got {args!r}")
        if "bounds" in value:
            raise fail("uniform takes no bounds: its range is its bounds")
        return Distribution("uniform", (lo, hi))
    if args[1] <= 0:
        raise fail(f"{kind}'s second number (the standard deviation) must be positive, got {args[1]!r}")
    if kind == "lognormal" and args[0] <= 0:
        raise fail(f"lognormal's median must be positive, got {args[0]!r}")
    bounds = value.get("bounds")
    if bounds is not None:
        if not (isinstance(bounds, list) and len(bounds) == 2 and all(_number(v) for v in bounds)
                and bounds[0] < bounds[1]):
            raise where.error("parameters", p.name, f"bounds must be [lo, hi] with lo < hi, got {bounds!r}")
        for b in bounds:
            if not p.contains(b):
                raise fail(f"bound {b!r} is outside the domain {p.domain()}")
        bounds = (float(bounds[0]), float(bounds[1]))
    else:
        support = (-INF, INF) if kind == "normal" else (0.0, INF)  # open ends: (0, inf) fits [0, inf) and (0, inf)
        if not (support[0] >= p.low and support[1] <= p.high):
            raise fail(f"a {kind} can leave the domain {p.domain()}: give bounds = [lo, hi]")
    dist = Distribution(kind, (float(args[0]), float(args[1])), bounds)
    if dist.mass_within_bounds() < 1e-9:
        raise fail(f"the bounds hold almost none of the {kind}'s probability (< 1e-9)")
    lo, hi = dist.reach()
    if not (math.isfinite(lo) and math.isfinite(hi) and p.contains(lo) and p.contains(hi)):
        raise fail(f"this {kind} can draw {lo:g} .. {hi:g}, beyond the domain {p.domain()} or a finite number: "
                   "give bounds = [lo, hi]")
    return dist
