"""The figure of a plan (matplotlib, no screen needed): path, speed, tilt and rotor speeds against the limits."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from flightstack.trajectory.feasibility import FeasibilityChecker, check_times
from flightstack.trajectory.planning import Plan


def plot_plan(plan: Plan, waypoints: np.ndarray, checker: FeasibilityChecker, path: str, title: str = "") -> None:
    e = checker.evaluate(plan.trajectory, check_times(plan.trajectory.duration, checker.limits.grid_s))
    t = e.time_s
    worst = plan.report.worst
    fig = plt.figure(figsize=(13, 8), layout="constrained")
    fig.suptitle(f"{title}  ({plan.planner}: {'feasible' if plan.report.feasible else 'INFEASIBLE'}; "
                 f"{worst.describe()})", fontsize=10)
    grid = fig.add_gridspec(3, 2, width_ratios=(1.1, 1))

    ax = fig.add_subplot(grid[:, 0], projection="3d")
    ax.plot(*e.pos_m.T, "C0", lw=1.5, label="trajectory")
    ax.plot(*np.asarray(waypoints).T, "k.", ms=5, label="waypoints")
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    ax.set_zlabel("z up [m]")
    ax.legend(loc="upper left")

    ax = fig.add_subplot(grid[0, 1])
    ax.plot(t, e.speed_m_s, label="speed [m/s]")
    ax.plot(t, e.accel_m_s2, label="acceleration [m/s^2]")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)

    ax = fig.add_subplot(grid[1, 1])
    ax.plot(t, e.tilt_deg, "C2")
    ax.axhline(checker.limits.tilt_max_deg, color="r", ls="--", lw=1, label="limit")
    ax.set_ylabel("tilt [deg]")
    ax.legend(fontsize=8)
    ax.grid(True, alpha=0.3)

    ax = fig.add_subplot(grid[2, 1])
    for i in range(4):
        ax.plot(t, e.rotor_speed_rad_s[:, i], lw=1, label=f"rotor {i + 1}")
    ax.axhline(checker.rotor_lo, color="r", ls="--", lw=1, label="band")
    ax.axhline(checker.rotor_hi, color="r", ls="--", lw=1)
    ax.axhline(checker.params.omega_max_rad_s, color="k", ls=":", lw=1, label="omega_max")
    ax.set_ylabel("rotor speed [rad/s]")
    ax.set_xlabel("t [s]")
    ax.legend(fontsize=7, ncol=3, loc="center left", bbox_to_anchor=(1.0, 0.5))
    ax.grid(True, alpha=0.3)
    if not plan.report.feasible:
        for a in fig.axes[1:]:
            a.axvline(worst.time_s, color="r", lw=0.8, alpha=0.6)
    fig.savefig(path, dpi=110)
    plt.close(fig)
