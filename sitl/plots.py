"""Figures of sitl runs (matplotlib, no screen needed)."""

from __future__ import annotations

import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from sitl.batch import RunResult
from sitl.openloop import OpenLoopResult


def png_bytes(fig, dpi: int = 90) -> bytes:
    """``fig`` as PNG bytes, the figure closed (reports embed them and write them beside themselves)."""
    buf = io.BytesIO()
    try:
        fig.savefig(buf, format="png", dpi=dpi)
    finally:
        plt.close(fig)
    return buf.getvalue()


def _path_axes(fig, where: tuple, ref_pos, pos, label: str):
    """The 3D path panel: reference dashed, flown solid, world ENU axes."""
    ax = fig.add_subplot(*where, projection="3d")
    ax.plot(*ref_pos.T, "k--", lw=1, label="reference")
    ax.plot(*pos.T, "C0", lw=1.2, label=label)
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    ax.set_zlabel("z up [m]")
    ax.legend(loc="upper left")
    return ax


def plot_open_loop(result: OpenLoopResult, path: str) -> None:
    fig = plt.figure(figsize=(12, 8))
    ax = _path_axes(fig, (2, 2, (1, 3)), result.ref_pos_m, result.pos_m, "flown (open loop)")
    ax.set_title("Path")
    ax2 = fig.add_subplot(2, 2, 2)
    err = (result.pos_m - result.ref_pos_m) * 1000
    for i, name in enumerate("xyz"):
        ax2.plot(result.time_s, err[:, i], label=f"e_{name}")
    ax2.set_ylabel("position error [mm]")
    ax2.set_xlabel("t [s]")
    ax2.grid(True, alpha=0.3)
    ax2.legend()
    ax3 = fig.add_subplot(2, 2, 4)
    for i in range(4):
        ax3.plot(result.time_s, result.rotor_speed_rad_s[:, i], label=f"rotor {i + 1}")
    ax3.set_ylabel("rotor speed [rad/s]")
    ax3.set_xlabel("t [s]")
    ax3.grid(True, alpha=0.3)
    ax3.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_run(result: RunResult, path: str, title: str = "") -> None:
    fig = plt.figure(figsize=(13, 8), layout="constrained")
    s = result.summary()
    fig.suptitle(f"{title}: RMSE {s['rmse_m'] * 100:.2f} cm, max {s['max_error_m'] * 100:.2f} cm, "
                 f"{'completed' if s['completed'] else 'LOST: ' + s['reason']}", fontsize=10)
    grid = fig.add_gridspec(3, 2, width_ratios=(1.1, 1))
    _path_axes(fig, (grid[:, 0],), result.ref_pos_m, result.pos_m, "flown")
    ax = fig.add_subplot(grid[0, 1])
    err = (result.pos_m - result.ref_pos_m) * 100
    for i, name in enumerate("xyz"):
        ax.plot(result.time_s, err[:, i], lw=1, label=f"e_{name}")
    ax.set_ylabel("position error [cm]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    ax = fig.add_subplot(grid[1, 1])
    for i in range(4):
        ax.plot(result.time_s, result.rotor_speed_rad_s[:, i], lw=0.8, label=f"rotor {i + 1}")
    ax.set_ylabel("rotor speed [rad/s]")
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, ncol=4)
    ax = fig.add_subplot(grid[2, 1])
    ax.plot(result.time_s, result.tilt_deg, "C2", lw=1)
    ax.set_ylabel("tilt [deg]")
    ax.set_xlabel("t [s]")
    ax.grid(True, alpha=0.3)
    fig.savefig(path, dpi=110)
    plt.close(fig)
