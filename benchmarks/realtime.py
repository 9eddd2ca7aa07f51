"""Real-time timing of the two processes: ``sitl timing`` for 60 s at 250 Hz and at 500 Hz.

    python -m benchmarks.realtime [--duration 60] [--json]

Prints, per rate, the period error p50 / p99 / max and the overruns of the sitl and of the
vehicle, the answer latency and the missed answers, and beside them the machine's floor: a
lone scheduler doing nothing at the same rate, and how often a spinning process lost the
CPU (on a virtual machine the host takes it away; no loop can be better than that). It
takes about three minutes for the default 60 s runs; run it on an otherwise idle machine,
since every other process competes for the two processes' cores.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from flightstack.scheduler import DeadlineScheduler
from sitl.timing import measure


def platform_floor(rate_hz: float, duration_s: float = 10.0) -> dict:
    """The machine's own floor: a lone scheduler doing nothing, and the longest time a spinning process lost
    the CPU (a VM's host can take it away); the stack's figures cannot be better than these."""
    sched = DeadlineScheduler(rate_hz)
    for _ in range(round(duration_s * rate_hz)):
        sched.wait()
    err = np.array(sched.stats.period_error_us)
    t0 = last = time.monotonic()
    lost = []
    while last - t0 < duration_s / 2:
        now = time.monotonic()
        if now - last > 1e-3:
            lost.append(now - last)
        last = now
    return {"idle_period_error_us": {"p50": float(np.percentile(err, 50)), "p99": float(np.percentile(err, 99)),
                                     "max": float(err.max())},
            "idle_overruns": sched.stats.overruns, "spin_gaps_over_1ms": len(lost),
            "spin_gap_max_ms": float(max(lost, default=0.0) * 1e3),
            "spin_lost_fraction": float(sum(lost) / (duration_s / 2))}


def realtime_rows(duration_s: float) -> dict[str, dict]:
    rows = {}
    for rate in (250.0, 500.0):
        s = measure("spiral", "successive", rate, duration_s).summary()
        rows[f"{rate:g} Hz"] = {key: s[key] for key in (
            "sitl_period_error_us", "sitl_overruns", "vehicle_period_error_us", "vehicle_overruns", "latency_us",
            "missed_answers", "ticks", "tracking_rmse_m", "stages_us")}
        rows[f"{rate:g} Hz"]["platform"] = platform_floor(rate)
    return rows


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.realtime", description=__doc__.split("\n")[0])
    parser.add_argument("--duration", type=float, default=60.0, metavar="S")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    rows = realtime_rows(args.duration)
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(f"Real time, spiral with successive, {args.duration:g} s per rate (period error and latency in us)")
    print(f"  {'':<10}{'who':<9}{'p50':>8}{'p99':>8}{'max':>9}{'overruns':>10}")
    for rate, r in rows.items():
        for who in ("sitl", "vehicle"):
            e = r[f"{who}_period_error_us"]
            print(f"  {rate:<10}{who:<9}{e['p50']:8.0f}{e['p99']:8.0f}{e['max']:9.0f}{r[f'{who}_overruns']:10d}")
        lat = r["latency_us"]
        print(f"  {rate:<10}{'latency':<9}{lat['p50']:8.0f}{lat['p99']:8.0f}{lat['max']:9.0f}   missed "
              f"{r['missed_answers']} of {r['ticks']}; tracking RMSE {r['tracking_rmse_m'] * 1000:.1f} mm")
        f = r["platform"]
        e = f["idle_period_error_us"]
        print(f"  {rate:<10}{'idle':<9}{e['p50']:8.0f}{e['p99']:8.0f}{e['max']:9.0f}{f['idle_overruns']:10d}   "
              f"(a lone scheduler doing nothing: the machine's floor; a spinning process lost the CPU "
              f"{f['spin_gaps_over_1ms']} times for over 1 ms, at most {f['spin_gap_max_ms']:.1f} ms, "
              f"{f['spin_lost_fraction'] * 100:.1f} % of the time)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
