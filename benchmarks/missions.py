"""Mission upload and download times over loopback UDP: 10, 100, 500 and 1000 items, clean and impaired.

    python -m benchmarks.missions [--json] [--seeds N] [--jobs N] [--full]

The vehicle end is the vehicle's MissionServer in a UDP loop ticking every 2 ms (as the
vehicle's loop would hand it messages), the ground end the ground station's MissionClient,
both with the spec's timeouts and retries (the protocol's defaults: 1.5 s, 0.25 s for an
item, 5 retries). The mission is the lawnmower survey of ``tests/ground_station/
test_large_mission.py`` (rows of 10 waypoints). Each run uploads it, then downloads it; the
upload is checked (the vehicle holds exactly the items sent), and so is the download (the
items sent, ``current`` set on the vehicle's current item only). The structural checks run,
the planner does not (planning is the vehicle's, measured in ``benchmarks.planning``).

Clean: a direct connection. Impaired: a loopback proxy between the two drops 20 %,
duplicates 10 % and holds back (reorders) 10 % of the datagrams each way, seeded; every
loss costs a timeout, so the time is mostly timeouts. Each cell runs ``--seeds`` times
(seeds 1..N; the clean runs are repeats) and reports the median and the worst of the
transfers that completed, and how many failed (a MissionError, e.g. every retry lost):
a failure is a result, not an error of the benchmark. The clean runs go one at a time;
the impaired ones, which mostly wait for timeouts, run ``--jobs`` at a time in separate
processes. The 1000-item impaired cell takes minutes per run, so it runs only with
``--full`` (the table says so).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import replace

from flightstack.mission.protocol import ITEM_TIMEOUT_S, RETRIES, TIMEOUT_S, MissionServer
from ground_station.mission_client import MissionClient, MissionError, mavlink2_connection
from tests.ground_station.loopback import LossyProxy, VehicleLoop
from tests.ground_station.test_large_mission import survey

SIZES = (10, 100, 500, 1000)
IMPAIRMENT = {"loss": 0.2, "duplicate": 0.1, "reorder": 0.1}
"""the LossyProxy rates of an impaired link, each way"""
SLOW = (1000, True)
"""(items, impaired): the cell run only with --full"""
COLUMNS = ("upload", "download")


def mission(n: int):
    """``n`` items (a multiple of 10): a lawnmower survey in rows of 10."""
    return survey(n // 10, 10)


def transfer(fn) -> dict:
    """Time ``fn()``: {"s": seconds, "value": its result}, or {"s": seconds to the failure, "error": why}."""
    t0 = time.perf_counter()
    try:
        value = fn()
    except MissionError as exc:
        return {"s": time.perf_counter() - t0, "error": f"{exc.result.name}: {exc}"}
    return {"s": time.perf_counter() - t0, "value": value}


def run(n: int, impaired: bool, seed: int) -> dict:
    """Upload then download an ``n``-item survey, checked: {"upload": {...}, "download": {...}} of ``transfer``
    (the download is skipped when the upload failed). AssertionError when a completed transfer is wrong."""
    items = mission(n)
    server = MissionServer(1, 1)
    with VehicleLoop(server) as vehicle, contextlib.ExitStack() as stack:
        port = vehicle.port
        if impaired:
            proxy = stack.enter_context(LossyProxy(vehicle.port, seed=seed, **IMPAIRMENT))
            port = proxy.port
        conn = mavlink2_connection(f"udpout:127.0.0.1:{port}", source_system=255)
        stack.callback(conn.close)
        client = MissionClient(conn, 1, 1)
        result = {"upload": transfer(lambda: client.upload(items))}
        if "error" in result["upload"]:
            return result
        with vehicle.lock:
            held, current = server.mission, server.current_seq
        if held != tuple(items):
            raise AssertionError(f"{n} items, seed {seed}: the vehicle holds another mission after the upload")
        result["download"] = transfer(client.download)
    expected = [replace(it, current=int(it.seq == current)) for it in items]
    if "value" in result["download"] and result["download"].pop("value") != expected:
        raise AssertionError(f"{n} items, seed {seed}: the download differs from the items uploaded")
    result["upload"].pop("value")
    if vehicle.error is not None:
        raise AssertionError(f"the vehicle loop failed: {vehicle.error!r}")
    return result


def summary(runs: list[dict]) -> dict:
    """Per column: median and worst [s] of the completed transfers, the failures (seed, error, seconds)."""
    out = {}
    for column in COLUMNS:
        done = [r[column]["s"] for r in runs if column in r and "error" not in r[column]]
        out[column] = {
            "completed": len(done),
            "median_s": statistics.median(done) if done else None,
            "worst_s": max(done) if done else None,
            "failed": [{"seed": r["seed"], "error": r[column]["error"], "after_s": r[column]["s"]}
                       for r in runs if column in r and "error" in r[column]],
            "skipped": sum(column not in r for r in runs),
        }
    return out


def describe(n: int, impaired: bool, seed: int, result: dict) -> str:
    parts = [f"{c} " + (f"FAILED after {r['s']:.1f} s" if "error" in r else f"{r['s']:.3f} s")
             for c, r in result.items()]
    return f"{n} items, {'impaired' if impaired else 'clean'}, seed {seed}: " + ", ".join(parts)


def measure(seeds: int, jobs: int, full: bool) -> list[dict]:
    """Every cell: {"items", "impaired", "runs": [...], "summary"} (a cell not run has "not_run": why)."""
    cells = [(n, impaired) for impaired in (False, True) for n in SIZES]
    todo = [(n, imp, seed) for n, imp in cells if full or (n, imp) != SLOW for seed in range(1, seeds + 1)]
    runs: dict[tuple[int, bool], list[dict]] = {cell: [] for cell in cells}

    def record(i, key, result):
        runs[key[:2]].append({"seed": key[2], **result})
        print(f"[{i}/{len(todo)}] {describe(*key, result)}", file=sys.stderr, flush=True)

    clean = [key for key in todo if not key[1]]
    for i, key in enumerate(clean, start=1):  # one at a time: these are the latency-bound figures
        record(i, key, run(*key))
    print(f"impaired runs: {len(todo) - len(clean)}, {jobs} at a time (minutes)...", file=sys.stderr, flush=True)
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = {pool.submit(run, *key): key for key in todo if key[1]}
        for i, future in enumerate(as_completed(futures), start=len(clean) + 1):
            record(i, futures[future], future.result())
    out = []
    for n, impaired in cells:
        cell = {"items": n, "impaired": impaired, "runs": sorted(runs[n, impaired], key=lambda r: r["seed"])}
        if cell["runs"]:
            cell["summary"] = summary(cell["runs"])
        else:
            cell["not_run"] = "takes minutes per run; --full runs it"
        out.append(cell)
    return out


def _s(value: float | None) -> str:
    return "-" if value is None else f"{value:.3f}"


def print_table(cells: list[dict], seeds: int, jobs: int) -> None:
    rates = ", ".join(f"{round(v * 100)} % {k}" for k, v in IMPAIRMENT.items())
    print(f"Mission upload and download over loopback UDP: timeouts {TIMEOUT_S:g} s, items {ITEM_TIMEOUT_S:g} s, "
          f"{RETRIES} retries (the spec's); {seeds} runs per cell")
    print(f"impaired: {rates} of the datagrams each way (seeded; {jobs} impaired runs at a time)")
    head = (f"{'items':>5}  {'link':<8}  {'upload median':>13} {'worst':>8} {'failed':>6}   "
            f"{'download median':>15} {'worst':>8} {'failed':>6}")
    print(head)
    print("-" * len(head))
    failures = []
    for cell in cells:
        link = "impaired" if cell["impaired"] else "clean"
        if "not_run" in cell:
            print(f"{cell['items']:>5}  {link:<8}  not run: {cell['not_run']}")
            continue
        s = cell["summary"]
        up, down = s["upload"], s["download"]
        down_failed = f"{len(down['failed'])}/{down['completed'] + len(down['failed'])}"
        print(f"{cell['items']:>5}  {link:<8}  {_s(up['median_s']):>11} s {_s(up['worst_s']):>6} s "
              f"{len(up['failed']):>2}/{len(cell['runs']):<3}   {_s(down['median_s']):>13} s "
              f"{_s(down['worst_s']):>6} s {down_failed:>6}")
        failures += [(cell["items"], link, column, f) for column in COLUMNS for f in s[column]["failed"]]
    for items, link, column, f in failures:
        print(f"  failed: {items} items, {link}, seed {f['seed']}, {column} after {f['after_s']:.1f} s: {f['error']}")
    print("(median and worst of the transfers that completed; a download runs only after its upload completed)")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.missions", description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=3, metavar="N", help="runs per cell (default 3)")
    parser.add_argument("--jobs", type=int, default=3, metavar="N", help="impaired runs at a time (default 3)")
    parser.add_argument("--full", action="store_true", help="also 1000 items impaired (several minutes more)")
    parser.add_argument("--json", action="store_true", help="one JSON list of the cells instead of the table")
    args = parser.parse_args(argv)
    cells = measure(args.seeds, args.jobs, args.full)
    if args.json:
        print(json.dumps(cells, indent=2))
    else:
        print_table(cells, args.seeds, args.jobs)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
