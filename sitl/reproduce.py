"""Chapter 4 of the thesis, claim by claim: ``sitl reproduce [--out DIR] [--jobs N] [--quick]``.

Every study of the thesis's chapter 4 is flown in the in-process closed loop (``sitl/batch.py``: 250 Hz, the
one-sample computation delay, the thesis vehicle), on all cores; then each claim of the chapter is checked against
the figures and gets a verdict: **reproduced** (our figures show what the thesis says), **refuted** (they show the
opposite), **differs** (it holds only under a condition the thesis did not state, or only in part), or **not run**
(the study it needs is not in this run: ``--quick``, or not built yet). Each verdict follows a rule written beside it
in the report, fixed before the figures were seen, so a reader can apply it to the numbers themselves.

The studies (:func:`studies`): the piecewise-linear path ``linear63`` in 25 s and 40 s; the spiral at 4 and 6 m/s with
the default quintic spline and with the thesis's cubic; the three thesis controllers and the geometric baseline;
three noise set-ups: ``off``, ``thesis`` (noise on the LQG's measurements only, as the thesis simulated it: the other
two controllers were given the true state) and ``equal`` (the same noise for all); mass +10..50 % and mass plus
inertia +10..50 % in 10 % steps on the spiral at 4 m/s (thesis noise set-up); delay compensation on and off;
feedback linearization with its optional online mass estimate, and told the plant's mass (the acceleration and jerk
it feeds back then the plant's own, as the thesis's appendix A.3 fed them). Every row of the report comes with the
``sitl run`` command that flies it alone (a configuration file beside the report where the run sets a
controller's weights).

The module is pure computation and file writing; :func:`main` is the command line.
"""

from __future__ import annotations

import argparse
import base64
import contextlib
import dataclasses
import math
import os
import sys
import time
from collections.abc import Callable, Iterable
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from html import escape
from pathlib import Path
from typing import NamedTuple

import numpy as np

from flightstack.atomic_file import write_atomically
from flightstack.estimation.noise import SensorNoise
from flightstack.params import VehicleParams
from sitl.progress import ProgressLine

THESIS_CONTROLLERS = ("successive", "lqg", "feedback_lin")
CONTROLLERS = (*THESIS_CONTROLLERS, "geometric")
FLIGHTS = {
    "linear63_25": ("linear63", "linear", {"time_s": 25.0}),
    "linear63_40": ("linear63", "linear", {"time_s": 40.0}),
    "spiral4": ("spiral", "spline", {"speed_m_s": 4.0}),
    "spiral6": ("spiral", "spline", {"speed_m_s": 6.0}),
}
"""flight name -> (scenario, planner, the request's time or speed): the thesis's four test flights"""
NOISE_SETUPS = ("off", "thesis", "equal")
MASS_STEPS = (1.1, 1.2, 1.3, 1.4, 1.5)
CRUISE_SPEED_FRACTION = 0.95
"""a tick is in cruise while the reference speed is at least this fraction of the flight's peak reference speed"""
TRACE_DECIMATION = 10
"""every 10th tick (25 Hz) of each run is kept for the figures"""
VERDICTS = ("reproduced", "refuted", "differs", "not run")
_MODEL = VehicleParams()
"""the thesis vehicle, the controllers' model in every run (read-only: a frozen dataclass)"""
MASS_ESTIMATE_TAU_S = 1.0
"""feedback linearization's online mass estimate, when a run has it: its time constant [s] (``mass_tau_s``)"""
FL_MASSES = ("model", "estimate", "plant")
"""the mass feedback linearization's acceleration and jerk use: the model's (its default), its online estimate
from the accelerometer, or the plant's, told to it (the plant's own derivatives, as the thesis's appendix A.3
fed them)"""


@dataclass(frozen=True)
class Run:
    """One closed-loop flight of a study."""

    controller: str
    flight: str
    noise: str = "equal"
    """"off", "thesis" (noise for the LQG only) or "equal" (for all)"""
    spline: str = "quintic"
    mass_scale: float = 1.0
    inertia_scale: float = 1.0
    delay_comp: bool = True
    fl_mass: str = "model"
    """feedback linearization's mass, one of ``FL_MASSES``: "estimate" is ``mass_tau_s`` = ``MASS_ESTIMATE_TAU_S``,
    "plant" is ``plant_mass_kg`` = the plant's mass"""

    def weights(self, params) -> dict:
        """The controller's keyword weights this run sets for the model ``params``."""
        if self.fl_mass == "estimate":
            return {"mass_tau_s": MASS_ESTIMATE_TAU_S}
        if self.fl_mass == "plant":
            return {"plant_mass_kg": params.mass_kg * self.mass_scale}
        return {}

    def config_file(self, params) -> tuple[str, str] | None:
        """(file name, TOML text) of the configuration file that gives ``sitl run`` this run's weights, None when
        it needs none (the report writes the files beside it)."""
        weights = self.weights(params)
        if not weights:
            return None
        scale = f"_{self.mass_scale:g}" if self.fl_mass == "plant" else ""
        lines = [f"[controller.{self.controller}]", *(f"{k} = {v!r}" for k, v in weights.items())]
        return f"{self.controller}_{self.fl_mass}_mass{scale}.toml", "\n".join(lines) + "\n"

    @property
    def path_spline(self) -> str:
        """The spline of this run's path: ``spline`` for the spline planner's flights, "" for the others."""
        return self.spline if FLIGHTS[self.flight][1] == "spline" else ""

    @property
    def noisy(self) -> bool:
        return self.noise == "equal" or (self.noise == "thesis" and self.controller == "lqg")

    def key(self) -> tuple:
        """What the flight depends on (the noise set-up resolved for this controller): equal keys, one flight."""
        return (self.controller, self.flight, self.noisy, self.path_spline, self.mass_scale, self.inertia_scale,
                self.delay_comp, self.fl_mass)

    def command(self) -> str:
        """The ``sitl run`` command that flies this run alone."""
        scenario, planner, request = FLIGHTS[self.flight]
        words = ["sitl run", f"--controller {self.controller}", f"--scenario {scenario}", f"--planner {planner}"]
        words += [f"--time {request['time_s']:g}" if "time_s" in request else f"--speed {request['speed_m_s']:g}"]
        if self.path_spline not in ("", "quintic"):
            words.append(f"--spline {self.spline}")
        words.append(f"--noise {'on' if self.noisy else 'off'}")
        if self.mass_scale != 1.0:
            words.append(f"--mass-scale {self.mass_scale:g}")
        if self.inertia_scale != 1.0:
            words.append(f"--inertia-scale {self.inertia_scale:g}")
        if not self.delay_comp:
            words.append("--delay-comp off")
        config = self.config_file(_MODEL)
        if config is not None:
            words.append(f"--config {config[0]}")
        return " ".join(words)


def studies(quick: bool = False) -> list[Run]:
    """The runs of every study, each flight once (:meth:`Run.key`); ``quick``: a subset for a smoke run."""
    runs: list[Run] = []
    flights = ("linear63_25", "spiral4") if quick else tuple(FLIGHTS)
    for controller in CONTROLLERS:
        for flight in flights:
            runs += [Run(controller, flight, noise) for noise in NOISE_SETUPS]
        if not quick:
            runs += [Run(controller, flight, noise, spline="cubic") for flight in ("spiral4", "spiral6")
                     for noise in ("off", "equal")]
            runs += [Run(controller, flight, "equal", delay_comp=False) for flight in ("spiral4", "spiral6")]
        for scale in (1.5,) if quick else MASS_STEPS:
            runs += [Run(controller, "spiral4", "thesis", mass_scale=scale),
                     Run(controller, "spiral4", "thesis", mass_scale=scale, inertia_scale=scale)]
    runs += [Run("feedback_lin", "spiral4", "thesis", mass_scale=1.5, inertia_scale=inertia, fl_mass=mass)
             for inertia in (1.0, 1.5) for mass in ("estimate", "plant")]
    unique: dict[tuple, Run] = {}
    for run in runs:
        unique.setdefault(run.key(), run)
    return list(unique.values())


# --- one flight ---------------------------------------------------------------------------------------------------
def plan_flights(runs: Iterable[Run], params) -> dict[tuple[str, str], object]:
    """The trajectory of each (flight, spline) the runs need, planned once."""
    from flightstack.mission.scenarios import load_scenario
    from flightstack.trajectory.planning import plan

    plans = {}
    for run in runs:
        scenario, planner, request = FLIGHTS[run.flight]
        if (run.flight, run.path_spline) not in plans:
            positions = load_scenario(scenario)[1].positions
            plans[run.flight, run.path_spline] = plan(planner, positions, params, cubic=run.path_spline == "cubic",
                                                      **request).trajectory
    return plans


def metrics(time_s: np.ndarray, pos: np.ndarray, ref: np.ndarray, ref_speed: np.ndarray, duration_s: float,
            rotor_cmd: np.ndarray, saturated: np.ndarray) -> dict:
    """The figures of one flight: errors whole, horizontal and vertical, by phase (cruise: the reference speed at
    least ``CRUISE_SPEED_FRACTION`` of its peak; ramps: the rest of the path's time; hold: after the path), the
    final error (and its signed z part), rotor saturation by phase and the roughness of the rotor commands (the RMS
    of their second difference [rad/s], which a smooth command keeps near zero and noise raises)."""
    err = pos - ref
    norm, horizontal = np.linalg.norm(err, axis=1), np.linalg.norm(err[:, :2], axis=1)
    on_path = time_s <= duration_s
    cruise = on_path & (ref_speed >= CRUISE_SPEED_FRACTION * ref_speed[on_path].max())
    ramps = on_path & ~cruise

    def rms(x, where=None):
        x = x if where is None else x[where]
        return float(np.sqrt(np.mean(x**2))) if x.size else math.nan

    def share(where):
        return float(np.mean(saturated[where])) if where.any() else math.nan

    second = np.diff(rotor_cmd, n=2, axis=0)
    return {
        "rmse_m": rms(norm), "rmse_xy_m": rms(horizontal), "rmse_z_m": rms(err[:, 2]),
        "max_error_m": float(norm.max()), "max_xy_m": float(horizontal.max()),
        "max_z_m": float(np.abs(err[:, 2]).max()),
        "rmse_cruise_m": rms(norm, cruise), "rmse_ramps_m": rms(norm, ramps), "rmse_hold_m": rms(norm, ~on_path),
        "final_error_m": float(norm[-1]), "final_z_m": float(err[-1, 2]),
        "saturation_cruise": share(cruise), "saturation_ramps": share(ramps),
        "rotor_roughness_rad_s": float(np.sqrt(np.mean(second**2))) if len(second) else math.nan,
    }


def fly(run: Run, trajectory, params) -> dict:
    """Fly ``run`` on its planned ``trajectory``: its :func:`metrics`, completion, wall time and a decimated trace
    (time, error ENU, rotor commands) for the figures."""
    from sitl.batch import run_closed_loop

    result = run_closed_loop(run.controller, trajectory, params, mass_scale=run.mass_scale,
                             inertia_scale=run.inertia_scale, noise=SensorNoise() if run.noisy else SensorNoise.off(),
                             delay_compensation=run.delay_comp,
                             weights=run.weights(params))
    t = result.time_s
    ref_speed = np.linalg.norm(trajectory.sample(np.minimum(t, trajectory.duration)).vel, axis=-1)
    out = metrics(t, result.pos_m, result.ref_pos_m, np.atleast_1d(ref_speed), trajectory.duration,
                  result.rotor_cmd_rad_s, result.saturated)
    keep = slice(None, None, TRACE_DECIMATION)
    out.update(completed=result.completed, reason=result.reason, wall_s=result.wall_s, trace_t=t[keep],
               trace_err=(result.pos_m - result.ref_pos_m)[keep], trace_rotor=result.rotor_cmd_rad_s[keep],
               trace_pos=result.pos_m[keep], trace_quat=result.quat[keep])
    return out


def _fly_task(run: Run, trajectory, params) -> tuple[Run, dict]:
    try:
        return run, fly(run, trajectory, params)
    except Exception as exc:  # noqa: BLE001 - a run that raises is a failed row, never an aborted report
        return run, {"completed": False, "reason": f"{type(exc).__name__}: {exc}"}


def fly_all(runs: list[Run], params, jobs: int, progress: Callable[[int, int, float], None] | None = None) -> dict:
    """Every run on ``jobs`` worker processes (1: in this process): Run -> its figures."""
    plans = plan_flights(runs, params)
    tasks = [(run, plans[run.flight, run.path_spline], params) for run in runs]
    results, t0 = {}, time.monotonic()
    with contextlib.ExitStack() as stack:
        if jobs <= 1:
            done = (_fly_task(*task) for task in tasks)
        else:
            pool = stack.enter_context(ProcessPoolExecutor(max_workers=jobs))
            done = (future.result() for future in as_completed([pool.submit(_fly_task, *task) for task in tasks]))
        for run, figures in done:
            results[run] = figures
            if progress:
                progress(len(results), len(runs), time.monotonic() - t0)
    return results


# --- the claims -----------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Claim:
    """One claim of chapter 4 and what the figures say about it."""

    section: str
    claim: str
    figures: str
    """our figures, in one line"""
    verdict: str
    why: str
    """the rule the verdict follows, and what it means"""
    figure: str
    """the file name of the figure that shows it ('' if none)"""


class Results:
    """The figures of a set of runs, looked up by what a run is; None for a run not flown."""

    def __init__(self, flown: dict[Run, dict]):
        self._by_key = {run.key(): (run, figures) for run, figures in flown.items()}

    def get(self, run: Run) -> dict | None:
        found = self._by_key.get(run.key())
        return None if found is None or not found[1].get("completed", False) else found[1]

    def runs(self) -> list[tuple[Run, dict]]:
        return list(self._by_key.values())


class Judged(NamedTuple):
    """What a judge of a claim returns."""

    figures: str
    verdict: str
    rule: str


def _mm(x: float) -> str:
    return f"{x * 1000:.1f} mm"


def _claim(section, text, figure, needed: list[Run], results: Results, judge) -> Claim:
    """A Claim from ``judge(*figures of needed)`` -> (figures text, verdict, why); 'not run' if any run is missing."""
    figures = [results.get(run) for run in needed]
    if any(f is None for f in figures):
        missing = [run.command() for run, f in zip(needed, figures, strict=True) if f is None]
        return Claim(section, text, "", "not run", f"needs {len(missing)} run(s) not in this report (e.g. "
                     f"`{missing[0]}`), or one did not complete", figure)
    judged = judge(*figures)
    if judged.verdict not in VERDICTS:
        raise ValueError(f"verdict {judged.verdict!r} is not one of {VERDICTS}")
    return Claim(section, text, judged.figures, judged.verdict, "rule: " + judged.rule, figure)


def _each(names, figures, key: str, fmt: Callable[[float], str] = _mm) -> str:
    """ "name value, name value, ..." of ``figures[i][key]``."""
    return ", ".join(f"{name} {fmt(f[key])}" for name, f in zip(names, figures, strict=True))


def _ratio(x: float) -> str:
    return f"{x:.1f}x"


def _rough(x: float) -> str:
    return f"{x:.3f} rad/s"


def claims(results: Results) -> list[Claim]:
    """Every claim of the thesis's chapter 4, judged on ``results``. Each judge gets the figures of the runs listed
    with it and returns (our figures in one line, the verdict, the rule it followed)."""
    thesis = THESIS_CONTROLLERS

    def per(flight, noise="thesis", **kw):
        return [Run(c, flight, noise, **kw) for c in thesis]

    def longer(*f):
        r25, r40 = f[:3], f[3:]
        shown = "; ".join(f"{c} {_mm(a['rmse_m'])} -> {_mm(b['rmse_m'])}" for c, a, b in zip(thesis, r25, r40,
                                                                                           strict=True))
        ok = all(b["rmse_m"] < a["rmse_m"] for a, b in zip(r25, r40, strict=True))
        return Judged(f"RMSE in 25 s -> 40 s: {shown}", "reproduced" if ok else "refuted",
                      "reproduced if every controller's RMSE is smaller in 40 s than in 25 s")

    def lqg_worst(*f):
        th, eq = f[:3], f[3:]
        worst_thesis = th[1]["rmse_m"] > max(th[0]["rmse_m"], th[2]["rmse_m"])
        worst_equal = eq[1]["rmse_m"] > max(eq[0]["rmse_m"], eq[2]["rmse_m"])
        return Judged(f"RMSE, thesis set-up: {_each(thesis, th, 'rmse_m')}; equal noise: {_each(thesis, eq, 'rmse_m')}",
                      "reproduced" if worst_thesis and worst_equal else "differs" if worst_thesis else "refuted",
                      "reproduced if the LQG's RMSE is the largest of the three both in the thesis's set-up (noise "
                      "on the LQG only) and with equal noise; differs if only in the thesis's set-up")

    def lqg_settles(noisy, clean):
        band = 3.0 * SensorNoise().pos_std_m
        ok = clean["final_error_m"] < noisy["final_error_m"] <= band
        return Judged(f"final error {_mm(noisy['final_error_m'])} with noise, {_mm(clean['final_error_m'])} without",
                      "reproduced" if ok else "refuted",
                      f"reproduced if the noisy final error is within 3 position-noise standard deviations "
                      f"({_mm(band)}) and above the noise-free one")

    def rough(*f):
        th, off = f[:3], f[3:]
        key = "rotor_roughness_rad_s"
        noisy = th[1][key] > 3 * max(th[0][key], th[2][key])
        smooth = off[1][key] < 2 * max(off[0][key], off[2][key])
        return Judged(f"rotor-command roughness, thesis set-up: {_each(thesis, th, key, _rough)}; noise off: "
                      f"{_each(thesis, off, key, _rough)}",
                      "reproduced" if noisy and smooth else "differs" if noisy or smooth else "refuted",
                      "reproduced if the LQG's commands are over 3x as rough as the others' in the thesis's set-up "
                      "and under 2x without noise (roughness: the RMS of the commands' second difference)")

    def ramps_vs_cruise(f):
        ratio = f["rmse_ramps_m"] / f["rmse_cruise_m"]
        return Judged(f"RMSE in the ramps {_mm(f['rmse_ramps_m'])}, in cruise {_mm(f['rmse_cruise_m'])} "
                      f"({ratio:.1f}x)", "reproduced" if ratio > 1.5 else "refuted",
                      "reproduced if the RMSE while the reference speeds up or slows down is over 1.5x that in "
                      f"cruise (the reference speed at least {CRUISE_SPEED_FRACTION:.0%} of its peak)")

    def saturates(f):
        ok = f["saturation_ramps"] > 0 and f["saturation_ramps"] > f["saturation_cruise"]
        return Judged(f"rotor saturation on {f['saturation_ramps']:.1%} of the ticks in the ramps, "
                      f"{f['saturation_cruise']:.1%} in cruise", "reproduced" if ok else "refuted",
                      "reproduced if the mixer saturates on some ticks of the ramps, more often than in cruise "
                      "(our plans are checked to keep 10 % of the rotor range free at each end)")

    def gap(*f):
        lin, spi = f[:3], f[3:]
        r_lin = lin[1]["rmse_m"] / min(lin[0]["rmse_m"], lin[2]["rmse_m"])
        r_spi = spi[1]["rmse_m"] / min(spi[0]["rmse_m"], spi[2]["rmse_m"])
        return Judged(f"the LQG's RMSE over the best other's: {r_lin:.1f}x on linear63 (25 s), {r_spi:.1f}x on the "
                      "spiral (4 m/s)", "reproduced" if r_spi < r_lin else "refuted",
                      "reproduced if the LQG's RMSE over the best of the other two is smaller on the spiral than on "
                      "the piecewise-linear path (thesis set-up)")

    def fl_ramps(fl, succ):
        r_fl = fl["rmse_ramps_m"] / fl["rmse_cruise_m"]
        r_s = succ["rmse_ramps_m"] / succ["rmse_cruise_m"]
        return Judged(f"RMSE in the ramps over cruise: feedback_lin {r_fl:.1f}x ({_mm(fl['rmse_ramps_m'])} / "
                      f"{_mm(fl['rmse_cruise_m'])}), successive {r_s:.1f}x",
                      "reproduced" if r_fl > 2 and r_fl > r_s else "refuted",
                      "reproduced if feedback linearization's ramp RMSE is over 2x its cruise RMSE and that ratio is "
                      "above the successive controller's")

    def z_offset(nominal, heavy):
        ok = heavy["final_z_m"] < -0.05 and heavy["rmse_xy_m"] < 3 * max(nominal["rmse_xy_m"], 0.005)
        return Judged(f"+50 % mass: final z error {_mm(heavy['final_z_m'])}, horizontal RMSE "
                      f"{_mm(nominal['rmse_xy_m'])} -> {_mm(heavy['rmse_xy_m'])}", "reproduced" if ok else "refuted",
                      "reproduced if at +50 % mass it ends over 50 mm low while its horizontal RMSE stays under 3x "
                      "the nominal one (or 15 mm)")

    def fl_holds(heavy, estimate, plant):
        held = heavy["final_error_m"] < 0.01
        return Judged(f"+50 % mass: final error {_mm(heavy['final_error_m'])} (z {_mm(heavy['final_z_m'])}) with the "
                      f"model's mass; {_mm(plant['final_error_m'])} told the plant's (the thesis's set-up); "
                      f"{_mm(estimate['final_error_m'])} with its online mass estimate",
                      "reproduced" if held else "differs" if plant["final_error_m"] < 0.01 else "refuted",
                      "reproduced if it ends within 10 mm at +50 % mass as it is; differs if only when told the "
                      "plant's mass, so that the acceleration and jerk it feeds back are the plant's own, as the "
                      "thesis's appendix A.3.1 fed them. With the model's mass they come from the model and its own "
                      "thrust states, which cannot see a mass error; the online estimate is this stack's remedy")

    def fl_sensitive(*f):
        ratios = [h["rmse_ramps_m"] / h["rmse_cruise_m"] for h in f]
        return Judged("at +50 % mass, RMSE in the ramps over cruise: " + ", ".join(
                          f"{c} {_ratio(r)}" for c, r in zip(thesis, ratios, strict=True)),
                      "reproduced" if ratios[2] > max(ratios[0], ratios[1]) else "refuted",
                      "reproduced if, at +50 % mass, feedback linearization's RMSE in the ramps over its RMSE in "
                      "cruise is the largest of the three (the mass error's steady offset is in both)")

    def inertia_barely(mass, both):
        r, peak = both["rmse_m"] / mass["rmse_m"], both["max_xy_m"] / mass["max_xy_m"]
        ok = 0.8 <= r <= 1.25
        return Judged(f"+50 %: RMSE {_mm(mass['rmse_m'])} (mass) -> {_mm(both['rmse_m'])} (mass and inertia), "
                      f"{r:.2f}x; horizontal peak {_mm(mass['max_xy_m'])} -> {_mm(both['max_xy_m'])} ({peak:.1f}x)",
                      "reproduced" if ok and peak <= 1.5 else "differs" if ok else "refuted",
                      "reproduced if adding the inertia error changes the RMSE by under 25 % and the horizontal "
                      "peak by under 50 %; differs if only the RMSE holds")

    def fl_inertia(mass, both):
        r = both["max_xy_m"] / mass["max_xy_m"]
        return Judged(f"+50 %: horizontal peak error {_mm(mass['max_xy_m'])} (mass) -> {_mm(both['max_xy_m'])} (mass "
                      f"and inertia), {r:.2f}x; RMSE {_mm(mass['rmse_m'])} -> {_mm(both['rmse_m'])}",
                      "reproduced" if r > 1.5 else "refuted",
                      "reproduced if adding the inertia error raises its horizontal peak error by over 50 % (the "
                      "RMSE is mostly the mass error's z offset, which the inertia does not move)")

    def compensation(*f):
        on, off = f[:4], f[4:]
        shown = ", ".join(f"{c} {_mm(a['rmse_m'])} -> {_mm(b['rmse_m'])}" for c, a, b in zip(CONTROLLERS, on, off,
                                                                                            strict=True))
        better = all(a["rmse_m"] < b["rmse_m"] for a, b in zip(on, off, strict=True))
        return Judged(f"spiral 6 m/s, equal noise, RMSE with -> without the compensation: {shown}",
                      "reproduced" if better else "differs",
                      "reproduced if every controller tracks better with the one-step delay compensation than without "
                      "it (the thesis proposes it for a discrete loop and simulates a continuous one)")

    def cubic(*f):
        q, c = f[:3], f[3:]
        close = all(abs(b["rmse_m"] - a["rmse_m"]) <= 0.5 * a["rmse_m"] for a, b in zip(q, c, strict=True))
        return Judged("spiral 4 m/s, noise off, RMSE quintic / cubic: " + ", ".join(
                          f"{n} {_mm(a['rmse_m'])} / {_mm(b['rmse_m'])}" for n, a, b in zip(thesis, q, c, strict=True)),
                      "reproduced" if close else "differs",
                      "reproduced if the thesis's cubic spline gives each controller an RMSE within 50 % of the "
                      "default quintic's, so the chapter's findings do not hang on the spline (the cubic's jerk jumps "
                      "at each knot: docs/errata.md item 11)")

    mass = {c: Run(c, "spiral4", "thesis", mass_scale=1.5) for c in thesis}
    both = {c: Run(c, "spiral4", "thesis", mass_scale=1.5, inertia_scale=1.5) for c in thesis}
    table = [
        ("4.1.1", "More time on the piecewise-linear path means smaller errors (40 s against 25 s)",
         "linear63_errors.png", per("linear63_25") + per("linear63_40"), longer),
        ("4.1.1", ("On the piecewise-linear path (25 s) successive and feedback linearization are more accurate than "
         "the LQG"), "linear63_errors.png", per("linear63_25") + per("linear63_25", "equal"), lqg_worst),
        ("4.1.1", "With noise the LQG does not settle at zero error; the end error stays in the range of the noise",
         "linear63_errors.png", [Run("lqg", "linear63_25", "equal"), Run("lqg", "linear63_25", "off")], lqg_settles),
        ("4.1.1", "The LQG's rotor speeds are noisy against the others'; with the noise at zero they are as smooth",
         "linear63_rotors.png", per("linear63_25") + per("linear63_25", "off"), rough),
        ("4.1.2", ("Successive: the error is low and nearly constant in cruise and grows while accelerating and "
         "decelerating (spiral, 6 m/s)"), "spiral_errors.png", [Run("successive", "spiral6", "thesis")],
         ramps_vs_cruise),
        ("4.1.2", "Successive saturates the actuators occasionally while accelerating and decelerating (spiral, 6 m/s)",
         "spiral_errors.png", [Run("successive", "spiral6", "thesis")], saturates),
        ("4.1.2", "On the spiral the LQG's gap to the others is much smaller than on the piecewise-linear path",
         "spiral_errors.png", per("linear63_25") + per("spiral4"), gap),
        ("4.1.2", ("Feedback linearization's error grows much higher at the beginning and the end of the path (spiral, "
         "6 m/s)"), "spiral_errors.png", [Run("feedback_lin", "spiral6", "thesis"),
                                         Run("successive", "spiral6", "thesis")], fl_ramps),
        *[("4.1.3", f"{label} under extra mass: x and y stay accurate, z ends with an offset (no integral action)",
           "robustness.png", [Run(c, "spiral4", "thesis"), mass[c]], z_offset)
          for c, label in (("successive", "Successive"), ("lqg", "The LQG"))],
        ("4.1.3", "Feedback linearization keeps the end position exactly under extra mass", "robustness.png",
         [mass["feedback_lin"], dataclasses.replace(mass["feedback_lin"], fl_mass="estimate"),
          dataclasses.replace(mass["feedback_lin"], fl_mass="plant")], fl_holds),
        ("4.1.3", "Feedback linearization is the most sensitive to the mass error while accelerating",
         "robustness.png", list(mass.values()), fl_sensitive),
        *[("4.1.4", (f"{label}: the inertia error barely changes the tracking (the differences are at the start and "
                     "the end)"), "robustness.png", [mass[c], both[c]], inertia_barely)
          for c, label in (("successive", "Successive"), ("lqg", "The LQG"))],
        ("4.1.4", "Feedback linearization is heavily affected by the inertia error", "robustness.png",
         [mass["feedback_lin"], both["feedback_lin"]], fl_inertia),
        ("4 (intro)", ("A computation delay can be compensated by predicting the state one step ahead (proposed, not "
         "simulated, in the thesis)"), "delay.png", [Run(c, "spiral6", "equal") for c in CONTROLLERS]
         + [Run(c, "spiral6", "equal", delay_comp=False) for c in CONTROLLERS], compensation),
        ("3.1, 4.1.2", "The spline flights: the thesis flies a cubic spline, this stack a quintic by default",
         "spiral_errors.png", per("spiral4", "off") + per("spiral4", "off", spline="cubic"), cubic),
    ]
    return [_claim(section, text, figure, needed, results, judge) for section, text, figure, needed, judge in table]


# --- the report -----------------------------------------------------------------------------------------------------
def _figures(results: Results) -> dict[str, bytes]:
    """The report's figures as PNG bytes by file name (only those whose runs are in ``results``)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from sitl.plots import png_bytes

    figs: dict[str, bytes] = {}

    def save(name, fig):
        figs[name] = png_bytes(fig)

    def traces(runs):
        return [(run, results.get(run)) for run in runs if results.get(run) is not None]

    lin = traces([Run(c, f, "thesis") for f in ("linear63_25", "linear63_40") for c in THESIS_CONTROLLERS])
    if lin:
        fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=False)
        for ax, flight in zip(axes, ("linear63_25", "linear63_40"), strict=True):
            for run, f in lin:
                if run.flight == flight:
                    ax.plot(f["trace_t"], np.linalg.norm(f["trace_err"], axis=1) * 1000, label=run.controller, lw=0.9)
            ax.set(title=f"{flight}: position error (thesis noise set-up)", ylabel="|error| [mm]")
            if ax.lines:
                ax.legend(fontsize=8)
        axes[-1].set_xlabel("t [s]")
        fig.tight_layout()
        save("linear63_errors.png", fig)
    rot = traces([Run(c, "linear63_25", "thesis") for c in THESIS_CONTROLLERS])
    if rot:
        fig, axes = plt.subplots(len(rot), 1, figsize=(9, 2.2 * len(rot)), sharex=True)
        for ax, (run, f) in zip(np.atleast_1d(axes), rot, strict=True):
            ax.plot(f["trace_t"], f["trace_rotor"], lw=0.7)
            ax.set(title=f"{run.controller}: rotor speed commands, linear63 in 25 s", ylabel="[rad/s]")
        np.atleast_1d(axes)[-1].set_xlabel("t [s]")
        fig.tight_layout()
        save("linear63_rotors.png", fig)
    spi = traces([Run(c, f, "thesis") for f in ("spiral4", "spiral6") for c in CONTROLLERS])
    if spi:
        fig, axes = plt.subplots(3, 2, figsize=(11, 7), sharex="col")
        for col, flight in enumerate(("spiral4", "spiral6")):
            for run, f in spi:
                if run.flight == flight:
                    for i in range(3):
                        axes[i, col].plot(f["trace_t"], f["trace_err"][:, i] * 1000, label=run.controller, lw=0.8)
            for i, axis in enumerate("xyz"):
                axes[i, col].set(ylabel=f"{axis} error [mm]")
            axes[0, col].set_title(f"{flight}: error per axis (thesis noise set-up)")
            axes[-1, col].set_xlabel("t [s]")
        axes[0, 0].legend(fontsize=8)
        fig.tight_layout()
        save("spiral_errors.png", fig)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    drawn = False
    for c in THESIS_CONTROLLERS:
        for inertia, style in ((False, "-o"), (True, "--s")):
            pts = [(s, results.get(Run(c, "spiral4", "thesis", mass_scale=s, inertia_scale=s if inertia else 1.0)))
                   for s in (1.0, *MASS_STEPS)]
            pts = [(s, f) for s, f in pts if f is not None]
            if len(pts) < 2:
                continue
            drawn = True
            label = f"{c}, mass{' and inertia' if inertia else ''}"
            scale = [100 * (s - 1) for s, _ in pts]
            axes[0].plot(scale, [f["final_z_m"] * 1000 for _, f in pts], style, label=label, ms=4)
            axes[1].plot(scale, [f["rmse_m"] * 1000 for _, f in pts], style, label=label, ms=4)
    if drawn:
        axes[0].set(xlabel="model error [%]", ylabel="final z error [mm]", title="Where it ends (spiral 4 m/s)")
        axes[1].set(xlabel="model error [%]", ylabel="RMSE [mm]", title="Tracking (spiral 4 m/s)")
        axes[1].legend(fontsize=7)
        fig.tight_layout()
        save("robustness.png", fig)
    else:
        plt.close(fig)
    dl = traces([Run(c, "spiral6", "equal", delay_comp=d) for c in CONTROLLERS for d in (True, False)])
    if dl:
        fig, ax = plt.subplots(figsize=(9, 4))
        for run, f in dl:
            ax.plot(f["trace_t"], np.linalg.norm(f["trace_err"], axis=1) * 1000, lw=0.8,
                    ls="-" if run.delay_comp else ":", label=f"{run.controller}, compensation "
                    f"{'on' if run.delay_comp else 'off'}")
        ax.set(xlabel="t [s]", ylabel="|error| [mm]",
               title="spiral 6 m/s, equal noise: the one-step delay compensation")
        ax.legend(fontsize=7, ncol=2)
        fig.tight_layout()
        save("delay.png", fig)
    return figs


def replay_runs() -> list[Run]:
    """The flights the report gives a 3D replay page: each controller on the spiral at 4 m/s, and feedback
    linearization at +50 % mass (thesis noise set-up), flights every report has, ``--quick`` too."""
    return [*(Run(c, "spiral4", "thesis") for c in CONTROLLERS), Run("feedback_lin", "spiral4", "thesis",
                                                                     mass_scale=1.5)]


def replay_name(run: Run) -> str:
    mass = f"_mass{run.mass_scale:g}" if run.mass_scale != 1.0 else ""
    return f"replay_{run.controller}_{run.flight}{mass}.html"


def flight_log(run: Run, figures: dict):
    """A flight's trace as the ground station's ``FlightLog`` (world ENU, the trace's 25 Hz), for ``gcs replay``'s
    page: position, reference, attitude as MAVLink's roll, pitch, yaw, rotor commands, and the run's command as
    its one status line; no modes or mission items (the in-process loop has none)."""
    from flightstack.model.attitude import rotation_from_quat
    from flightstack.model.frames import mavlink_rpy_from_rotation
    from ground_station.link_io import StatusLine
    from ground_station.telemetry import FlightLog

    t, pos = figures["trace_t"], figures["trace_pos"]
    vel = np.gradient(pos, t, axis=0) if len(t) > 1 else np.zeros_like(pos)
    rpy = np.array([mavlink_rpy_from_rotation(rotation_from_quat(q)) for q in figures["trace_quat"]])
    none, ints = np.zeros(0), np.zeros(0, dtype=np.int64)
    return FlightLog(system_id=1, time_s=t, pos_enu_m=pos, vel_enu_m_s=vel, ref_pos_enu_m=pos - figures["trace_err"],
                     attitude_time_s=t, attitude_rpy_rad=rpy, rotor_time_s=t, rotor_speed_rad_s=figures["trace_rotor"],
                     mission_time_s=none, mission_seq=ints, heartbeat_time_s=none, base_mode=ints, custom_mode=ints,
                     system_status=ints, status=(StatusLine(float(t[0]), 6, run.command()),), skipped_records=0)


def _table(rows: list[list[str]]) -> str:
    head, *body = rows
    lines = ["| " + " | ".join(head) + " |", "| " + " | ".join("---" for _ in head) + " |"]
    lines += ["| " + " | ".join(cell.replace("|", "/") for cell in row) + " |" for row in body]
    return "\n".join(lines)


def _runs_table(results: Results) -> list[list[str]]:
    rows = [["controller", "flight", "noise", "spline", "mass", "inertia", "compensation", "RMSE [mm]", "xy [mm]",
             "z [mm]", "max [mm]", "final z [mm]", "saturated", "completed", "command"]]
    for run, f in sorted(results.runs(), key=lambda item: (item[0].flight, item[0].controller, item[0].noise,
                                                           item[0].mass_scale, item[0].inertia_scale)):
        done = f.get("completed", False)
        nums = [f"{f[k] * 1000:.1f}" for k in ("rmse_m", "rmse_xy_m", "rmse_z_m", "max_error_m", "final_z_m")] \
            if done else ["-"] * 5
        sat = f"{np.nanmean([f['saturation_ramps'], f['saturation_cruise']]):.1%}" if done else "-"
        rows.append([run.controller + ("" if run.fl_mass == "model" else f" ({run.fl_mass}'s mass)"), run.flight,
                     run.noise, run.path_spline, f"{run.mass_scale:g}",
                     f"{run.inertia_scale:g}", "on" if run.delay_comp else "off", *nums, sat,
                     "yes" if done else f"no: {f.get('reason', '')}", f"`{run.command()}`"])
    return rows


def write_report(out_dir: Path, flown: dict[Run, dict], *, quick: bool, wall_s: float) -> tuple[Path, Path]:
    """``out_dir/report.md`` and ``out_dir/report.html`` (self-contained: figures embedded), the figures as PNG
    files beside them and a 3D replay page of each of ``replay_runs()`` (``gcs replay``'s); each file written to a
    temporary name first, so a failure leaves no half-written one."""
    out_dir.mkdir(parents=True, exist_ok=True)
    results = Results(flown)
    found = claims(results)
    figs = _figures(results)
    counts = {v: sum(c.verdict == v for c in found) for v in VERDICTS}
    intro = (f"{len(flown)} closed-loop flights{' (--quick subset)' if quick else ''} in {wall_s:.0f} s; "
             f"{len(found)} claims: " + ", ".join(f"{n} {v}" for v, n in counts.items() if n) + ". "
             "In-process loop at 250 Hz with a one-sample computation delay and its compensation (the thesis: a "
             "continuous loop without delay), the thesis vehicle, seed 0. Noise set-ups: off; thesis (noise on the "
             "LQG's measurements only, the others given the true state, as the thesis simulated them); equal (the "
             "same noise for all). Each verdict follows the rule beside it; the runs behind it are in the table "
             "at the end with the command that flies each alone (run in this directory: the configuration files "
             "the commands name are here).")
    rows = [["section", "the thesis says", "our figures", "verdict", "why", "figure"]]
    rows += [[c.section, c.claim, c.figures or "-", f"**{c.verdict}**", c.why, c.figure if c.figure in figs else "-"]
             for c in found]
    md = ["# Chapter 4, claim by claim", "", intro, "", _table(rows), ""]
    md += [f"![{name}]({name})" for name in figs]
    replays = [(run, replay_name(run)) for run in replay_runs() if results.get(run) is not None]
    if replays:
        md += ["", "## Replays in 3D", "", "Open in a browser (self-contained; `#t=12.5` opens at 12.5 s):", ""]
        md += [f"* [{name}]({name}): `{run.command()}`" for run, name in replays]
    run_rows = _runs_table(results)
    md += ["", "## Every run", "", _table(run_rows), ""]
    html_rows = "".join(
        f"<tr><td>{c.section}</td><td>{_text(c.claim)}</td><td>{_text(c.figures or '-')}</td>"
        f"<td class='{c.verdict.replace(' ', '-')}'>{c.verdict}</td><td>{_text(c.why)}</td>"
        f"<td>{f'<a href=#{c.figure}>{c.figure}</a>' if c.figure in figs else '-'}</td></tr>" for c in found)
    images = "".join(f"<h3 id='{name}'>{name}</h3><img alt='{name}' src='data:image/png;base64,"
                     f"{base64.b64encode(data).decode('ascii')}'>" for name, data in figs.items())
    runs_html = "<tr>" + "".join(f"<th>{h}</th>" for h in run_rows[0]) + "</tr>" + "".join(
        "<tr>" + "".join(f"<td>{_text(cell.strip('`'))}</td>" for cell in row) + "</tr>" for row in run_rows[1:])
    page = (f"<!doctype html><html><head><meta charset='utf-8'><title>Chapter 4, claim by claim</title><style>"
            "body{font-family:sans-serif;max-width:1400px;margin:1em auto}table{border-collapse:collapse}"
            "td,th{border:1px solid #ccc;padding:4px;font-size:13px;vertical-align:top}.reproduced{background:#d9f2d9}"
            ".refuted{background:#f6d5d5}.differs{background:#fbeecb}.not-run{background:#eee}img{max-width:100%}"
            f"</style></head><body><h1>Chapter 4, claim by claim</h1><p>{_text(intro)}</p><table><tr><th>section</th>"
            f"<th>the thesis says</th><th>our figures</th><th>verdict</th><th>why</th><th>figure</th></tr>{html_rows}"
            f"</table><h2>Figures</h2>{images}<h2>Replays in 3D</h2><ul>"
            + "".join(f"<li><a href='{name}'>{name}</a>: <code>{_text(run.command())}</code></li>"
                      for run, name in replays)
            + f"</ul><h2>Every run</h2><table>{runs_html}</table></body></html>")
    configs = {c[0]: c[1].encode() for c in (run.config_file(_MODEL) for run in flown) if c is not None}
    for name, data in [*figs.items(), *configs.items(), ("report.md", "\n".join(md).encode()),
                       ("report.html", page.encode())]:
        write_atomically(out_dir / name, data)
    from ground_station.replay import write_replay

    for run, name in replays:
        write_replay(flight_log(run, results.get(run)), out_dir / name, title=run.command())
    return out_dir / "report.md", out_dir / "report.html"


def _text(text: str) -> str:
    """``text`` as HTML text (``&``, ``<``, ``>`` escaped; quotes stay, as they may in text)."""
    return escape(text, quote=False)


# --- the command line ---------------------------------------------------------------------------------------------
def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="sitl reproduce", description=__doc__.splitlines()[0])
    add_arguments(parser)
    return run_command(parser.parse_args(argv))


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", default="reproduce", metavar="DIR", help="where report.md, report.html and the figures go "
                   "(default ./reproduce)")
    p.add_argument("--jobs", type=int, default=os.cpu_count() or 1, metavar="N",
                   help="worker processes (default: every core)")
    p.add_argument("--quick", action="store_true", help="a subset of the studies (under a minute): a smoke run")


def run_command(args: argparse.Namespace) -> int:
    if args.jobs < 1:
        print("sitl reproduce: --jobs must be at least 1", file=sys.stderr)
        return 2
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        print(f"sitl reproduce: --out {out} is a file, not a directory", file=sys.stderr)
        return 2
    runs = studies(args.quick)
    print(f"sitl reproduce: {len(runs)} flights on {args.jobs} worker(s) ...", file=sys.stderr, flush=True)
    t0 = time.monotonic()
    flown = fly_all(runs, _MODEL, args.jobs, ProgressLine("sitl reproduce").show)
    from ground_station.replay import ReplayOutputError

    try:
        md, html = write_report(out, flown, quick=args.quick, wall_s=time.monotonic() - t0)
    except (OSError, ReplayOutputError) as exc:
        print(f"sitl reproduce: cannot write the report in {out}: {exc}", file=sys.stderr)
        return 2
    found = claims(Results(flown))
    width = max(len(c.claim) for c in found)
    for c in found:
        print(f"  {c.section:<11} {c.claim:<{width}}  {c.verdict}")
    failed = [run for run, f in flown.items() if not f.get("completed", False)]
    print(f"sitl reproduce: wrote {md} and {html}" + (f"; {len(failed)} flight(s) did not complete (see the report)"
                                                      if failed else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())

