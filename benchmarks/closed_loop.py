"""Closed-loop results of every controller: ``python -m benchmarks.closed_loop``.

The in-process loop (``sitl/batch.py``) at 250 Hz with the one-sample computation delay,
thesis vehicle, seed 0, default sensor noise unless "clean". Columns: position RMSE
[mm] on spiral at 4 m/s and linear63 in 40 s, clean and noisy (delay compensation on);
spiral at 6 m/s with noise, compensation on and off; and with mass and inertia +50 %
(spiral 4 m/s, noise), the final error and its z part [mm]; then feedback linearization's
optional mass estimate in that heavy case, clean and noisy.
"""

from __future__ import annotations

import argparse
import json
import sys

from flightstack.control.registry import CONTROLLERS
from flightstack.estimation.noise import SensorNoise
from flightstack.mission.scenarios import thesis_flights
from flightstack.params import VehicleParams
from sitl.batch import run_closed_loop


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m benchmarks.closed_loop", description=__doc__.splitlines()[0])
    parser.add_argument("--json", action="store_true")
    args = parser.parse_args(argv)
    p = VehicleParams()
    paths = thesis_flights(p)
    rows, rows_extra = {}, {}
    for name in CONTROLLERS:
        row = {}
        for path in ("spiral4", "linear63_40"):
            row[f"{path}_clean_mm"] = run_closed_loop(name, paths[path], p, noise=SensorNoise.off()).summary()["rmse_m"]
            row[f"{path}_noise_mm"] = run_closed_loop(name, paths[path], p).summary()["rmse_m"]
        row["spiral6_comp_on_mm"] = run_closed_loop(name, paths["spiral6"], p).summary()["rmse_m"]
        row["spiral6_comp_off_mm"] = run_closed_loop(name, paths["spiral6"], p, delay_compensation=False).summary()[
            "rmse_m"]
        heavy = run_closed_loop(name, paths["spiral4"], p, mass_scale=1.5, inertia_scale=1.5)
        s = heavy.summary()
        row["heavy_completed"] = s["completed"]
        row["heavy_final_mm"] = s["final_error_m"]
        row["heavy_final_z_mm"] = float(heavy.pos_m[-1, 2] - heavy.ref_pos_m[-1, 2])
        if name == "feedback_lin":  # its optional online mass estimate (off by default)
            for noise, key in ((SensorNoise.off(), "clean"), (SensorNoise(), "noise")):
                est = run_closed_loop(name, paths["spiral4"], p, mass_scale=1.5, inertia_scale=1.5, noise=noise,
                                      weights={"mass_tau_s": 1.0}).summary()
                rows_extra[f"feedback_lin mass estimate, m and J +50 %, {key}: final error mm"] = (
                    est["final_error_m"] * 1000)
        rows[name] = {k: (v * 1000 if k.endswith("_mm") else v) for k, v in row.items()}
    if args.json:
        print(json.dumps({**rows, **rows_extra}, indent=2))
        return 0
    cols = ["spiral4_clean_mm", "spiral4_noise_mm", "linear63_40_clean_mm", "linear63_40_noise_mm",
            "spiral6_comp_on_mm", "spiral6_comp_off_mm", "heavy_final_mm", "heavy_final_z_mm"]
    print(f"{'controller':<13}" + "".join(f"{c.replace('_mm', ''):>22}" for c in cols) + f"{'heavy done':>12}")
    for name, row in rows.items():
        print(f"{name:<13}" + "".join(f"{row[c]:>22.2f}" for c in cols) + f"{row['heavy_completed']!s:>12}")
    for label, value in rows_extra.items():
        print(f"{label}: {value:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
