"""``sitl timing``: fly a mission in real time through both processes and measure the loop's timing.

The sitl (``serve --realtime``) ticks on the wall clock and can impair its link (latency,
jitter, drops: ``sitl/impairment.py``); the vehicle answers each sample as it arrives
(``vehicle_clock="sensors"``, the default, as PX4 runs its controllers on the IMU's data)
or ticks on its own clock (``"own"``, ``run --realtime``). The report puts together:

* the period error of both (actual tick start minus its deadline) and their overruns;
* the latency from a sensor sample to the actuator command that answers it, measured at
  the sitl: from sending the sample to the arrival of its answer (through the impaired
  link both ways), and at how many ticks the previous sample's answer had not arrived
  (missed). Answering each sample as it arrives, the latency is the link's and the
  vehicle's compute time, and an answer misses its tick only when a process lost the CPU
  for most of a period; on its own clock the latency includes the wait for the vehicle's
  next tick, up to one period (two free-running clocks at one rate keep a phase offset
  between them), so a large share of answers miss their tick;
* the vehicle's compute time per stage (estimate, predict, reference, control, mixer,
  link);
* the true tracking error: the sitl's truth log against the vehicle's reference at the
  same sample times.

Both processes start hovering at the mission's first waypoint (``--airborne``) so that
the whole duration is flight; after the mission the vehicle hovers at its end.
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from flightstack.scheduler import distribution
from sitl.processes import fly_both


@dataclass(frozen=True)
class TimingReport:
    settings: dict
    sitl: dict
    """the sitl's statistics (``sitl serve --json``)"""
    vehicle: dict
    """the vehicle's summary (``flightstack run --json``)"""
    sitl_period_error_us: np.ndarray
    vehicle_period_error_us: np.ndarray
    latency_us: np.ndarray
    """per answered sample [us]"""
    tracking_rmse_m: float
    tracking_max_m: float

    def summary(self) -> dict:
        t = self.sitl["timing"]
        return {
            **self.settings,
            "sitl_period_error_us": distribution(self.sitl_period_error_us, None),
            "vehicle_period_error_us": distribution(self.vehicle_period_error_us, None),
            "latency_us": distribution(self.latency_us, None),
            "stages_us": self.vehicle.get("stages_us", {}),
            "sitl_overruns": t["overruns"],
            "vehicle_overruns": self.vehicle["timing"].get("overruns"),
            "sitl_spin_fraction": t.get("spin_fraction"),
            "sitl_spin_margin_us": t.get("spin_margin_us"),
            "vehicle_spin_fraction": self.vehicle["timing"].get("spin_fraction"),
            "vehicle_spin_margin_us": self.vehicle["timing"].get("spin_margin_us"),
            "ticks": self.sitl["ticks"],
            "missed_answers": self.sitl["missed"],
            "late_answers": self.sitl["late"],
            "dropped_down": t["dropped_down"],
            "dropped_up": t["dropped_up"],
            "vehicle_dropped_samples": self.vehicle.get("dropped_samples"),
            "tracking_rmse_m": self.tracking_rmse_m,
            "tracking_max_m": self.tracking_max_m,
            "vehicle_status": self.vehicle["status"],
            "vehicle_reason": self.vehicle["reason"],
        }


def _csv(path: Path) -> tuple[list[str], np.ndarray]:
    header = path.read_text().split("\n", 1)[0].split(",")
    return header, np.atleast_2d(np.genfromtxt(path, delimiter=",", skip_header=1, dtype=float))


def measure(source: str, controller: str = "successive", rate_hz: float = 250.0, duration_s: float = 20.0,
            latency_ms: float = 0.0, jitter_ms: float = 0.0, drop: float = 0.0, seed: int = 0,
            vehicle_clock: str = "sensors", timeout_s: float | None = None, progress=None) -> TimingReport:
    """Fly ``source`` (a scenario name or a waypoint file) for ``duration_s`` in real time and measure.

    ``vehicle_clock``: "sensors" (the vehicle answers each sample as it arrives) or "own" (it ticks on its
    monotonic clock, ``run --realtime``)."""
    if vehicle_clock not in ("own", "sensors"):
        raise ValueError(f"vehicle clock must be 'own' or 'sensors', got {vehicle_clock!r}")
    where = ["--mission", source] if Path(source).suffix else ["--scenario", source]
    with tempfile.TemporaryDirectory(prefix="sitl-timing-") as tmp:
        tmp = Path(tmp)
        done = fly_both(
            [*where, "--realtime", "--airborne", "--rate", f"{rate_hz:g}", "--duration", f"{duration_s + 1.0:g}",
             "--seed", str(seed), "--link-latency", f"{latency_ms:g}", "--link-jitter", f"{jitter_ms:g}",
             "--link-drop", f"{drop:g}", "--timing-log", str(tmp / "sitl.csv"), "--log", str(tmp / "truth.csv"),
             "--json"],
            [*where, "--autostart", *(["--realtime"] if vehicle_clock == "own" else []), "--airborne",
             "--controller", controller, "--rate", f"{rate_hz:g}",
             "--duration", f"{duration_s:g}", "--log", str(tmp / "onboard.csv"), "--json"],
            timeout_s if timeout_s is not None else duration_s + 120.0, progress)
        if not done.vehicle_out.strip() or not done.sitl_out.strip():
            raise RuntimeError(f"the flight failed:\n{done.vehicle_err.strip()}\n{done.sitl_err.strip()}")
        vehicle, sitl = json.loads(done.vehicle_out), json.loads(done.sitl_out)
        _, timing = _csv(tmp / "sitl.csv")
        head, onboard = _csv(tmp / "onboard.csv")
        _, truth = _csv(tmp / "truth.csv")
    col = {name: i for i, name in enumerate(head)}
    # true position at each sample the vehicle answered, against the reference it had for that time
    true_at = {int(row[0]): row[1:4] for row in truth}
    errors = [np.linalg.norm(true_at[int(r[0])] - r[col["ref_x"]:col["ref_z"] + 1]) for r in onboard
              if int(r[0]) in true_at]
    err = np.array(errors) if errors else np.array([np.nan])
    settings = {"source": source, "controller": controller, "vehicle_clock": vehicle_clock, "rate_hz": rate_hz,
                "duration_s": duration_s,
                "link_latency_ms": latency_ms, "link_jitter_ms": jitter_ms, "link_drop": drop, "seed": seed}
    return TimingReport(settings, sitl, vehicle, timing[:, 1], onboard[:, col["period_error_us"]], timing[:, 3],
                        float(np.sqrt(np.mean(err**2))), float(err.max()))


def print_report(report: TimingReport) -> None:
    s = report.summary()
    print(f"SITL timing: {s['source']} with {s['controller']} at {s['rate_hz']:g} Hz for {s['duration_s']:g} s in "
          f"real time, vehicle on the {s['vehicle_clock']} clock; link: latency {s['link_latency_ms']:g} ms, "
          f"jitter {s['link_jitter_ms']:g} ms, drop "
          f"{s['link_drop']:g} (each way)")
    print(f"  {'[us]':<34}{'p50':>9}{'p99':>9}{'max':>9}")

    def row(name, d):
        cells = "".join(f"{v:9.0f}" if v is not None else f"{'-':>9}" for v in (d["p50"], d["p99"], d["max"]))
        print(f"  {name:<34}{cells}")

    row("sitl period error", s["sitl_period_error_us"])
    row("vehicle period error", s["vehicle_period_error_us"])
    row("latency, sample to its answer", s["latency_us"])
    for name, d in s["stages_us"].items():
        row(f"vehicle stage: {name}", d)
    print(f"  overruns: sitl {s['sitl_overruns']}, vehicle {s['vehicle_overruns']}; answers missed (too late or "
          f"lost) {s['missed_answers']} of {s['ticks']} ticks; datagrams dropped by the link: down "
          f"{s['dropped_down']}, up {s['dropped_up']}")
    spins = [f"{who} {s[f'{who}_spin_fraction'] * 100:.1f} % of the run (margin {s[f'{who}_spin_margin_us']:.0f} us)"
             for who in ("sitl", "vehicle") if s[f"{who}_spin_fraction"] is not None]
    print(f"  spinning before the deadlines: {'; '.join(spins)}")
    print(f"  tracking error (truth against the reference): RMSE {s['tracking_rmse_m'] * 100:.2f} cm, max "
          f"{s['tracking_max_m'] * 100:.2f} cm; vehicle: {s['vehicle_reason']}")


def plot_report(report: TimingReport, path: str) -> None:
    """Histograms of the period errors and of the latency."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = report.settings
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.2))
    for data, label in ((report.sitl_period_error_us, "sitl"), (report.vehicle_period_error_us, "vehicle")):
        data = data[np.isfinite(data)]
        if len(data):
            ax1.hist(data, bins=80, alpha=0.6, label=f"{label} (p99 {np.percentile(data, 99):.0f} us)", log=True)
    ax1.set_xlabel("period error: tick start minus deadline [us]")
    ax1.set_ylabel("ticks")
    ax1.set_title("Tick period error")
    ax1.legend()
    lat = report.latency_us[np.isfinite(report.latency_us)]
    if len(lat):
        ax2.hist(lat / 1e3, bins=80, color="tab:green", log=True)
        ax2.axvline(1e3 / s["rate_hz"], color="k", ls="--", lw=1, label="one period: later answers miss their tick")
        ax2.legend()
    ax2.set_xlabel("latency, sensor sample to its actuator answer, at the sitl [ms]")
    ax2.set_ylabel("samples")
    ax2.set_title(f"Latency (link +{s['link_latency_ms']:g} ms, jitter {s['link_jitter_ms']:g} ms, "
                  f"drop {s['link_drop']:g})")
    fig.suptitle(f"{s['source']}, {s['controller']}, {s['rate_hz']:g} Hz, {s['duration_s']:g} s in real time")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
