"""Soak: the two processes in real time for a long stretch, their resident memory sampled as they run.

    python -m benchmarks.soak [--duration 1800] [--interval 15] [--rate 250] [--json]

``sitl serve --realtime`` (with a battery that lasts the run) and ``flightstack run`` answering each sample as it
arrives (both ``--airborne``, the spiral, then a hover at its end until ``--duration`` is up) with a ground-station
link open on loopback, so that the vehicle's MAVLink services and telemetry run too, as on a rig with QGroundControl
attached. Every ``--interval`` seconds the resident
memory (``VmRSS`` in ``/proc/PID/status``) of each process is read. The table gives, per process, the memory after
the first minute (imports, compiled kernels and warm-up are done by then) and at the end, the growth between them
and its rate (a least-squares line through the samples after the first minute). The aim (issue 14): under 5 MB of
growth over 30 minutes after the first minute. Run it on an otherwise idle machine: the two processes tick in real
time. A run that ends before ``--duration`` (a failsafe) is said so and exits 1.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import sys
from pathlib import Path

import numpy as np

from sitl.processes import fly_both

WARM_S = 60.0
"""growth is counted from here on [s]: the processes have imported, compiled and warmed up"""
PROCESSES = {"sitl": "sitl.cli", "vehicle": "flightstack.cli"}


def children_rss_kib() -> dict[str, int]:
    """The resident memory [KiB] of this process's children that are the sitl and the vehicle, by name."""
    me, out = os.getpid(), {}
    for pid in filter(str.isdigit, os.listdir("/proc")):
        try:
            stat = Path(f"/proc/{pid}/stat").read_text()
            ppid = int(stat[stat.rindex(")") + 2:].split()[1])
            if ppid != me:
                continue
            cmdline = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
            status = Path(f"/proc/{pid}/status").read_text()
        except (FileNotFoundError, ProcessLookupError, ValueError):
            continue  # it ended meanwhile
        for name, module in PROCESSES.items():
            if module.encode() in cmdline:
                out[name] = next(int(line.split()[1]) for line in status.splitlines() if line.startswith("VmRSS:"))
    return out


def growth(samples: list[tuple[float, int]]) -> dict:
    """From (elapsed [s], RSS [KiB]) samples: the RSS after the first minute and at the end [MB], the growth between
    them [MB] and the least-squares rate [MB/min] over the samples from the first minute on."""
    warm = [(t, kib) for t, kib in samples if t >= WARM_S]
    if len(warm) < 2:
        return {"samples": len(samples), "rss_warm_mb": None, "rss_end_mb": None, "growth_mb": None,
                "rate_mb_per_min": None}
    t, mb = np.array([w[0] for w in warm]), np.array([w[1] for w in warm]) / 1024.0
    rate = float(np.polyfit(t / 60.0, mb, 1)[0])
    return {"samples": len(samples), "rss_warm_mb": float(mb[0]), "rss_end_mb": float(mb[-1]),
            "growth_mb": float(mb[-1] - mb[0]), "rate_mb_per_min": rate}


def battery_mah(duration_s: float) -> float:
    """A battery [mAh] that lasts the run: the default 850 mAh hovers about 700 s, and at its critical charge the
    vehicle's failsafe returns and lands, which would end a long soak early; 850 mAh per 600 s of the run and
    5 minutes more leaves a margin over the failsafe."""
    return max(850.0, 850.0 * (duration_s + 300.0) / 600.0)


def soak(duration_s: float, interval_s: float, rate_hz: float) -> dict:
    samples: dict[str, list[tuple[float, int]]] = {name: [] for name in PROCESSES}
    next_at = [0.0]

    def progress(elapsed_s: float) -> None:
        if elapsed_s < next_at[0]:
            return
        next_at[0] = elapsed_s + interval_s
        for name, kib in children_rss_kib().items():
            samples[name].append((elapsed_s, kib))
        print(f"\rsoak: {elapsed_s:6.0f} / {duration_s:g} s  "
              + "  ".join(f"{n} {s[-1][1] / 1024:6.1f} MB" for n, s in samples.items() if s),
              end="", file=sys.stderr, flush=True)

    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as gcs:  # a ground station's port: telemetry flows to it
        gcs.bind(("127.0.0.1", 0))
        gcs.setblocking(False)
        link = f"udp:127.0.0.1:{gcs.getsockname()[1]}"
        done = fly_both(
            ["--scenario", "spiral", "--realtime", "--airborne", "--rate", f"{rate_hz:g}",
             "--duration", f"{duration_s + 5.0:g}", "--battery-capacity", f"{battery_mah(duration_s):.0f}", "--json"],
            ["--scenario", "spiral", "--autostart", "--airborne", "--rate", f"{rate_hz:g}",
             "--duration", f"{duration_s:g}", "--gcs", link, "--json"],
            duration_s + 300.0, progress)
    print(file=sys.stderr)
    if not done.vehicle_out.strip() or not done.sitl_out.strip():
        raise RuntimeError(f"the soak failed:\n{done.vehicle_err.strip()[-2000:]}\n{done.sitl_err.strip()[-2000:]}")
    vehicle, sitl = json.loads(done.vehicle_out), json.loads(done.sitl_out)
    return {"duration_s": duration_s, "rate_hz": rate_hz, "interval_s": interval_s,
            "processes": {name: growth(s) for name, s in samples.items()},
            "ticks": sitl["ticks"], "flown_s": vehicle["flown_s"], "missed_answers": sitl["missed"],
            "vehicle_reason": vehicle["reason"], "complete": vehicle["reason"] == "duration reached"}


def print_table(r: dict) -> None:
    print(f"Soak: both processes in real time for {r['duration_s']:g} s at {r['rate_hz']:g} Hz, resident memory every "
          f"{r['interval_s']:g} s; growth counted after the first {WARM_S:g} s")
    print(f"  {'process':<10}{'after 1 min [MB]':>18}{'at the end [MB]':>17}{'growth [MB]':>13}{'rate [MB/min]':>15}")
    for name, g in r["processes"].items():
        if g["growth_mb"] is None:
            print(f"  {name:<10}  too short: {g['samples']} samples, none after the first minute")
            continue
        print(f"  {name:<10}{g['rss_warm_mb']:18.1f}{g['rss_end_mb']:17.1f}{g['growth_mb']:13.2f}"
              f"{g['rate_mb_per_min']:15.3f}")
    print(f"  ticks {r['ticks']}, answers missed {r['missed_answers']}; vehicle: {r['vehicle_reason']} after "
          f"{r['flown_s']:.0f} s")
    if not r["complete"]:
        print(f"  THE RUN ENDED EARLY: the vehicle flew {r['flown_s']:.0f} of {r['duration_s']:g} s; the figures "
              "cover only that")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.soak", description=__doc__.split("\n")[0])
    parser.add_argument("--duration", type=float, default=1800.0, metavar="S", help="how long to run (default 1800)")
    parser.add_argument("--interval", type=float, default=15.0, metavar="S", help="between samples (default 15)")
    parser.add_argument("--rate", type=float, default=250.0, metavar="HZ", help="the loop rate (default 250)")
    parser.add_argument("--json", action="store_true", help="one JSON object instead of the table")
    args = parser.parse_args(argv)
    if not (args.duration > 0 and args.interval > 0 and args.rate > 0):
        parser.error("--duration, --interval and --rate must be positive")
    result = soak(args.duration, args.interval, args.rate)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        print_table(result)
    return 0 if result["complete"] else 1


if __name__ == "__main__":
    sys.exit(main())
