"""Monte Carlo throughput: ``python -m benchmarks.sweep [--runs 200]``.

One sweep of the spiral at 4 m/s (the four controllers, the mass, wind and gusts drawn, default sensor noise) flown
three ways in the same run, alternated ``--repeat`` times (this 2-core machine's timings vary by 10 % from one
sweep to the next): one worker (in this process), a process pool over every core (``sitl sweep``'s default) and a
2-worker dask ``LocalCluster`` on loopback (``--dask``). Each row: the sweep's wall time, median and range (from
the spec checked to the outputs written: Parquet, CSV and the report), the simulated seconds of all runs per wall
second, the speed-up over one worker and the cost of Dask over the pool. The cluster is started, and its workers
have loaded the compiled kernels, before any clock starts: its start-up is said apart. The rows of the three must
be equal (wall times apart), which the table says.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import tempfile
import time
from pathlib import Path

SPEC = """\
seed = 2026
seeds = {seeds}

[flights]
controllers = ["successive", "lqg", "feedback_lin", "geometric"]
waypoints = ["spiral"]
speeds_m_s = [4.0]
settle_s = 3.0

[parameters]
mass_scale = {{ uniform = [0.9, 1.3] }}
wind_mean_n = {{ uniform = [0.0, 0.5] }}
wind_direction_deg = {{ uniform = [0.0, 360.0] }}
gust_std_n = 0.05

[report]
failure_map = ["mass_scale", "wind_mean_n"]
"""


def _warm_worker() -> None:
    from flightstack.control.registry import warm_up as vehicle
    from sitl.physics import warm_up as plant

    plant()
    vehicle()


def _timed(spec, out: Path, **where) -> tuple[float, list[dict]]:
    from sitl.sweep import sweep

    t0 = time.perf_counter()
    rows = sweep(spec, out, **where)
    return time.perf_counter() - t0, rows


def _same(a: list[dict], b: list[dict]) -> bool:
    def strip(rows):
        return [json.dumps({k: v for k, v in r.items() if k != "wall_s"}, sort_keys=True) for r in rows]
    return strip(a) == strip(b)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.sweep", description=__doc__.splitlines()[0])
    p.add_argument("--runs", type=int, default=200, help="runs in the sweep, a multiple of 4 (default 200)")
    p.add_argument("--repeat", type=int, default=3, help="sweeps of each kind, alternated (default 3): the table "
                   "gives the median wall time and the range")
    args = p.parse_args(argv)
    from distributed import Client, LocalCluster

    from sitl.sweep_spec import parse_spec

    seeds = max(1, args.runs // 4)
    cores = os.cpu_count() or 1
    kinds = ("1 worker", f"process pool, {cores} workers", "dask LocalCluster, 2 workers")
    walls: dict[str, list[float]] = {kind: [] for kind in kinds}
    rows: dict[str, list[dict]] = {}
    with tempfile.TemporaryDirectory() as tmp:
        spec_path = Path(tmp) / "spiral_sweep.toml"
        spec_path.write_text(SPEC.format(seeds=seeds))
        spec = parse_spec(spec_path.read_text(), str(spec_path))
        _warm_worker()
        print(f"{spec.count()} runs of the spiral at 4 m/s on {cores} cores, {args.repeat} times each kind "
              f"(load {os.getloadavg()[0]:.2f})", flush=True)
        t0 = time.perf_counter()
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                          dashboard_address=None) as cluster, Client(cluster) as client:
            client.run(_warm_worker)
            start_s = time.perf_counter() - t0
            where = {kinds[0]: {"jobs": 1}, kinds[1]: {"jobs": cores}, kinds[2]: {"dask": cluster.scheduler_address}}
            for i in range(args.repeat):
                for kind in kinds:
                    wall, rows[kind] = _timed(spec, Path(tmp) / f"{i}_{kinds.index(kind)}", **where[kind])
                    walls[kind].append(wall)
                    print(f"  {kind}: {wall:.1f} s", flush=True)
    one = rows[kinds[0]]
    flown = sum(r["flown_s"] for r in one)
    failed = sum(not r["completed"] for r in one)
    med = {kind: statistics.median(w) for kind, w in walls.items()}
    print(f"\n{len(one)} runs ({failed} failed), {flown:.0f} s simulated in all; one run's median wall time "
          f"{statistics.median(r['wall_s'] for r in one):.2f} s in one worker; load {os.getloadavg()[0]:.2f} at the end")
    print(f"  {'where':<32} {'wall [s], median (range)':>26} {'sim s / wall s':>15} {'vs 1 worker':>12}")
    for kind in kinds:
        spread = f"{med[kind]:.1f} ({min(walls[kind]):.1f}-{max(walls[kind]):.1f})"
        print(f"  {kind:<32} {spread:>26} {flown / med[kind]:>15.1f} {med[kinds[0]] / med[kind]:>11.2f}x")
    print(f"  dask over the pool: {100 * (med[kinds[2]] / med[kinds[1]] - 1):+.1f} % wall time (medians); the "
          f"cluster's start-up and kernel load: {start_s:.1f} s (not in its rows)")
    print(f"  rows equal: pool {'yes' if _same(one, rows[kinds[1]]) else 'NO'}, "
          f"dask {'yes' if _same(one, rows[kinds[2]]) else 'NO'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
