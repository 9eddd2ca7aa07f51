"""Monte Carlo sweeps: ``sitl sweep SPEC.toml [--jobs N | --dask ADDRESS] [--out DIR] [--resume] [--run INDEX]``.

The spec (``sitl/sweep_spec.py``; ``sitl sweep --example`` prints one) names the flights, the controllers and the
distributions of the plant's errors, the wind, the sensors and the loop; each run is one flight of the in-process
closed loop (``sitl/batch.py``'s, flown by ``sitl/compiled_loop.py``: the same flight bit for bit) and becomes one
row. Runs go to a local process pool over every core by default,
or with ``--dask tcp://HOST:8786`` to a dask.distributed cluster (``pip install -e '.[cluster]'``); a run depends
on the spec and its index alone, so both give the same rows.

What the output directory holds:

* ``spec.toml``: the spec the sweep was started with (``--resume`` refuses another);
* ``runs.jsonl``: the journal, one JSON row per finished run, appended and flushed to disk as each task of runs
  arrives (``chunks``: up to ``CHUNK_RUNS`` runs of one controller design), so a crash or a kill loses at most the
  tasks in flight, and ``--resume`` flies only the runs it lacks;
* at the end: ``runs.parquet`` (every row, in index order), ``summary.csv`` (the failure rate and RMSE
  percentiles per controller and condition), ``report.md`` and ``report.html`` with the figures
  (``sitl/sweep_report.py``), ``sweep.json`` (the spec's hash and the wall time spent on it).

A run that raises, diverges or loses control is a failed row with its reason, never an aborted sweep. Every row
carries the command that flies it alone (``--run INDEX``), which prints the same row.
"""

from __future__ import annotations

import argparse
import contextlib
import hashlib
import io
import json
import math
import os
import shlex
import sys
import time
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
from importlib import resources
from pathlib import Path

from flightstack.atomic_file import write_atomically
from flightstack.params import VehicleParams
from sitl.progress import ProgressLine
from sitl.sweep_spec import PARAMETERS, SpecError, SweepRun, SweepSpec, load_spec

RESULT_KEYS = ("completed", "reason", "rmse_m", "max_error_m", "final_error_m", "saturation_fraction",
               "peak_tilt_deg", "peak_rotor_speed_rad_s", "flown_s", "wall_s")
"""the figures of a run, as ``RunResult.summary`` names them (``wall_s``: the flight's own wall time [s])"""
JOURNAL, SPEC_COPY, META = "runs.jsonl", "spec.toml", "sweep.json"
EXIT_BAD_INPUT = 2


# --- one run ----------------------------------------------------------------------------------------------------
def plan_flights(spec: SweepSpec, params: VehicleParams) -> dict:
    """The trajectory of each of the spec's flights, planned once; a request the planner refuses is a bad spec."""
    from flightstack.mission.scenarios import flight_request
    from flightstack.trajectory.planning import InfeasibleRequest, NoFeasiblePlan, plan

    plans = {}
    for flight in spec.flights:
        try:
            req = flight_request(flight.path, flight.planner, flight.time_s, flight.speed_m_s)
        except ValueError as exc:  # the file's own errors name its line
            raise spec.error("flights", "waypoints", f"cannot read {flight.waypoints}: {exc}") from exc
        try:
            plans[flight] = plan(req.planner, req.waypoints.positions, params, time_s=req.time_s,
                                 speed_m_s=req.speed_m_s, yaws_rad=req.waypoints.yaws).trajectory
        except (InfeasibleRequest, NoFeasiblePlan, ValueError) as exc:
            field = "speeds_m_s" if flight.speed_m_s is not None else "times_s" if flight.time_s else "planners"
            raise spec.error("flights", field, f"cannot plan {flight.label}: {exc}") from exc
    return plans


def design_key(run: SweepRun) -> tuple:
    """What a run's controller design depends on (``compiled_loop.design_flight``): equal keys, one design."""
    return run.flight, run.controller, run.values["rate_hz"], run.values["delay_compensation"]


def fly(run: SweepRun, trajectory, params: VehicleParams, settle_s: float, designs: dict | None = None) -> dict:
    """Fly ``run`` on its planned ``trajectory``: its figures (``RESULT_KEYS``). The flight is
    ``run_closed_loop``'s, flown by the compiled loop (``sitl/compiled_loop.py``: the same flight bit for bit, six
    to eleven times faster per core); ``designs`` (``design_key`` -> ``FlightDesign``) keeps the controller designs
    of earlier runs of the same task, so that each is designed once."""
    from flightstack.estimation.noise import SensorNoise
    from sitl.compiled_loop import design_flight, fly_designed
    from sitl.environment import Environment

    v = run.values
    designs = {} if designs is None else designs
    key = design_key(run)
    if key not in designs:
        designs[key] = design_flight(run.controller, trajectory, params, rate_hz=v["rate_hz"],
                                     delay_compensation=v["delay_compensation"], settle_s=settle_s)
    heading = math.radians(v["wind_direction_deg"])
    env = Environment(wind_force_n=(v["wind_mean_n"] * math.cos(heading), v["wind_mean_n"] * math.sin(heading), 0.0),
                      gust_std_n=v["gust_std_n"], gust_time_constant_s=v["gust_time_constant_s"])
    result = fly_designed(
        designs[key], mass_scale=v["mass_scale"], inertia_scale=v["inertia_scale"], thrust_scale=v["thrust_scale"],
        rotor_time_scale=v["rotor_tau_scale"], env=env,
        noise=SensorNoise().scaled(white=v["noise_scale"], bias=v["bias_scale"]), delay_samples=v["delay_samples"],
        seed=run.stream(0))
    summary = result.summary()
    summary["wall_s"] = result.wall_s
    return {k: summary[k] for k in RESULT_KEYS}


def row(run: SweepRun, figures: dict, spec_path: str) -> dict:
    """The table row of ``run``: what it is, its parameters, its figures and the command that flies it alone."""
    flight = run.flight
    nan = math.nan
    return {
        "index": run.index, "sample": run.sample, "controller": run.controller, "condition": run.condition,
        "waypoints": flight.waypoints, "planner": flight.planner or "",
        "speed_m_s": nan if flight.speed_m_s is None else flight.speed_m_s,
        "time_s": nan if flight.time_s is None else flight.time_s, "seed": run.seed,
        **{p.name: run.values[p.name] for p in PARAMETERS},
        **{k: figures.get(k, nan) for k in RESULT_KEYS if k not in ("completed", "reason")},
        "completed": bool(figures.get("completed", False)), "reason": str(figures.get("reason", "")),
        "command": f"sitl sweep {shlex.quote(spec_path)} --run {run.index}",
    }


def fly_row(run: SweepRun, trajectory, params: VehicleParams, settle_s: float, spec_path: str,
            designs: dict | None = None) -> dict:
    """``row`` of ``fly``; a run that raises is a failed row with the exception as its reason."""
    try:
        figures = fly(run, trajectory, params, settle_s, designs)
    except Exception as exc:  # noqa: BLE001 - a run that raises is a failed row, never an aborted sweep
        figures = {"completed": False, "reason": f"{type(exc).__name__}: {exc}"}
    return row(run, figures, spec_path)


def fly_chunk(runs: list[SweepRun], trajectory, params: VehicleParams, settle_s: float, spec_path: str) -> list[dict]:
    """The rows of ``runs`` (one task: runs of one flight, mostly of one design), each design made once."""
    designs: dict = {}
    return [fly_row(run, trajectory, params, settle_s, spec_path, designs) for run in runs]


CHUNK_RUNS = 4
"""at most this many runs per task (about a second of work): a task designs its controller once, a crash loses at most
the tasks in flight, and the last tasks, small, leave no worker idle long"""


def chunks(runs: list[SweepRun], workers: int) -> list[list[SweepRun]]:
    """``runs`` as tasks: grouped by design (``design_key``, in index order within a group), each group cut into
    pieces of at most ``CHUNK_RUNS``, fewer when that leaves each worker under four tasks (the last ones balance)."""
    size = max(1, min(CHUNK_RUNS, math.ceil(len(runs) / (4 * max(workers, 1)))))
    groups: dict[tuple, list[SweepRun]] = {}
    for run in runs:
        groups.setdefault(design_key(run), []).append(run)
    return [group[i:i + size] for group in groups.values() for i in range(0, len(group), size)]


class WorkerLost(RuntimeError):
    """A worker process or the cluster failed (killed, out of memory, the scheduler gone): the runs done are kept."""


# --- where the runs go ------------------------------------------------------------------------------------------
def _serial(tasks: list[tuple]) -> Iterator[list[dict]]:
    for task in tasks:
        yield fly_chunk(*task)


def _pool(tasks: list[tuple], jobs: int) -> Iterator[list[dict]]:
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = [pool.submit(fly_chunk, *task) for task in tasks]
        try:
            for future in as_completed(futures):
                try:
                    chunk_rows = future.result()
                except BrokenProcessPool as exc:
                    raise WorkerLost(str(exc)) from exc
                yield chunk_rows
        finally:  # an interrupted sweep: what has not started never will
            for future in futures:
                future.cancel()


def _dask(tasks: list[tuple], client) -> Iterator[list[dict]]:
    from distributed import as_completed as dask_completed

    trajectories = {id(t[1]): t[1] for t in tasks}
    scattered = {key: client.scatter(traj, broadcast=True) for key, traj in trajectories.items()}
    futures = [client.submit(fly_chunk, runs, scattered[id(traj)], params, settle, path, pure=False)
               for runs, traj, params, settle, path in tasks]
    try:
        for future in dask_completed(futures):
            try:
                chunk_rows = future.result()
            except Exception as exc:  # fly_chunk turns a run's errors into rows: this one is the cluster's
                raise WorkerLost(f"{type(exc).__name__}: {exc}") from exc
            yield chunk_rows
    finally:
        client.cancel(futures)


def _dask_client(address: str):
    try:
        from distributed import Client
    except ImportError as exc:
        raise SpecError("--dask needs the distributed package: pip install -e '.[cluster]'") from exc
    try:
        return Client(address, timeout=30)
    except (OSError, TimeoutError, ValueError) as exc:
        raise SpecError(f"--dask {address}: cannot reach the scheduler: {exc}") from exc


# --- the journal --------------------------------------------------------------------------------------------------
class Journal:
    """``runs.jsonl`` in the output directory: one row per line, appended and synced to disk as each run ends."""

    def __init__(self, path: Path):
        self.path = path

    def read(self) -> tuple[dict[int, dict], int]:
        """The rows by index, and how many bytes of a last line cut short (a crash mid-write) were dropped."""
        if not self.path.exists():
            return {}, 0
        data = self.path.read_bytes()
        whole = data[:data.rfind(b"\n") + 1]
        rows = {}
        for n, line in enumerate(whole.decode("utf-8", errors="replace").splitlines(), start=1):
            if line.strip():
                try:
                    r = json.loads(line)
                    rows[int(r["index"])] = r
                except (ValueError, KeyError, TypeError) as exc:
                    raise SpecError(f"{self.path}, line {n}: not a row of this sweep ({exc}); the journal was changed "
                                    "by hand: move it away to start again") from exc
        if len(whole) < len(data):
            with self.path.open("r+b") as f:  # the next row must start on a line of its own
                f.truncate(len(whole))
        return rows, len(data) - len(whole)

    def append(self, r: dict) -> None:
        with self.path.open("a", encoding="utf-8") as f:
            f.write(json.dumps(r) + "\n")
            f.flush()
            os.fsync(f.fileno())


def _sha256(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _inputs(spec: SweepSpec) -> dict[str, str]:
    """SHA-256 of each waypoint file the spec flies, by its name in the spec: a resumed sweep must fly the same."""
    return {f.waypoints: hashlib.sha256(Path(f.path).read_bytes()).hexdigest() for f in spec.flights
            if f.path != f.waypoints or Path(f.path).is_file()}


# --- the sweep ----------------------------------------------------------------------------------------------------
def sweep(spec: SweepSpec, out: Path, *, jobs: int = 1, dask: str | None = None, resume: bool = False,
          progress: Callable[..., None] | None = None, params: VehicleParams | None = None,
          log: Callable[[str], None] = lambda line: None, prepare: Callable[[], None] = lambda: None) -> list[dict]:
    """Fly every run of ``spec`` not yet in ``out``'s journal and write the outputs; the rows, in index order.

    ``jobs`` worker processes (1: in this process) or the dask scheduler at ``dask``; ``prepare`` runs once the
    spec's flights are planned, before any run (the command line loads the compiled kernels there, which forked
    workers then inherit). Raises SpecError for a spec that cannot be flown or an output directory that holds
    another sweep (nothing is written then)."""
    params = params if params is not None else VehicleParams()
    journal = Journal(out / JOURNAL)
    if out.exists() and not out.is_dir():
        raise SpecError(f"--out {out} is a file, not a directory")
    if journal.path.exists() and not resume:
        raise SpecError(f"{out} already holds a sweep ({journal.path.name}): --resume goes on with it, or choose "
                        "another --out")
    if resume and (out / SPEC_COPY).exists() and (out / SPEC_COPY).read_text(encoding="utf-8") != spec.text:
        raise SpecError(f"{spec.path} is not the spec {out} was started with ({out / SPEC_COPY}): a resumed sweep "
                        "must fly the same runs; choose another --out for a new spec")
    if journal.path.exists() and not (out / SPEC_COPY).exists():
        raise SpecError(f"{out} holds a journal but not the spec it was started with ({SPEC_COPY}): cannot tell "
                        "whether its rows are this spec's; choose another --out")
    runs = spec.runs()
    inputs = _inputs(spec)
    meta = _read_meta(out / META)
    if resume and meta.get("inputs", inputs) != inputs:
        changed = sorted(k for k in inputs if meta["inputs"].get(k) != inputs[k])
        raise SpecError(f"{', '.join(changed) or 'an input'} changed since {out} was started: its rows were flown "
                        "on other waypoints; choose another --out")
    done, dropped = journal.read()
    if dropped:
        log(f"dropped the last {dropped} bytes of {journal.path}: a row cut short when the sweep stopped")
    done = {i: r for i, r in done.items() if 0 <= i < len(runs)}
    plans = plan_flights(spec, params)
    prepare()
    out.mkdir(parents=True, exist_ok=True)
    write_atomically(out / SPEC_COPY, spec.text.encode("utf-8"))
    todo = [run for run in runs if run.index not in done]
    log(f"{len(runs)} runs, {len(done)} already done, {len(todo)} to fly "
        f"{'on ' + dask if dask else f'on {jobs} worker(s)'}")
    with contextlib.ExitStack() as stack:
        client = stack.enter_context(_dask_client(dask)) if dask else None
        workers = sum(client.nthreads().values()) if client is not None else jobs
        tasks = [(chunk, plans[chunk[0].flight], params, spec.settle_s, spec.path) for chunk in chunks(todo, workers)]
        if client is not None:
            results = _dask(tasks, client)
        elif jobs > 1 and len(tasks) > 1:
            results = _pool(tasks, min(jobs, len(tasks)))
        else:
            results = _serial(tasks)
        t0 = time.monotonic()
        failed = sum(not r["completed"] for r in done.values())
        already = len(done)
        try:
            with contextlib.closing(results):
                for chunk_rows in results:
                    for r in chunk_rows:
                        journal.append(r)
                        done[r["index"]] = r
                        failed += not r["completed"]
                    if progress:
                        progress(len(done), len(runs), time.monotonic() - t0, failed, already=already)
        finally:
            meta = {"spec_sha256": _sha256(spec.text), "inputs": inputs, "runs": len(runs), "done": len(done),
                    "wall_s": meta.get("wall_s", 0.0) + time.monotonic() - t0}
            write_atomically(out / META, json.dumps(meta, indent=2).encode("utf-8"))
    rows = [done[i] for i in sorted(done)]
    write_outputs(out, spec, rows, meta["wall_s"])
    return rows


def _read_meta(path: Path) -> dict:
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return {}


def write_outputs(out: Path, spec: SweepSpec, rows: list[dict], wall_s: float) -> None:
    """``runs.parquet``, ``summary.csv`` and the report, from the rows."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from sitl.sweep_report import write_report, write_summary_csv

    buf = io.BytesIO()
    pq.write_table(pa.Table.from_pylist(rows), buf)
    write_atomically(out / "runs.parquet", buf.getvalue())
    write_summary_csv(out / "summary.csv", rows)
    write_report(out, rows, title=f"Sweep {Path(spec.path).name}", map_axes=spec.failure_map, swept=spec.swept,
                 wall_s=wall_s, spec_text=spec.text)


def read_rows(path: str | Path) -> list[dict]:
    """The rows of a ``runs.parquet``, in index order."""
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pylist()


def example_spec() -> str:
    """The commented example spec that ``sitl sweep --example`` prints."""
    return resources.files("sitl").joinpath("data/example_sweep.toml").read_text(encoding="utf-8")


# --- the command line -----------------------------------------------------------------------------------------------
def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("spec", nargs="?", metavar="SPEC.toml", help="the sweep's spec (sitl sweep --example prints one)")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--jobs", type=int, default=os.cpu_count() or 1, metavar="N",
                       help="worker processes on this machine (default: every core)")
    where.add_argument("--dask", metavar="ADDRESS", help="a dask.distributed scheduler, e.g. tcp://10.0.0.5:8786")
    p.add_argument("--out", metavar="DIR", help="output directory (default: sweep_<spec name> beside you)")
    p.add_argument("--resume", action="store_true", help="go on with the sweep in --out: fly only the runs it lacks")
    p.add_argument("--run", type=int, metavar="INDEX", help="fly the run INDEX alone, in this process, and print "
                   "its row as JSON (nothing is written)")
    p.add_argument("--example", action="store_true", help="print a commented example spec and exit")


def run_command(args: argparse.Namespace) -> int:
    prog = "sitl sweep"

    def fail(message: str) -> int:
        print(f"{prog}: {message}", file=sys.stderr)
        return EXIT_BAD_INPUT

    if args.example:
        sys.stdout.write(example_spec())
        return 0
    if args.spec is None:
        return fail("name a spec file (sitl sweep --example > sweep.toml writes one to start from)")
    if args.jobs < 1:
        return fail("--jobs must be at least 1")
    out = Path(args.out) if args.out else Path(f"sweep_{Path(args.spec).stem}")
    try:
        spec = load_spec(args.spec)
        if args.run is not None:
            return _run_one(spec, args.run)
        t0 = time.monotonic()
        rows = sweep(spec, out, jobs=args.jobs, dask=args.dask, resume=args.resume,
                     progress=ProgressLine(prog, "runs").show, prepare=lambda: _prepare_kernels(prog),
                     log=lambda line: print(f"{prog}: {line}", file=sys.stderr, flush=True))
    except SpecError as exc:
        return fail(str(exc))
    except KeyboardInterrupt:
        print(f"\n{prog}: interrupted; the finished runs are in {out / JOURNAL}: "
              f"sitl sweep {args.spec} --out {out} --resume goes on", file=sys.stderr)
        return 130
    except WorkerLost as exc:  # a worker killed (out of memory, a signal) or the cluster gone: the runs done are kept
        print(f"{prog}: a worker failed ({exc}); the finished runs are in {out / JOURNAL}: "
              f"sitl sweep {args.spec} --out {out} --resume goes on", file=sys.stderr)
        return 1
    except OSError as exc:
        return fail(str(exc))
    _print_summary(rows, out, time.monotonic() - t0)
    return 0


def _prepare_kernels(prog: str) -> None:
    """Compile or load the kernels once here (the plant's, the vehicle's and the compiled flight's, which inlines
    both): forked workers inherit them, and a cold cache is filled once, with a line that says so."""
    from flightstack.control.registry import prepare_kernels as vehicle_kernels
    from flightstack.process import load_kernels
    from sitl import compiled_loop
    from sitl.cli import prepare_kernels as plant_kernels

    plant_kernels(prog)
    vehicle_kernels(prog)
    load_kernels(prog, "the compiled flight's kernels", compiled_loop.kernels_cached(), compiled_loop.warm_up)


def _run_one(spec: SweepSpec, index: int) -> int:
    runs = spec.runs()
    if not 0 <= index < len(runs):
        print(f"sitl sweep: --run {index}: the spec has runs 0..{len(runs) - 1}", file=sys.stderr)
        return EXIT_BAD_INPUT
    run = runs[index]
    plans = plan_flights(spec, VehicleParams())
    _prepare_kernels("sitl sweep")
    print(json.dumps(fly_row(run, plans[run.flight], VehicleParams(), spec.settle_s, spec.path), indent=2))
    return 0


def _print_summary(rows: list[dict], out: Path, wall_s: float) -> None:
    from sitl.sweep_report import summary_rows

    flown = sum(r["flown_s"] for r in rows if math.isfinite(r["flown_s"]))
    print(f"{len(rows)} runs, {sum(not r['completed'] for r in rows)} failed; this session {wall_s:.0f} s")
    print(f"  {'controller':<13} {'condition':<34} {'runs':>5} {'failed':>7} {'RMSE p50':>10} {'p90':>9} {'p99':>9}")
    for s in summary_rows(rows):
        mm = [f"{s[k] * 1000:.1f}" if math.isfinite(s[k]) else "-" for k in ("rmse_p50_m", "rmse_p90_m", "rmse_p99_m")]
        print(f"  {s['controller']:<13} {s['condition'][:34]:<34} {s['runs']:>5} {s['failure_rate']:>7.1%} "
              f"{mm[0]:>8} mm {mm[1]:>6} mm {mm[2]:>6} mm")
    print(f"simulated {flown:.0f} s in all; wrote {out / 'runs.parquet'}, {out / 'summary.csv'} and "
          f"{out / 'report.html'}")
