"""Figures of sitl runs (matplotlib, no screen needed)."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from sitl.openloop import OpenLoopResult  # noqa: E402


def plot_open_loop(result: OpenLoopResult, path: str) -> None:
    fig = plt.figure(figsize=(12, 8))
    ax = fig.add_subplot(2, 2, (1, 3), projection="3d")
    ax.plot(*result.ref_pos_m.T, "k--", lw=1, label="reference")
    ax.plot(*result.pos_m.T, "C0", lw=1.5, label="flown (open loop)")
    ax.set_xlabel("x east [m]")
    ax.set_ylabel("y north [m]")
    ax.set_zlabel("z up [m]")
    ax.legend(loc="upper left")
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
