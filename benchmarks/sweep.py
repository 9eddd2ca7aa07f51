"""Monte Carlo throughput: ``python -m benchmarks.sweep [--runs 200]``.

One sweep of the spiral at 4 m/s (the four controllers, the mass, wind and gusts drawn, default sensor noise) flown
three ways in the same run: one worker (in this process), a process pool over every core (``sitl sweep``'s
default) and a 2-worker dask ``LocalCluster`` on loopback (``--dask``). Each row: the sweep's wall time (from the
first run submitted to the outputs written: Parquet, CSV and the report), the simulated seconds of all runs per
wall second, the speed-up over one worker and the cost of Dask over the pool. The cluster is started, and its
workers have loaded the compiled kernels, before its clock starts: its start-up is a row of its own. The rows of
the three must be equal (wall times apart), which the table says.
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
    args = p.parse_args(argv)
    from distributed import Client, LocalCluster

    from sitl.sweep_spec import parse_spec

    seeds = max(1, args.runs // 4)
    with tempfile.TemporaryDirectory() as tmp:
        spec_path = Path(tmp) / "spiral_sweep.toml"
        spec_path.write_text(SPEC.format(seeds=seeds))
        spec = parse_spec(spec_path.read_text(), str(spec_path))
        _warm_worker()
        cores = os.cpu_count() or 1
        print(f"{spec.count()} runs of the spiral at 4 m/s on {cores} cores (load {os.getloadavg()[0]:.2f})",
              flush=True)
        results = {}
        one_s, one = _timed(spec, Path(tmp) / "one", jobs=1)
        results["1 worker"] = one_s
        print(f"  1 worker done in {one_s:.0f} s", flush=True)
        pool_s, pool = _timed(spec, Path(tmp) / "pool", jobs=cores)
        results[f"process pool, {cores} workers"] = pool_s
        print(f"  pool done in {pool_s:.0f} s", flush=True)
        t0 = time.perf_counter()
        with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, host="127.0.0.1",
                          dashboard_address=None) as cluster, Client(cluster) as client:
            client.run(_warm_worker)
            start_s = time.perf_counter() - t0
            dask_s, dask = _timed(spec, Path(tmp) / "dask", dask=cluster.scheduler_address)
        results["dask LocalCluster, 2 workers"] = dask_s
    flown = sum(r["flown_s"] for r in one)
    run_wall = statistics.median(r["wall_s"] for r in one)
    failed = sum(not r["completed"] for r in one)
    print(f"\n{len(one)} runs ({failed} failed), {flown:.0f} s simulated in all; one run's median wall time "
          f"{run_wall:.2f} s in one worker")
    print(f"  {'where':<32} {'wall [s]':>9} {'sim s / wall s':>15} {'vs 1 worker':>12}")
    for name, wall in results.items():
        print(f"  {name:<32} {wall:>9.1f} {flown / wall:>15.1f} {one_s / wall:>11.2f}x")
    print(f"  dask over the pool: {100 * (dask_s / pool_s - 1):+.1f} % wall time; the cluster's start-up and "
          f"kernel load: {start_s:.1f} s (not in its row)")
    print(f"  rows equal: pool {'yes' if _same(one, pool) else 'NO'}, dask {'yes' if _same(one, dask) else 'NO'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
