"""Real-time timing of the two processes: ``sitl timing`` for 60 s at 250 Hz and at 500 Hz.

    python -m benchmarks.realtime [--duration 60] [--json]

Prints, per rate, the period error p50 / p99 / max and the overruns of the sitl and of the
vehicle, the answer latency and the missed answers. It takes about two and a half minutes
for the default 60 s runs; run it on an otherwise idle machine, since every other process
competes for the two processes' cores.
"""

from __future__ import annotations

import argparse
import json

from sitl.timing import measure


def realtime_rows(duration_s: float) -> dict[str, dict]:
    rows = {}
    for rate in (250.0, 500.0):
        s = measure("spiral", "successive", rate, duration_s).summary()
        rows[f"{rate:g} Hz"] = {key: s[key] for key in (
            "sitl_period_error_us", "sitl_overruns", "vehicle_period_error_us", "vehicle_overruns", "latency_us",
            "missed_answers", "ticks", "tracking_rmse_m", "stages_us")}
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
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
