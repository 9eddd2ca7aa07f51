"""Real-time timing of the two processes: ``sitl timing`` for 60 s at 250 Hz and at 500 Hz, each with the vehicle
answering each sample as it arrives and on its own clock.

    python -m benchmarks.realtime [--duration 60] [--json]

Prints, per rate, the period error p50 / p99 / max and the overruns of the sitl and of the
vehicle, the share of each run they spent spinning before their deadlines and the margin they
measured (``flightstack/scheduler.py``), the answer latency and the missed answers, and beside
them the machine's floor: a
lone scheduler doing nothing at the same rate, and how often a spinning process lost the
CPU (on a virtual machine the host takes it away; no loop can be better than that). It
takes about five minutes for the default 60 s runs; run it on an otherwise idle machine,
since every other process competes for the two processes' cores.
"""

from __future__ import annotations

import argparse
import json
import time

from flightstack.scheduler import DeadlineScheduler
from sitl.timing import measure


def platform_floor(rate_hz: float, duration_s: float = 10.0) -> dict:
    """The machine's own floor: a lone scheduler doing nothing, and the longest time a spinning process lost
    the CPU (a VM's host can take it away); the stack's figures cannot be better than these."""
    sched = DeadlineScheduler(rate_hz)
    for _ in range(round(duration_s * rate_hz)):
        sched.wait()
    t0 = last = time.monotonic()
    lost = []
    while last - t0 < duration_s / 2:
        now = time.monotonic()
        if now - last > 1e-3:
            lost.append(now - last)
        last = now
    return {"idle_period_error_us": sched.stats.period_error_us.summary(),
            "idle_overruns": sched.stats.overruns, "spin_gaps_over_1ms": len(lost),
            "spin_gap_max_ms": float(max(lost, default=0.0) * 1e3),
            "spin_lost_fraction": float(sum(lost) / (duration_s / 2))}


CLOCKS = ("sensors", "own")
"""the vehicle answering each sample as it arrives (the default), and on its own clock (the earlier default)"""


def realtime_rows(duration_s: float) -> dict[str, dict]:
    rows = {}
    for rate in (250.0, 500.0):
        floor = platform_floor(rate)
        for clock in CLOCKS:
            s = measure("spiral", "successive", rate, duration_s, vehicle_clock=clock).summary()
            row = rows[f"{rate:g} Hz, {clock}"] = {key: s[key] for key in (
                "sitl_period_error_us", "sitl_overruns", "vehicle_period_error_us", "vehicle_overruns", "latency_us",
                "sitl_spin_fraction", "sitl_spin_margin_us", "vehicle_spin_fraction", "vehicle_spin_margin_us",
                "missed_answers", "ticks", "tracking_rmse_m", "stages_us")}
            row["platform"] = floor
    return rows


def _cells(e: dict) -> str:
    return "".join(f"{e[k]:9.0f}" if e[k] is not None else f"{'-':>9}" for k in ("p50", "p99", "max"))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.realtime", description=__doc__.split("\n")[0])
    parser.add_argument("--duration", type=float, default=60.0, metavar="S")
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    rows = realtime_rows(args.duration)
    if args.json:
        print(json.dumps(rows, indent=2))
        return 0
    print(f"Real time, spiral with successive, {args.duration:g} s per row (period error and latency in us); "
          "vehicle clock: sensors = it answers each sample as it arrives, own = it ticks on its own clock")
    print(f"  {'rate, vehicle clock':<20}{'who':<9}{'p50':>9}{'p99':>9}{'max':>9}{'overruns':>10}{'spinning':>10}"
          f"{'margin':>8}")
    for name, r in rows.items():
        for who in ("sitl", "vehicle"):
            overruns = r[f"{who}_overruns"]
            if overruns is not None:
                print(f"  {name:<20}{who:<9}{_cells(r[f'{who}_period_error_us'])}{overruns:10d}"
                      f"{r[f'{who}_spin_fraction'] * 100:9.1f}%{r[f'{who}_spin_margin_us']:8.0f}")
        missed = r["missed_answers"] / r["ticks"] if r["ticks"] else float("nan")
        print(f"  {name:<20}{'latency':<9}{_cells(r['latency_us'])}   missed {r['missed_answers']} of {r['ticks']} "
              f"({missed * 100:.2f} %); tracking RMSE {r['tracking_rmse_m'] * 1000:.1f} mm")
    for rate in ("250", "500"):
        f = rows[f"{rate} Hz, {CLOCKS[0]}"]["platform"]
        print(f"  {rate + ' Hz':<20}{'idle':<9}{_cells(f['idle_period_error_us'])}{f['idle_overruns']:10d}   "
              f"(a lone scheduler doing nothing: the machine's floor; a spinning process lost the CPU "
              f"{f['spin_gaps_over_1ms']} times for over 1 ms, at most {f['spin_gap_max_ms']:.1f} ms, "
              f"{f['spin_lost_fraction'] * 100:.1f} % of the time)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
